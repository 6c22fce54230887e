"""The `skilang` command line. Heavy libraries are imported inside the commands, so that
`skilang --help` and `skilang check` start fast.

Exit status: 0 success, 1 errors in the input (or a failed job), 2 usage errors.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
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
    add_path_option(c)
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
    from skilang.planners import DEFAULT_PLANNER, PLANNERS

    k.add_argument(
        "--planner",
        choices=PLANNERS,
        default=DEFAULT_PLANNER,
        help=f"the planner (default: {DEFAULT_PLANNER}; docs/planning.md)",
    )
    k.add_argument(
        "--optimal",
        action="store_true",
        help="ask for a shortest plan (an optimal search; may take much longer)",
    )
    k.add_argument(
        "--timeout",
        type=_timeout_seconds,
        default=None,
        metavar="S",
        help="planner time limit in seconds (default: none; the default search's effort is "
        "bounded without the clock, so the plan is the same on every machine); a limit that "
        "cuts the search after a plan was found keeps that plan and warns (W105)",
    )
    k.add_argument(
        "--format",
        choices=("text", "json"),
        default="text",
        help="summary and diagnostics as text (default) or JSON on stdout",
    )
    add_path_option(k)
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
    long_running(s)
    if plugins:
        _register_plugins(sub)
    return p


def add_path_option(parser: argparse.ArgumentParser) -> None:
    """`--path DIR` (repeatable): folders `use` may load modules from, searched before those of
    SKILANG_PATH (docs/language.md, "Modules")."""
    parser.add_argument(
        "--path",
        action="append",
        default=[],
        metavar="DIR",
        help="also look for `use`d modules in DIR (repeatable; before the folders of SKILANG_PATH)",
    )


def search_path_of(args: argparse.Namespace) -> list[str] | None:
    """The module search path the command line asks for (`--path` folders, then SKILANG_PATH),
    or None after printing an error when a `--path` folder does not exist."""
    from skilang.diagnostics import printable
    from skilang.loader import search_path

    for folder in args.path:
        if "\0" in folder or not os.path.isdir(folder):
            print(f"error: --path {printable(folder)}: no such folder", file=sys.stderr)
            return None
    return search_path(args.path)


def long_running(command: argparse.ArgumentParser) -> None:
    """Marks a sub-command as long-running: `main` runs it with the cyclic garbage collector
    on (the console script starts with it off, see `entry`). Plugins' commands use it too."""
    command.set_defaults(long_running=True)


def _register_plugins(sub: argparse._SubParsersAction) -> None:
    """Commands of other installed packages (the runtime's `run`, ...), from the plug-in family
    `skilang.commands` (skilang/plugins.py): each is a function that adds its sub-parser. The
    compiler itself never imports them."""
    from skilang.plugins import COMMAND_PLUGINS, PluginError

    for name in COMMAND_PLUGINS.names():
        try:
            COMMAND_PLUGINS.load(name)(sub)
        except (PluginError, ImportError) as exc:  # a broken plugin must not take it down
            print(f"warning: command '{name}' is unavailable: {exc}", file=sys.stderr)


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

    folders = search_path_of(args)
    if folders is None:
        return 2
    all_diags = []
    failed = False
    for path in args.files:
        result = check_file(path, search_path=folders)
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
    from skilang.lsp import main as lsp_main

    return lsp_main()


def _cmd_fmt(args: argparse.Namespace) -> int:
    from skilang.diagnostics import DiagnosticBag, SourceCache, render_text
    from skilang.formatter import format_text
    from skilang.loader import SourceError, read_task_file, source_text
    from skilang.parser import parse

    failed = unformatted = False
    for path in args.files:
        try:
            raw = read_task_file(path)  # the same refusals as `check`: not .sk, FIFO, too large
        except SourceError as exc:
            bag = DiagnosticBag()
            bag.error(exc.code, exc.message, path, None)
            print(render_text(bag.items[0], SourceCache()), file=sys.stderr)
            failed = True
            continue
        # A BOM is kept as it was; the layout below it is the canonical one.
        bom = "\ufeff" if raw.startswith("\ufeff") else ""
        text = raw[len(bom) :]
        parsed = source_text(raw)  # lines numbered as `check` numbers them
        _, diagnostics = parse(parsed, path)
        if diagnostics:
            sources = SourceCache()
            sources.add(path, parsed)
            for d in diagnostics:
                print(render_text(d, sources), file=sys.stderr)
            failed = True
            continue
        formatted = bom + format_text(text)
        if formatted == raw:
            continue
        unformatted = True
        if args.check:
            print(f"would reformat {path}")
        else:
            from skilang.fileio import atomic_write, error_text

            try:  # all at once: a full disk must not leave the task file cut short
                atomic_write(path, formatted.encode("utf-8"))
            except OSError as exc:
                print(f"error: {error_text(exc)} (left as it was)", file=sys.stderr)
                failed = True
                continue
            print(f"formatted {path}")
    return 1 if failed or (args.check and unformatted) else 0


