"""The runtime: simulated robot, scenes, controller, skills execution, episodes."""
