"""Runs a compiled task in N randomised worlds and reports what happened in each."""

from __future__ import annotations

import sys
from typing import IO, Any

import numpy as np

from skilang import registry
from skilang.bt.skill_behaviour import declaration_mismatch
from skilang.bt.spec import TreeSpec
from skilang.compiler import CompileResult, compile_file
from skilang.diagnostics import render_text
from skilang.model import ParameterDomain, TaskModel
from skilang.runtime.control_adapter import make_controller
from skilang.runtime.episode import EpisodeResult, run_episode
from skilang.runtime.render import RenderError
from skilang.runtime.scene import build_scene, place_start
from skilang.runtime.watch_series import Watch, WatchError, watched_episode
from skilang.runtime.world import (
    StartSet,
    WorldError,
    WorldInstance,
    check_start_set,
    nominal_world,
    sample_world,
    start_names,
    start_pool,
    task_arm,
)
from skilang.scenario import Scenario
from skilang.units import UnitError, parse_unit, si_dim

#: The compiler's warnings `skilang run` repeats: they say why the worlds will fail (the
#: others, an unused object or a learn setting, are `skilang compile`'s to report).
RUN_WARNINGS = frozenset({"W109"})


class RunError(Exception):
    """A run that cannot start: a bad --set, a task that does not compile, skills without an
    implementation, a world or start configuration the robot cannot run in."""


def check_runnable(
    task: TaskModel, tree: TreeSpec, starts: StartSet = "known", start: str | None = None
) -> None:
    """Refuses, before anything is simulated, a task the runtime cannot execute: planned skills
    without an implementation (skilang.registry), not exactly one Arm, a start set the task does
    not declare, a world model whose poses do not resolve, a `start` that is none of the task's
    start configurations, or a start configuration (`start`, else the ones `starts` draws
    from) with the wrong joint count, beyond the joint limits or in collision in the nominal
    world.

    Raises:
        RunError: naming the skills, objects, joints or contacts at fault.
    """
    missing: list[str] = []
    mismatched: list[str] = []
    for skill in dict.fromkeys(node.skill for node in tree.run_nodes()):
        try:
            implementation = registry.implementation(skill)
        except registry.MissingImplementation:
            missing.append(skill)
            continue
        except (LookupError, TypeError, ImportError) as exc:
            raise RunError(str(exc)) from exc
        declared = task.skill(skill)
        why = None if declared is None else declaration_mismatch(implementation, declared)
        if why is not None:
            mismatched.append(why)
    if mismatched:
        raise RunError(
            f"the installed skill implementations do not fit this task: {'; '.join(mismatched)}"
            " (rename the task's skill, or install an implementation for it)"
        )
    if missing:
        raise RunError(
            f"no implementation is installed for the planned skill{'s' if len(missing) > 1 else ''}"
            f" {', '.join(missing)}: `skilang run` executes implementations registered in the "
            f"entry-point group '{registry.GROUP}' (docs/runtime.md#skills); `skilang compile` "
            "plans without them"
        )
    try:
        arm = task_arm(task)
        check_start_set(task, starts)
        world = nominal_world(task)
        scene = build_scene(task, world, arm)
        names = [world.ref(arm, "start")]
        choices = start_names(task, "known") + start_names(task, "unknown")
        if start is not None and start not in choices:
            raise WorldError(
                f"--start {start}: not a start configuration of the task (choices: "
                f"{', '.join(choices)})"
            )
        for choice in task.randomization.starts:
            names += [start] if start is not None else start_pool(choice, starts)
        for name in dict.fromkeys(n for n in names if n is not None):
            place_start(scene, world, name)
    except WorldError as exc:
        raise RunError(str(exc)) from exc


