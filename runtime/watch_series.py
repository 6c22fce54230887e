"""The time series of one episode for plotting (`skilang run --series PATH`), and the recording
of world 0 that `skilang run` does for `--video` and `--series` (`Watch`, `watched_episode`:
one episode, both hooks).

`StepRecorder` is `run_episode`'s `on_tick` hook: after each tick of the behaviour tree (every
0.1 s of simulated time) it notes which plan step's skill changed status, so the steps become
intervals `[start_s, end_s]` at tick resolution. Nothing runs per control step: the other
series are read afterwards from the episode's trace (runtime/trace.py), decimated to
`SERIES_RATE_HZ`.

Document (`episode_series`), units in the `units` map; positions and forces in the world frame
(the robot's base frame, z up, the floor at z = 0):

- `t`: sample times (s), `SERIES_RATE_HZ` apart from 0;
- `tool`, `reference`: the tool point and the controller's reference (search overlay included)
  at `t` (m, [x, y, z]); `tool_height_m`: the tool point's world z (m);
- `contact`, `contact_N`: the contact force of the world on the robot side (N, [x, y, z], and
  its magnitude): the row of largest magnitude in the window `[t, t + 1 / rate)`, so that an
  impact shorter than a sample is not lost; null where the simulation gave no finite value;
- `steps`: `{index, skill, label, start_s, end_s, status, message}` in the order they started;
  `status` is the skill's when the interval ended: `success`, `failure`, `interrupted` (the
  tree stopped it) or `running` (the episode ended first); `message` its last feedback;
- `outcome`: `{status, success, duration_s, horizon_s, message, failed_step}`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import py_trees

from skilang.bt.skill_behaviour import SkillBehaviour
from skilang.bt.spec import TreeSpec
from skilang.fileio import atomic_write, error_text
from skilang.model import TaskModel
from skilang.runtime.cli_values import check_output_file
from skilang.runtime.episode import ControllerFactory, EpisodeResult, Rates, run_episode
from skilang.runtime.render import DEFAULT_SIZE, VideoRecorder, video_codec
from skilang.runtime.world import WorldInstance

Status = py_trees.common.Status

#: Samples per second of simulated time in the series (the trace has one row per 2 ms).
SERIES_RATE_HZ = 50

UNITS = {
    "t": "s",
    "tool": "m (world x, y, z)",
    "reference": "m (world x, y, z)",
    "tool_height_m": "m (world z of the tool point; the floor is z = 0)",
    "contact": "N (world x, y, z; on the robot side)",
    "contact_N": "N (magnitude of contact)",
    "steps.start_s": "s",
    "steps.end_s": "s",
    "outcome.duration_s": "s",
    "outcome.horizon_s": "s",
}

_RATES = Rates()
_TERMINAL = {Status.SUCCESS: "success", Status.FAILURE: "failure"}


@dataclass
class _Interval:
    node: SkillBehaviour
    start_s: float
    end_s: float | None = None
    status: str = "running"


@dataclass
class StepRecorder:
    """`on_tick(t, tree)` for `run_episode`: records when each plan step's skill runs."""

    intervals: list[_Interval] = field(default_factory=list)
    _skills: list[SkillBehaviour] | None = None
    _last: dict[int, Status] = field(default_factory=dict)
    _open: dict[int, _Interval] = field(default_factory=dict)

    def __call__(self, t: float, tree: py_trees.trees.BehaviourTree) -> None:
        if self._skills is None:
            self._skills = [n for n in tree.root.iterate() if isinstance(n, SkillBehaviour)]
        for node in self._skills:
            key, status = id(node), node.status
            if status == self._last.get(key, Status.INVALID):
                continue
            self._last[key] = status
            interval = self._open.get(key)
            if interval is None and status != Status.INVALID:
                # started this tick (a skill that finishes within its first tick included)
                interval = self._open[key] = _Interval(node, t)
                self.intervals.append(interval)
            if interval is not None and status != Status.RUNNING:
                interval.end_s = t
                interval.status = _TERMINAL.get(status, "interrupted")
                del self._open[key]

    def steps(self, end_s: float) -> list[dict[str, Any]]:
        """The intervals as the series' `steps`; the ones still open end at `end_s` (s)."""
        return [
            {
                "index": i.node.step.index,
                "skill": i.node.step.skill,
                "label": i.node.step.text(),
                "start_s": round(i.start_s, 3),
                "end_s": round(end_s if i.end_s is None else i.end_s, 3),
                "status": i.status,
                "message": str(i.node.feedback_message),
            }
            for i in self.intervals
        ]


def _rounded(a: np.ndarray, digits: int) -> list[Any]:
    """`a` as nested lists rounded to `digits`, non-finite values as None (JSON has no NaN)."""
    out: list[Any] = []
    for x in a.tolist():
        if isinstance(x, list):
            out.append([round(v, digits) if math.isfinite(v) else None for v in x])
        else:
            out.append(round(x, digits) if math.isfinite(x) else None)
    return out


