"""The `skilang` command line. Heavy libraries are imported inside the commands, so that
`skilang --help` and `skilang check` start fast.

Exit status: 0 success, 1 errors in the input (or a failed job), 2 usage errors.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

from skilang import __version__

if TYPE_CHECKING:
    from skilang.diagnostics import Diagnostic, SourceCache

BUILTIN_COMMANDS = ("check", "compile", "fmt", "lsp")


def _parser(plugins: bool = True) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="skilang",
        description="Declare contact-rich robot tasks: check them, plan them, build behaviour "
        "trees and learning scenarios.",
    )
    p.add_argument("--version", action="version", version=f"skilang {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    c = sub.add_parser(
        "check",
        help="report the diagnostics of task files",
        description="Parse and check task files; print every diagnostic.",
    )
    c.add_argument("files", nargs="+", metavar="FILE")
    c.add_argument(
        "--format",
        choices=("text", "json"),
        default="text",
        help="diagnostics as text (default) or JSON on stdout",
    )
    c.set_defaults(func=_cmd_check)

    k = sub.add_parser(
        "compile",
        help="compile a task: PDDL, plan, behaviour tree, scenario",
        description="Check a task, emit PDDL, solve it with a planner, and write domain.pddl, "
        "problem.pddl, plan.txt, bt.xml, bt.txt and scenario.json to DIR.",
    )
    k.add_argument("file", metavar="FILE")
    k.add_argument(
        "-o",
        "--out",
        metavar="DIR",
        default=None,
        help="output folder (default: build/<task name>)",
    )
    k.add_argument(
        "--planner",
        choices=("fast-downward", "pyperplan"),
        default="fast-downward",
        help="the planner (default: fast-downward)",
    )
    k.add_argument(
        "--timeout",
        type=float,
        default=60.0,
        metavar="S",
        help="planner time limit in seconds (default: 60)",
    )
    k.add_argument(
        "--format",
        choices=("text", "json"),
        default="text",
        help="summary and diagnostics as text (default) or JSON on stdout",
    )
    k.set_defaults(func=_cmd_compile)

    f = sub.add_parser(
        "fmt",
        help="format task files in the canonical layout",
        description="Rewrite task files in the canonical layout (comments kept, meaning "
        "unchanged; see docs/editors.md). A file with a syntax error is left untouched and its "
        "diagnostic printed.",
    )
    f.add_argument("files", nargs="+", metavar="FILE")
    f.add_argument(
        "--check",
        action="store_true",
        help="change nothing; list the files that are not formatted and exit 1 if any",
    )
    f.set_defaults(func=_cmd_fmt)

    s = sub.add_parser(
        "lsp",
        help="run the language server on stdio (for editors)",
        description="The skilang language server (LSP over stdin/stdout): diagnostics, hover, "
        "completion, go to definition and document symbols. See docs/editors.md.",
    )
    s.set_defaults(func=_cmd_lsp)
    if plugins:
        _register_plugins(sub)
    return p


def _register_plugins(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Commands of other installed packages (the runtime's `run`, ...), from the entry-point
    group `skilang.commands`: each value is a function that adds its sub-parser. The compiler
    itself never imports them."""
    from importlib.metadata import entry_points

    for ep in sorted(entry_points(group="skilang.commands"), key=lambda e: e.name):
        try:
            ep.load()(sub)
        except ImportError as exc:  # a broken plugin must not take the compiler down
            print(f"warning: command '{ep.name}' is unavailable: {exc}", file=sys.stderr)


def _print_diagnostics(diags: list[Diagnostic], sources: SourceCache, fmt: str) -> None:
    from skilang.diagnostics import render_text

    if fmt == "text":
        for d in diags:
            print(render_text(d, sources), file=sys.stderr)


def _summary_line(diags: list[Diagnostic]) -> str:
    errors = sum(1 for d in diags if d.severity == "error")
    warnings = sum(1 for d in diags if d.severity == "warning")
    return f"{errors} error{'s' if errors != 1 else ''}, {warnings} warning" + (
        "s" if warnings != 1 else ""
    )


def _cmd_check(args: argparse.Namespace) -> int:
    from skilang.diagnostics import render_json
    from skilang.frontend import check_file

    all_diags = []
    failed = False
    for path in args.files:
        result = check_file(path)
        _print_diagnostics(result.diagnostics, result.sources, args.format)
        all_diags.extend(result.diagnostics)
        failed = failed or any(d.severity == "error" for d in result.diagnostics)
    if args.format == "json":
        print(render_json(all_diags))
    else:
        status = "failed" if failed else "ok"
        print(
            f"checked {len(args.files)} file{'s' if len(args.files) != 1 else ''}: "
            f"{_summary_line(all_diags)} ({status})",
            file=sys.stderr,
        )
    return 1 if failed else 0