def resolve_settings(
    scenario: Scenario, settings: list[tuple[str, float, str | None]], fixed: bool = False
) -> dict[str, float | int | str]:
    """`--set` values in SI units, checked against the parameters of the planned skills: the
    learnable ones and, with `fixed`, the fixed ones (`param`, `fix`) too; without it a fixed
    one is refused with the `free SKILL.PARAM` that makes it learnable."""
    out: dict[str, float | int | str] = {}
    for name, value, unit in settings:
        p = _setting_domain(scenario, name, fixed)
        if p.type == "choice":
            raise RunError(
                f"--set {name}: a choice of {', '.join(p.choices)}; --set takes a number"
            )
        if unit is not None:
            try:
                u = parse_unit(unit)
            except UnitError as exc:
                raise RunError(f"--set {name}: {exc}") from exc
            if u.dim != si_dim(p.unit):
                raise RunError(f"--set {name}: '{unit}' is not a unit of {p.unit}")
            value = u.to_si(value)
        if p.low is not None and p.high is not None and not p.low <= value <= p.high:
            raise RunError(f"--set {name}: {value:g} {p.unit} is outside [{p.low:g}, {p.high:g}]")
        out[name] = round(value) if p.type == "int" else value
    return out


def _setting_domain(scenario: Scenario, name: str, fixed: bool) -> ParameterDomain:
    """The domain of the planned skill parameter `name` (qualified), or RunError saying what
    the name is instead."""
    learnable = scenario.parameter(name)
    if learnable is not None:
        return learnable
    if any(f.name == name for f in scenario.fixed):
        skill, _, parameter = name.partition(".")
        declared = scenario.task.skill(skill)
        domain = None if declared is None else declared.parameter(parameter)
        if fixed and domain is not None:
            return domain
        raise RunError(
            f"--set {name}: a fixed parameter of the plan, not a learnable one; to learn it, "
            f"free it in the task's learn block: `free {name}`"
        )
    learnables = ", ".join(x.name for x in scenario.parameters) or "none"
    if not fixed:
        raise RunError(
            f"--set {name}: not a learnable parameter of the plan (learnable: {learnables})"
        )
    fixed_names = ", ".join(f.name for f in scenario.fixed) or "none"
    raise RunError(
        f"--set {name}: not a parameter of a planned skill (learnable: {learnables}; "
        f"fixed: {fixed_names})"
    )


def summarize(result: EpisodeResult) -> dict[str, Any]:
    """An episode's metrics for `skilang run --json`: the contact-force peaks of the robot side
    (runtime/trace.py `contact_peaks`: the episode's, the touchdown's and the time of the first
    contact, s), the largest commanded force (sum of |F_x|, |F_y|, |F_z|, N) and the free
    objects' final positions (m, world)."""
    trace = result.trace
    peaks = result.peaks
    wrench = float(np.abs(trace.wrench[:, :3]).sum(axis=1).max()) if len(trace.t) else 0.0
    final = {k: [round(float(x), 4) for x in v[-1]] for k, v in trace.objects.items() if len(v)}
    first = peaks.first_contact_s
    return {
        "max_contact_N": round(peaks.max_N, 2),
        "touchdown_N": round(peaks.touchdown_N, 2),
        "first_contact_s": None if first is None else round(first, 3),
        "touchdowns": peaks.touchdowns,
        "max_wrench_N": round(wrench, 2),
        "objects_final_m": final,
    }


