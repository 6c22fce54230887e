"""`skilang export RUN_DIR#K|RUN_DIR#chosen [--out FILE] [--xml FILE] [--task FILE]`: a run's
solution as a policy file (policy_file.py; made by export.py) and/or the task's BehaviorTree.CPP
XML with the learned values in its ports (registered through the `skilang.commands` group).

Light at import: the run is read, and its task compiled, only when the command runs.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from skilang.diagnostics import printable


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="write a run's solution as a policy file and/or BehaviorTree.CPP XML",
        description="Write solution K of the learning run in RUN_DIR (RUN_DIR#chosen: the one "
        "its validation on known starts picks) as a policy file -- its parameters in SI with "
        "units, the task's content hash, the run and evaluation it came from, its learning and "
        "validation figures -- that `skilang run FILE --policy POLICY` accepts, and/or the "
        "task's BehaviorTree.CPP v4 XML with the learned values in the ports. Without --out "
        "and --xml the policy is printed on stdout.",
    )
    p.add_argument("solution", metavar="RUN_DIR#K", help="RUN_DIR#K or RUN_DIR#chosen")
    p.add_argument("--out", metavar="FILE", default=None, help="the policy file to write")
    p.add_argument("--xml", metavar="FILE", default=None, help="the BT.CPP XML to write")
    p.add_argument(
        "--task",
        metavar="FILE",
        default=None,
        help="the run's task file, where it moved (default: the one run.json names)",
    )
    p.set_defaults(func=_cmd_export)


def _cmd_export(args: argparse.Namespace) -> int:
    from skilang.fileio import atomic_write, check_output, error_text
    from skilang.runtime.learning.export import export_solution
    from skilang.runtime.learning.policy_file import write_policy

    folder, sep, which = args.solution.rpartition("#")
    if not sep or not folder or not re.fullmatch(r"[0-9]{1,18}|chosen", which):
        print(
            f"error: {printable(args.solution)!r}: expected RUN_DIR#K (K a solution's rank: "
            "0, 1, ...) or RUN_DIR#chosen",
            file=sys.stderr,
        )
        return 1
    for option, path in (("--out", args.out), ("--xml", args.xml)):
        if path is None:
            continue
        if not path or "\0" in path or Path(path).is_dir():
            print(f"error: {option} {printable(path)!r}: expected a file to write", file=sys.stderr)
            return 1
        try:  # a FIFO or device there, a missing folder: refused before the run is read
            check_output(path)
        except OSError as exc:
            reason = exc.strerror or str(exc)
            print(f"error: {option} {printable(path)}: cannot write: {reason}", file=sys.stderr)
            return 1
    written: list[str] = []
    try:
        exported = export_solution(Path(folder), which, args.task)
        for warning in exported.warnings:
            print(f"warning: {warning}", file=sys.stderr)
        # both are made before either is written: a refused tree leaves no policy behind
        xml = exported.xml() if args.xml is not None else None
        if args.out is not None:
            write_policy(args.out, exported.document)
            written.append(f"the policy to {printable(args.out)}")
        if xml is not None:
            atomic_write(Path(args.xml), xml.encode("utf-8"))
            written.append(f"the BT.CPP XML to {printable(args.xml)}")
    except ValueError as exc:  # also BtcppExportError, PolicyError, RunDirectoryError, ...
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # atomic: the file named is as it was
        print(f"error: {printable(error_text(exc))} (not written)", file=sys.stderr)
        return 1
    document = exported.document
    if not written:
        print(json.dumps(document, indent=2, allow_nan=False))
        return 0
    shown = ", ".join(f"{name}={p['shown']}" for name, p in document["parameters"].items())
    print(
        f"{document['task']}: solution #{document['rank']} (evaluation "
        f"{document['evaluation']}) of {printable(folder)}: {shown or 'no parameters'}"
    )
    for line in written:
        print(f"wrote {line}")
    return 0
