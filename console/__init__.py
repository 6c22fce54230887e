"""The operator console: `skilang serve`, a web page over a folder of tasks and runs."""