def run_task(
    path: str,
    settings: list[tuple[str, float, str | None]],
    seed: int = 0,
    worlds: int = 1,
    starts: StartSet = "known",
    episode_s: float | None = None,
    progress: IO[str] | None = sys.stderr,
    start: str | None = None,
    watch: Watch | None = None,
) -> dict[str, Any] | None:
    """Runs `worlds` worlds of the run seeded `seed`, each from a start configuration drawn
    from `starts` (or from `start`, always), and reports them; `watch` records the first
    world's episode (a video, the series), and the report names what it wrote.

    Raises:
        RunError: the run cannot start, or `watch`'s recording failed."""
    if watch is not None:
        watch.check()
    compiled: CompileResult = compile_file(path)
    for d in compiled.diagnostics:
        if (d.severity == "error" or d.code in RUN_WARNINGS) and progress is not None:
            print(render_text(d, compiled.sources), file=progress)
    if not compiled.ok:
        raise RunError("the task does not compile (see the diagnostics above)")
    assert compiled.task and compiled.tree and compiled.scenario
    task, tree, scenario = compiled.task, compiled.tree, compiled.scenario
    parameters = resolve_settings(scenario, settings, fixed=True)
    learned = {k: v for k, v in parameters.items() if scenario.parameter(k) is not None}
    tree = tree.with_fixed({k: v for k, v in parameters.items() if k not in learned})
    check_runnable(task, tree, starts, start)
    if episode_s is None:
        episode_s = task.learn_settings.episode_s
    horizon = episode_s
    factory = make_controller
    rows = []
    written: dict[str, Any] | None = None
    for i in range(worlds):
        world: WorldInstance | None = None
        try:
            world = sample_world(task, seed, i, starts, start)
            if i == 0 and watch is not None:
                result, written = watched_episode(
                    task, tree, world, factory, learned, horizon, watch
                )
            else:
                result = run_episode(task, tree, world, factory, learned, horizon)
        except RenderError as exc:
            raise RunError(
                f"offscreen rendering failed ({exc}); see docs/runtime.md#rendering"
            ) from exc
        except WatchError as exc:  # an output of the recording that could not be written
            raise RunError(str(exc)) from exc
        except WorldError as exc:  # a randomised value the robot cannot start from
            rows.append(_unrun(i, "invalid", str(exc), world))
        except Exception as exc:  # a failing episode is recorded, as learning records it
            rows.append(_unrun(i, "error", f"{type(exc).__name__}: {exc}", world))
        else:
            rows.append(_row(i, world.starts, world.samples, result))
        if progress is not None:
            row = rows[-1]
            print(f"world {i}: {row['status']} ({row['wall_s']:.1f} s wall)", file=progress)
    successes = sum(1 for r in rows if r["success"])
    if watch is not None and written is None:
        asked = " and ".join(
            o for o, p in (("--video", watch.video), ("--series", watch.series)) if p
        )
        raise RunError(f"{asked} record world 0, which could not run: {rows[0]['message']}")
    report = {
        "task": task.name,
        "seed": seed,
        "starts": starts,
        "start": start,
        "parameters": parameters,
        "success_rate": successes / max(len(rows), 1),
        "successes": successes,
        "worlds": rows,
    }
    if written is not None:
        report.update(written)
        if progress is not None:
            files = written["files"]
            if "video" in files:
                print(
                    f"wrote {written['video']['frames']} frames to {files['video']}", file=progress
                )
            elif "video" in written:
                print("wrote no video: world 0 ended before its first control step", file=progress)
            if "series" in files:
                print(f"wrote the series of world 0 to {files['series']}", file=progress)
    return report


def _row(
    i: int, starts: dict[str, str], samples: dict[str, float], result: EpisodeResult
) -> dict[str, Any]:
    info = summarize(result)
    return {
        "index": i,
        "status": result.status,
        "success": result.success,
        "duration_s": round(result.duration_s, 3),
        "wall_s": round(result.wall_s, 3),
        "start": next(iter(starts.values()), None),
        "noise": {k: round(v, 5) for k, v in samples.items()},
        "failed_step": result.failed_step,
        "message": result.message,
        "metrics": info,
        "summary": (
            f"{result.message}; touchdown {info['touchdown_N']} N, "
            f"max contact {info['max_contact_N']} N"
        ),
    }


def _unrun(i: int, status: str, message: str, world: WorldInstance | None) -> dict[str, Any]:
    """The row of a world that was not simulated (`invalid`) or whose episode raised (`error`),
    with its start and noise where it was sampled."""
    return {
        "index": i,
        "status": status,
        "success": False,
        "duration_s": 0.0,
        "wall_s": 0.0,
        "start": next(iter(world.starts.values()), None) if world else None,
        "noise": {k: round(v, 5) for k, v in world.samples.items()} if world else {},
        "failed_step": None,
        "message": message,
        "metrics": {},
        "summary": message,
    }
