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
        "otherwise; serves only files under DIR; answers only requests naming it in Host "
        "(--allow-host adds names) and state-changing requests only from its own page. Off "
        "loopback it needs the secret token of the URL it prints (docs/console.md#security).",
    )
    s.add_argument("dir", metavar="DIR", nargs="?", default=".", type=cli_values.run_dir)
    s.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to listen on (default 127.0.0.1: this machine only; an address of the "
        "network, or 0.0.0.0 for all, opens it to the network: then it needs its token)",
    )
    s.add_argument("--port", type=_port, default=8765, help="TCP port (default 8765)")
    s.add_argument(
        "--allow-host",
        action="append",
        default=[],
        metavar="NAME",
        type=_host_name,
        help="also answer requests whose Host names NAME (a DNS name of this machine, a "
        "reverse proxy's name); repeatable. Other names are refused: a page that points a name "
        "of its own at this machine (DNS rebinding) cannot read the console",
    )
    s.add_argument(
        "--token",
        action="store_true",
        help="require the secret token on loopback too (other users of this machine cannot "
        "drive it then); off loopback it is always required",
    )
    s.set_defaults(func=_cmd_serve)


def _host_name(text: str) -> str:
    name = text.strip().lower().removesuffix(".")
    if name.startswith("[") and name.endswith("]"):
        name = name[1:-1]  # an IPv6 literal as a URL writes it
    if not name or len(name) > 253 or any(c in name for c in "/?#@ \t") or name.count(":") == 1:
        raise argparse.ArgumentTypeError(f"a host name without port or path, got {text!r}")
    return name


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


def _in_url(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def _cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from skilang.console.app import create_app
    from skilang.console.security import Guard, is_loopback, is_wildcard, new_token

    folder = Path(args.dir)
    try:
        sock = _listen(args.host, args.port)
    except OSError as exc:
        print(
            f"error: cannot listen on {args.host}:{args.port}: {exc.strerror or exc}",
            file=sys.stderr,
        )
        return 1
    bound = str(sock.getsockname()[0])
    token = new_token() if args.token or not is_loopback(bound) else None
    guard = Guard.for_address(
        args.host, args.port, bound=bound, allow_hosts=args.allow_host, token=token
    )
    query = f"?token={token}" if token else ""
    shown = [args.host] if not is_wildcard(args.host) else [socket.gethostname(), "127.0.0.1"]
    urls = " or ".join(f"http://{_in_url(h)}:{args.port}/{query}" for h in shown)
    print(
        f"skilang console: {urls} serving {folder.resolve()} "
        "(Ctrl-C stops it; runs it started keep running)",
        file=sys.stderr,
    )
    # open event streams never end by themselves: give them a second, not forever
    config = uvicorn.Config(
        create_app(folder, guard), log_level="warning", timeout_graceful_shutdown=1
    )
    uvicorn.Server(config).run(sockets=[sock])
    return 0