def episode_series(
    result: EpisodeResult,
    steps: StepRecorder,
    control_dt: float,
    world: WorldInstance | None = None,
    parameters: Mapping[str, float | int | str] | None = None,
    rate_hz: int = SERIES_RATE_HZ,
) -> dict[str, Any]:
    """The series document of `result` (module docstring); `control_dt` (s) is the trace's row
    period, `world` and `parameters` are named in the document for the record."""
    trace = result.trace
    every = max(1, round(1.0 / (rate_hz * control_dt)))
    n = len(trace.t)
    rows = np.arange(0, n, every)
    force = np.linalg.norm(trace.contact, axis=1)
    # the window's largest force; a non-finite row (an unstable end) never wins over finite ones
    ranked = np.where(np.isfinite(force), force, -1.0)
    peaks = np.array(
        [r + int(np.argmax(ranked[r : r + every])) for r in rows], dtype=np.int64
    ).reshape(-1)
    document: dict[str, Any] = {
        "rate_hz": rate_hz,
        "units": UNITS,
        "t": _rounded(trace.t[rows], 3),
        "tool": _rounded(trace.tool[rows], 5),
        "reference": _rounded(trace.reference[rows], 5),
        "tool_height_m": _rounded(trace.tool[rows, 2], 5),
        "contact": _rounded(trace.contact[peaks], 3),
        "contact_N": _rounded(force[peaks], 3),
        "steps": steps.steps(result.duration_s),
        "outcome": {
            "status": result.status,
            "success": result.success,
            "duration_s": round(result.duration_s, 3),
            "horizon_s": result.horizon_s,
            "message": result.message,
            "failed_step": result.failed_step,
        },
    }
    if world is not None:
        document["world"] = {
            "index": world.index,
            "seed": world.seed,
            "start": next(iter(world.starts.values()), None),
            "noise": {k: round(v, 5) for k, v in world.samples.items()},
        }
    if parameters is not None:
        document["parameters"] = dict(parameters)
    return document


@dataclass(frozen=True)
class Watch:
    """What `skilang run` records of its first world, in the one episode it runs there: a
    video (`video` path, `camera` of render.CAMERAS, `size` (width, height) pixels) and/or the
    series document (`series` path)."""

    video: str | None = None
    camera: str = "tool"
    size: tuple[int, int] = DEFAULT_SIZE
    series: str | None = None

    def check(self) -> None:
        """Refuses, before anything is simulated, a video extension without a codec, or an
        output that cannot be one: in a folder that does not exist, or a FIFO, device or
        directory where the file goes (a FIFO would block the writer for good).

        Raises:
            ValueError: naming the option and the path."""
        if self.video is not None:
            video_codec(self.video)
        for option, path in (("--video", self.video), ("--series", self.series)):
            if path is not None:
                check_output_file(option, path)


class WatchError(RuntimeError):
    """A recording of world 0 that could not be written (the message names the file)."""


def watched_episode(
    task: TaskModel,
    tree: TreeSpec,
    world: WorldInstance,
    controller_factory: ControllerFactory,
    parameters: Mapping[str, float | int | str] | None,
    horizon_s: float,
    watch: Watch,
    rates: Rates = _RATES,
) -> tuple[EpisodeResult, dict[str, Any]]:
    """One episode of `run_episode`, recorded as `watch` asks; returns its result and what was
    written: `{"files": {"video": PATH, "series": PATH}, "video": {frames, fps, camera, size,
    codec}}` (the keys of what was asked; no video file for an episode without a control step,
    whose frame count is 0). An episode that raises leaves no video file.

    Raises:
        render.RenderError: rendering or encoding failed (the unfinished file is removed).
        WatchError: the series could not be written (the file is as it was)."""
    recorder = None
    if watch.video is not None:
        recorder = VideoRecorder(watch.video, watch.camera, watch.size, control_dt=rates.control_dt)
    steps = StepRecorder() if watch.series is not None else None
    try:
        result = run_episode(
            task,
            tree,
            world,
            controller_factory,
            parameters,
            horizon_s,
            rates,
            on_step=None if recorder is None else recorder.on_step,
            on_tick=steps,
        )
    except BaseException:
        if recorder is not None:
            recorder.abort()
        raise
    written: dict[str, Any] = {"files": {}}
    if recorder is not None:
        frames = recorder.close()
        if frames:  # none when the tree finished at its first tick, before any control step
            written["files"]["video"] = watch.video
        written["video"] = {
            "frames": frames,
            "fps": recorder.fps,
            "camera": watch.camera,
            "size": list(watch.size),
            "codec": recorder.codec.name,
        }
    if steps is not None and watch.series is not None:
        document = episode_series(result, steps, rates.control_dt, world, parameters)
        try:  # all at once: a full disk leaves no part of a series behind
            atomic_write(watch.series, (json.dumps(document, allow_nan=False) + "\n").encode())
        except OSError as exc:
            raise WatchError(f"--series {error_text(exc)}") from exc
        written["files"]["series"] = watch.series
    return result, written
