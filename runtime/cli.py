"""`skilang run`: compile a task and execute its behaviour tree in simulated worlds.

Registered with the `skilang` command line through the `skilang.commands` entry-point group,
so the compiler never imports the runtime. This module stays light: the simulator is imported
only when the command runs.
"""

from __future__ import annotations

import argparse
import json
import sys

from skilang.runtime import cli_values
from skilang.runtime.render import CAMERAS, DEFAULT_SIZE, MAX_SIDE, MIN_SIDE, parse_size


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    r = sub.add_parser(
        "run",
        help="run a task's behaviour tree in simulated, randomised worlds",
        description="Compile FILE, sample N randomised worlds from the seed, run the behaviour "
        "tree in each (MuJoCo, iiwa 14, Cartesian impedance control) and report per world the "
        "outcome, duration and key metrics, and the success rate.",
    )
    r.add_argument("file", metavar="FILE")
    r.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SKILL.PARAM=VALUE",
        help="set a parameter of a planned skill, learnable (`learn`) or fixed (`param`), "
        "e.g. peg_insertion.radius=12mm, go_to_linear.speed=0.05m/s (repeatable; a value "
        "without a unit is in SI units)",
    )
    r.add_argument(
        "--policy",
        metavar="DIR#K",
        type=cli_values.policy,
        default=None,
        help="run Pareto solution K of the learning run in DIR (see skilang pareto), "
        "DIR#chosen, the one its validation on known starts picks (skilang validate), or a "
        "policy file (skilang export); --set values override its parameters",
    )
    r.add_argument("--seed", type=cli_values.seed, default=0, help="seed of the worlds (default 0)")
    r.add_argument(
        "--worlds", type=cli_values.worlds, default=1, metavar="N", help="worlds to run (>= 1)"
    )
    r.add_argument(
        "--starts",
        choices=("known", "unknown", "all"),
        default="known",
        help="which start configurations to draw from (default: known; unknown needs "
        "the task's randomize block to declare unknown ones)",
    )
    cli_values.add_episode_option(r)
    r.add_argument(
        "--require",
        type=cli_values.rate,
        default=None,
        metavar="P",
        help="exit 1 when fewer than P of the worlds succeed: a percentage (90%%) or a fraction "
        "(0.9), as `require success >= P` in a learn block",
    )
    r.add_argument("--json", action="store_true", help="one JSON document on stdout")
    r.add_argument(
        "--start",
        metavar="NAME",
        default=None,
        help="run every world from this start configuration of the task (one of its "
        "randomize block's known or unknown ones); the rest of each world is drawn as usual",
    )
    r.add_argument(
        "--video",
        metavar="PATH",
        default=None,
        help="render world 0 offscreen to PATH: .mp4 (H.264) or .webm (VP9), both play in "
        "browsers (see docs/runtime.md#rendering)",
    )
    r.add_argument(
        "--camera",
        choices=CAMERAS,
        default="tool",
        help="the video's camera: tool (default) follows the tool point from 0.3 m, "
        "overview shows the whole cell",
    )
    r.add_argument(
        "--video-size",
        metavar="WxH",
        type=_video_size,
        default=DEFAULT_SIZE,
        help=f"the video's frame size in pixels (default {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]}; "
        f"even sides within {MIN_SIDE}..{MAX_SIDE})",
    )
    r.add_argument(
        "--series",
        metavar="PATH",
        default=None,
        help="write world 0's time series (contact force, tool and reference positions, the "
        "behaviour tree's steps, 50 Hz) to PATH as JSON; with --video, of the same episode",
    )
    r.set_defaults(func=_cmd_run)


def _video_size(text: str) -> tuple[int, int]:
    try:
        return parse_size(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def _cmd_run(args: argparse.Namespace) -> int:
    # outputs first (a FIFO would block the writer after the whole episode): light checks,
    # before GL is probed or MuJoCo loaded
    try:
        for option, path in (("--video", args.video), ("--series", args.series)):
            if path is not None:
                cli_values.check_output_file(option, path)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if args.video:
        from skilang.runtime.render import RenderUnavailable, select_gl, video_codec

        try:
            video_codec(args.video)  # before probing GL (seconds)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        try:
            select_gl()  # before MuJoCo's first import, which binds the platform
        except RenderUnavailable as exc:
            print(f"error: --video: {exc}", file=sys.stderr)
            return 1
    try:
        from skilang.runtime.runner import RunError, run_task
        from skilang.runtime.watch_series import Watch
    except RuntimeError as exc:  # MuJoCo refuses an invalid MUJOCO_GL when it is imported
        print(f"error: cannot load the simulator: {exc}", file=sys.stderr)
        return 1

    watch = None
    if args.video or args.series:
        watch = Watch(args.video, args.camera, args.video_size, args.series)
    try:
        settings = [cli_values.parse_setting(s) for s in args.set]
        if args.policy is not None:
            from skilang.runtime.learning.cli import policy_parameters

            given = {name for name, _, _ in settings}
            chosen = policy_parameters(
                args.policy, args.file, warn=lambda w: print(f"warning: {w}", file=sys.stderr)
            )
            settings = [(k, float(v), None) for k, v in chosen.items() if k not in given] + settings
        report = run_task(
            args.file,
            settings=settings,
            seed=args.seed,
            worlds=args.worlds,
            starts=args.starts,
            episode_s=args.episode,
            progress=None if args.json else sys.stderr,
            start=args.start,
            watch=watch,
        )
    except (ValueError, OSError, RunError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if report is None:
        return 1
    worlds, successes = len(report["worlds"]), report["successes"]
    met = None if args.require is None else report["success_rate"] >= args.require
    if args.require is not None:
        # the same test as learning's `require success >= P` (the share of the worlds run)
        report["requirement"] = {"success_at_least": args.require, "met": met}
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        for w in report["worlds"]:
            print(
                f"  world {w['index']:>3}  {w['status']:<8} {w['duration_s']:6.2f} s  "
                f"start {w['start'] or '-':<7} {w['summary']}"
            )
        print(f"success rate: {report['success_rate'] * 100:.0f} % ({successes}/{worlds})")
    if all(w["status"] in ("invalid", "error") for w in report["worlds"]):
        print("error: no world could be run (see each world's message)", file=sys.stderr)
        return 1
    if met is False:
        print(
            f"error: {_worlds_succeeded(successes, worlds)} "
            f"({report['success_rate'] * 100:.4g} %), below the required "
            f"{args.require * 100:.4g} % (--require)",
            file=sys.stderr,
        )
        return 1
    if successes == 0 and not args.json:
        # said in words: a 0 % under the world rows is easy to miss; without --require it is
        # a result, not a failed command (exit 0)
        print(f"{_worlds_succeeded(0, worlds)}: see each world's message", file=sys.stderr)
    return 0


def _worlds_succeeded(successes: int, worlds: int) -> str:
    """`0 of 5 worlds succeeded`, `1 of 1 world succeeded`."""
    return f"{successes} of {worlds} world{'s' if worlds != 1 else ''} succeeded"
