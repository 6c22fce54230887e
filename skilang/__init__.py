"""skilang: declare contact-rich robot tasks, plan them, build behaviour trees, learn parameters.

The compiler (this package) knows nothing of the simulator: it turns a task file into a
resolved task model, PDDL, a plan, a behaviour tree and a learning scenario.
"""

__version__ = "0.1.0"
