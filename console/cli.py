"""`skilang serve`: the web console over a folder of task files and run directories."""

from __future__ import annotations

import argparse
import socket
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


def _listen(host: str, port: int) -> socket.socket:
    """The listening socket, bound here so that a bad address or a busy port is one `error:`
    line before anything is served (OSError otherwise)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
        sock.listen(128)
    except OSError:
        sock.close()
        raise
    return sock


def _cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn
    from skilang.console.app import create_app

    folder = Path(args.dir)
    try:
        sock = _listen(args.host, args.port)
    except OSError as exc:
        print(
            f"error: cannot listen on {args.host}:{args.port}: {exc.strerror or exc}",
            file=sys.stderr,
        )
        return 1
    print(
        f"skilang console: http://{args.host}:{args.port}/ serving {folder.resolve()} "
        "(Ctrl-C stops it; runs it started keep running)",
        file=sys.stderr,
    )
    # open event streams never end by themselves: give them a second, not forever
    config = uvicorn.Config(create_app(folder), log_level="warning", timeout_graceful_shutdown=1)
    uvicorn.Server(config).run(sockets=[sock])
    return 0