def _cmd_lsp(args: argparse.Namespace) -> int:
    import gc

    gc.enable()  # a long-running command
    from skilang.lsp import main as lsp_main

    return lsp_main()


def _cmd_fmt(args: argparse.Namespace) -> int:
    from skilang.diagnostics import SourceCache, render_text
    from skilang.formatter import format_text
    from skilang.parser import parse

    failed = unformatted = False
    for path in args.files:
        try:
            with open(path, encoding="utf-8", newline="") as fh:
                text = fh.read()
        except (OSError, UnicodeDecodeError) as exc:
            print(f"error: {path}: {exc}", file=sys.stderr)
            failed = True
            continue
        _, diagnostics = parse(text, path)
        if diagnostics:
            sources = SourceCache()
            sources.add(path, text)
            for d in diagnostics:
                print(render_text(d, sources), file=sys.stderr)
            failed = True
            continue
        formatted = format_text(text)
        if formatted == text:
            continue
        unformatted = True
        if args.check:
            print(f"would reformat {path}")
        else:
            with open(path, "w", encoding="utf-8", newline="") as fh:
                fh.write(formatted)
            print(f"formatted {path}")
    return 1 if failed or (args.check and unformatted) else 0


def _cmd_compile(args: argparse.Namespace) -> int:
    prepared = None
    if args.planner == "fast-downward":
        # Before the heavy imports: the translator starts up on the other core meanwhile.
        from skilang.planners.fd_install import start_translator

        prepared = start_translator()
    import json
    from pathlib import Path

    from skilang.compiler import compile_file, write_outputs
    from skilang.diagnostics import render_json

    result = compile_file(
        args.file, planner=args.planner, timeout_s=args.timeout, prepared=prepared
    )
    _print_diagnostics(result.diagnostics, result.sources, args.format)
    if not result.ok:
        if args.format == "json":
            print(render_json(result.diagnostics))
        else:
            print(f"compilation failed: {_summary_line(result.diagnostics)}", file=sys.stderr)
        return 1
    assert result.task is not None and result.plan is not None and result.scenario is not None
    out = Path(args.out) if args.out else Path("build") / result.task.name
    try:
        written = write_outputs(result, out)
    except OSError as exc:
        print(f"error: cannot write the outputs to {out}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    if args.format == "json":
        print(
            json.dumps(
                {
                    "ok": True,
                    "out": str(out),
                    "files": [str(p) for p in written],
                    "plan": [s.text() for s in result.plan.steps],
                    "learnable": [p.name for p in result.scenario.parameters],
                    "diagnostics": json.loads(render_json(result.diagnostics))["diagnostics"],
                },
                indent=2,
            )
        )
        return 0
    print(
        f"{result.task.name}: {len(result.plan.steps)}-step plan "
        f"({result.plan.planner}, {result.planning_s * 1000:.0f} ms)"
    )
    for s in result.plan.steps:
        print(f"  {s.index:>2}. {s.text()}")
    params = result.scenario.parameters
    if params:
        print(f"learnable parameters ({len(params)}):")
        for p in params:
            rng = (
                f"[{p.low:g}, {p.high:g}] {p.unit}"
                if p.low is not None
                else "{" + ", ".join(p.choices) + "}"
            )
            default = f"{p.default:g}" if isinstance(p.default, float) else p.default
            print(f"  {p.name:<32} {p.type:<6} {rng:<22} default {default} {p.unit}")
    else:
        print("no learnable parameters")
    print(f"wrote {', '.join(p.name for p in written)} to {out}/")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    # The built-in commands do not need the plugins' parsers (looking them up costs ~20 ms).
    command = next((a for a in args_list if not a.startswith("-")), None)
    parser = _parser(plugins=command not in BUILTIN_COMMANDS)
    argv = args_list
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except BrokenPipeError:
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def entry() -> None:
    """The console script. The commands are short-lived: the cyclic garbage collector is off
    (the imports create many objects and nothing here builds cycles worth collecting), and the
    process ends without the interpreter's teardown once the output is flushed, which saves
    ~10 % of a compile. Long-running commands re-enable the collector."""
    import gc
    import os

    gc.disable()
    code = main()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except BrokenPipeError:
        code = code or 1
    os._exit(code)


if __name__ == "__main__":
    entry()
