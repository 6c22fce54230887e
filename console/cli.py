"""`skilang serve`: the web console over a folder of task files and run directories."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from skilang.runtime import cli_values


def _port(text: str) -> int:
    value = cli_values._whole(text)
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"a TCP port, 1 to 65535, got {text!r}")
    return value


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    s = sub.add_parser(
        "serve",
        help="the operator console in the browser (tasks, runs, Pareto fronts, watch, export)",
        description="Serve a web console over DIR (default: the current folder): every task "
        "file with its diagnostics, plan, behaviour tree and learning scenario; every learning "
        "run with live progress, its Pareto front, validation, watch videos and policy export; "
        "start, resume and stop runs. Works offline. Binds to 127.0.0.1 unless --host says "
        "otherwise; serves only files under DIR.",
    )
    s.add_argument("dir", metavar="DIR", nargs="?", default=".", type=cli_values.run_dir)
    s.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to listen on (default 127.0.0.1: this machine only; 0.0.0.0 opens it "
        "to the network, without authentication)",
    )
    s.add_argument("--port", type=_port, default=8765, help="TCP port (default 8765)")
    s.set_defaults(func=_cmd_serve)


def _cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn
    from skilang.console.app import create_app

    folder = Path(args.dir)
    app = create_app(folder)
    print(
        f"skilang console: http://{args.host}:{args.port}/ serving {folder.resolve()} "
        "(Ctrl-C stops it; runs it started keep running)",
        file=sys.stderr,
    )
    try:
        # open event streams never end by themselves: give them a second, not forever
        uvicorn.run(
            app, host=args.host, port=args.port, log_level="warning", timeout_graceful_shutdown=1
        )
    except OSError as exc:
        print(
            f"error: cannot listen on {args.host}:{args.port}: {exc.strerror or exc}",
            file=sys.stderr,
        )
        return 1
    return 0