def _timeout_seconds(text: str) -> float:
    """`--timeout`'s type: a finite number of seconds > 0."""
    from skilang.planners import check_timeout

    try:
        value = float(text)
        check_timeout(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a finite number of seconds > 0, got {text!r}"
        ) from None
    return value


def _output_folder_error(out: str) -> str | None:
    """Why `out` cannot be the output folder (None if it can be made and written to)."""
    if not out or "\0" in out:
        return "not a folder name"
    path = os.path.abspath(out)
    if os.path.exists(path):
        if not os.path.isdir(path):
            return "it exists and is not a folder"
        return None if os.access(path, os.W_OK | os.X_OK) else "permission denied"
    parent = os.path.dirname(path)
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        return f"{parent} is not a folder"
    return None if os.access(parent, os.W_OK | os.X_OK) else f"{parent}: permission denied"


def _cmd_compile(args: argparse.Namespace) -> int:
    if args.out is not None:
        why = _output_folder_error(args.out)
        if why is not None:
            print(f"error: cannot write the outputs to {args.out!r}: {why}", file=sys.stderr)
            return 1
    prepared = None
    if args.planner == "fast-downward":
        # Before the heavy imports: the translator starts up on the other core meanwhile.
        from skilang.planners.fd_install import start_translator

        prepared = start_translator()
    import json
    from pathlib import Path

    from skilang.compiler import compile_file, write_outputs
    from skilang.diagnostics import render_json
    from skilang.model import raced_over

    # The warm translator is started here, not by compile_file: it pays only in a cold process.
    result = compile_file(
        args.file,
        planner=args.planner,
        timeout_s=args.timeout,
        prepared=prepared,
        search="optimal" if args.optimal else "iterated",
        search_path=search_path_of(args),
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
    except OSError as exc:  # all or none: a failure leaves no artefact changed
        from skilang.fileio import error_text

        print(f"error: {error_text(exc)} (nothing written to {out}/)", file=sys.stderr)
        return 1
    except ValueError as exc:  # a NUL byte in the path
        print(f"error: cannot write the outputs to {str(out)!r}: {exc}", file=sys.stderr)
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
        from skilang.units import display_unit, from_si, shown_value

        print(f"learnable parameters ({len(params)}):")
        for p in params:
            # in the unit the task wrote the range in (mm in, mm out), as pareto shows them
            unit = display_unit(p.unit, p.declared_unit)
            rng = (
                f"[{from_si(p.low, unit):g}, {from_si(p.high, unit):g}]"
                + ("" if unit == "1" else f" {unit}")
                if p.low is not None and p.high is not None
                else "{" + ", ".join(p.choices) + "}"
            )
            default = (
                "-"
                if p.default is None
                else shown_value(p.default, p.unit, p.type, p.declared_unit)
            )
            print(f"  {p.name:<32} {p.type:<6} {rng:<22} default {default}")
    else:
        print("no learnable parameters")
    if result.scenario.require_success is not None:
        budget = result.scenario.budget
        raced = raced_over(budget.race, result.scenario.require_success, budget.worlds)
        how = (
            f", each evaluation raced over up to {raced} worlds (`race off`: {budget.worlds} each)"
            if raced is not None
            else ""
        )
        print(f"learning requires success >= {result.scenario.require_success * 100:g} %{how}")
    print(f"wrote {', '.join(p.name for p in written)} to {out}/")
    return 0


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    # The built-in commands do not need the plugins' parsers (looking them up costs ~20 ms).
    command = next((a for a in args_list if not a.startswith("-")), None)
    parser = _parser(plugins=command not in BUILTIN_COMMANDS)
    argv = args_list
    args = parser.parse_args(argv)
    if getattr(args, "long_running", False):
        import gc

        gc.enable()
    # SIGTERM stops a command as Ctrl-C does (a learner records what is done and can resume).
    # The console stops its learners with it: native solvers may take SIGINT for themselves
    # (OSQP's solve installs its own handler and drops a Ctrl-C that lands there), never SIGTERM.
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _interrupt) if main_thread else None
    try:
        return int(args.func(args))
    except BrokenPipeError:
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        if previous is not None:  # main() called in-process (tests) leaves the caller's
            signal.signal(signal.SIGTERM, previous)


def entry() -> None:
    """The console script. The commands are short-lived: the cyclic garbage collector is off
    (the imports create many objects and nothing here builds cycles worth collecting), and the
    process ends without the interpreter's teardown once the output is flushed, which saves ~10 %
    of a compile. Commands marked `long_running` run with the collector on; every command
    releases what it holds (pools, servers, files) before it returns, since no atexit handler
    runs."""
    import gc
    import os

    gc.disable()
    code = main()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except BrokenPipeError:  # the reader went away: what it did not read is lost
            code = code or 1
        except ValueError:  # a stream the command closed (the language server's stdout)
            pass
    os._exit(code)


if __name__ == "__main__":
    entry()
