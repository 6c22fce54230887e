"""`python -m skilang ...`: the command line, for callers that start it as a child process
(the web console starts learning and watch runs this way, with this interpreter)."""

from skilang.cli import entry

if __name__ == "__main__":
    entry()
