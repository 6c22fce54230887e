"""`skilang run --video/--camera/--video-size/--series/--start`: a close-up video and the time
series of one episode (runtime/render.py, runtime/watch_series.py), on real physics with short
episodes. The video tests are skipped, with each platform's reason, where no offscreen OpenGL
platform works (as tests/test_runtime.py's video test)."""

from __future__ import annotations

import io
import itertools
import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
import py_trees
import pytest
from helpers import ROOT, SEARCH, skilang

from skilang.bt.pytrees_builder import build_pytrees
from skilang.compiler import compile_file
from skilang.runtime import render
from skilang.runtime.episode import EpisodeResult
from skilang.runtime.runner import RunError, run_task
from skilang.runtime.trace import Trace
from skilang.runtime.watch_series import (
    SERIES_RATE_HZ,
    UNITS,
    StepRecorder,
    Watch,
    episode_series,
    watched_episode,
)
from skilang.runtime.world import WorldInstance, sample_world

PEG = str(ROOT / "tasks" / "peg_in_hole.sk")
PUSH = str(ROOT / "tasks" / "push.sk")
_SERIES = ("t", "tool", "reference", "tool_height_m", "contact", "contact_N")


def _gl() -> None:
    backend, reasons = render.available_gl()
    if backend is None:
        pytest.skip(f"no offscreen OpenGL platform works here: {reasons}")


def _frames(path: Path) -> tuple[tuple[int, int], list[np.ndarray]]:
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    return (w, h), [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]


def _check_series(series: dict[str, Any], duration_s: float) -> None:
    """Lengths agree with the rate and the episode, steps are ordered, units are stated."""
    assert series["rate_hz"] == SERIES_RATE_HZ and series["units"] == UNITS
    assert set(_SERIES) <= set(series["units"])
    n = len(series["t"])
    assert n == round(duration_s * SERIES_RATE_HZ)
    assert all(len(series[k]) == n for k in _SERIES)
    assert np.allclose(np.diff(series["t"]), 1.0 / SERIES_RATE_HZ)
    tool = np.array(series["tool"])
    assert tool.shape == (n, 3) and np.array(series["reference"]).shape == (n, 3)
    assert series["tool_height_m"] == [row[2] for row in series["tool"]]
    contact = np.array(series["contact"])
    assert np.allclose(np.linalg.norm(contact, axis=1), series["contact_N"], atol=2e-3)
    steps = series["steps"]
    assert steps, "no step was recorded"
    for s in steps:
        assert set(s) == {"index", "skill", "label", "start_s", "end_s", "status", "message"}
        assert 0.0 <= s["start_s"] <= s["end_s"] <= duration_s
        assert s["label"].startswith(f"{s['skill']}(")
    assert [s["start_s"] for s in steps] == sorted(s["start_s"] for s in steps)
    assert [s["index"] for s in steps] == sorted(s["index"] for s in steps)
    for before, after in itertools.pairwise(steps):
        assert before["end_s"] <= after["start_s"]  # one plan step runs at a time


@pytest.mark.slow
def test_the_video_and_the_series_come_from_one_episode(tmp_path: Path) -> None:
    """Tool camera, WebM, 320x240: frames at the asked size, one per 1/25 s of the episode,
    and a series whose outcome and contact peak are the run report's world 0."""
    _gl()
    video, series = tmp_path / "peg.webm", tmp_path / "peg.json"
    r = skilang(
        "run", PEG, "--episode", "2", "--json", "--video", str(video), "--video-size",
        "320x240", "--series", str(series), "--set", "peg_insertion.radius=12mm",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["files"] == {"video": str(video), "series": str(series)}
    assert report["video"] == {
        "frames": 50, "fps": 25, "camera": "tool", "size": [320, 240], "codec": "vp9",
    }  # fmt: skip
    size, frames = _frames(video)
    assert size == (320, 240) and len(frames) == 50
    assert frames[-1].std() > 10  # a rendered scene, not a blank frame
    document = json.loads(series.read_text())
    world = report["worlds"][0]
    _check_series(document, world["duration_s"])
    assert document["outcome"]["status"] == world["status"] == "timeout"
    assert document["steps"][0]["skill"] == "go_to_linear"
    assert document["steps"][-1]["status"] == "running"  # the time ran out in it
    assert document["world"]["start"] == world["start"]
    assert document["parameters"] == {"peg_insertion.radius": 0.012}
    assert round(max(document["contact_N"]), 2) == world["metrics"]["max_contact_N"]


@pytest.mark.slow
def test_the_overview_camera_at_the_default_size_as_mp4(tmp_path: Path) -> None:
    _gl()
    video = tmp_path / "push.mp4"
    r = skilang("run", PUSH, "--episode", "1", "--video", str(video), "--camera", "overview")
    assert r.returncode == 0, r.stderr
    assert f"wrote 25 frames to {video}" in r.stderr
    size, frames = _frames(video)
    assert size == render.DEFAULT_SIZE == (640, 480) and len(frames) == 25


@pytest.mark.slow
def test_a_series_of_a_successful_episode_closes_every_step(tmp_path: Path) -> None:
    """The hand-picked search inserts the peg: both steps end in success, back to back, and the
    series ends with the episode (no video, so no OpenGL needed)."""
    out, target = io.StringIO(), tmp_path / "peg.json"
    settings = [(k, v, None) for k, v in SEARCH.items()]
    report = run_task(PEG, settings, progress=out, start="home", watch=Watch(series=str(target)))
    assert report is not None and report["files"] == {"series": str(target)}
    document = json.loads(target.read_text())
    world = report["worlds"][0]
    assert world["status"] == "success" and world["start"] == "home"
    _check_series(document, world["duration_s"])
    assert [s["status"] for s in document["steps"]] == ["success", "success"]
    first, second = document["steps"]
    assert first["end_s"] == second["start_s"] and second["end_s"] == world["duration_s"]
    assert document["outcome"] == {
        "status": "success",
        "success": True,
        "duration_s": world["duration_s"],
        "horizon_s": 18.0,
        "message": "done",
        "failed_step": None,
    }
    assert f"wrote the series of world 0 to {target}" in out.getvalue()


def test_steps_that_finish_within_one_tick_are_recorded() -> None:
    """A dry run (symbolic skills succeed on their first tick): every plan step is an interval
    of zero length at the tick's time, in plan order."""
    compiled = compile_file(str(ROOT / "tasks" / "blocksworld.sk"))
    assert compiled.task and compiled.tree
    tree = build_pytrees(compiled.tree, compiled.task, "symbolic", {})
    recorder = StepRecorder()
    tree.add_post_tick_handler(lambda t: recorder(0.3, t))
    tree.tick()
    assert tree.root.status == py_trees.common.Status.SUCCESS
    steps = recorder.steps(end_s=1.0)
    assert [s["index"] for s in steps] == list(range(1, len(compiled.tree.run_nodes()) + 1))
    assert all(s["start_s"] == s["end_s"] == 0.3 and s["status"] == "success" for s in steps)


@pytest.mark.slow
def test_start_runs_every_world_from_that_configuration() -> None:
    report = run_task(PUSH, [], worlds=3, episode_s=0.2, start="u2", progress=None)
    assert report is not None and report["start"] == "u2"
    assert [w["start"] for w in report["worlds"]] == ["u2", "u2", "u2"]
    drawn = run_task(PUSH, [], worlds=3, episode_s=0.2, progress=None)
    assert drawn is not None  # the rest of each world is the one the seed draws
    assert [w["noise"] for w in drawn["worlds"]] == [w["noise"] for w in report["worlds"]]


def test_an_unknown_start_is_refused_naming_the_choices() -> None:
    with pytest.raises(RunError) as caught:
        run_task(PUSH, [], episode_s=0.2, start="u9", progress=None)
    assert str(caught.value) == (
        "--start u9: not a start configuration of the task (choices: home, start2, start3, "
        "start4, u1, u2)"
    )


@pytest.mark.slow
def test_bad_start_and_video_options_are_one_line_errors(tmp_path: Path) -> None:
    r = skilang("run", PUSH, "--start", "nowhere", "--episode", "0.2")
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == [
        "error: --start nowhere: not a start configuration of the task (choices: home, "
        "start2, start3, start4, u1, u2)"
    ]
    for size, why in (
        ("640", "expected WIDTHxHEIGHT in pixels, e.g. 640x480, not '640'"),
        ("641x480", "641x480: width and height must be even and within 64..1920 pixels"),
        ("4000x480", "4000x480: width and height must be even and within 64..1920 pixels"),
    ):
        r = skilang("run", PUSH, "--video", "v.mp4", "--video-size", size)
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert r.stderr.strip().splitlines()[-1].endswith(f"argument --video-size: {why}")
    r = skilang("run", PUSH, "--video", str(tmp_path / "v.avi"))
    assert r.returncode == 1 and r.stderr.strip().splitlines() == [
        f"error: --video {tmp_path / 'v.avi'}: the file must end in .mp4 or .webm (the "
        "container and codec follow the extension)"
    ]
    r = skilang("run", PUSH, "--series", str(tmp_path / "no" / "s.json"))
    assert r.returncode == 1 and r.stderr.strip().splitlines() == [
        f"error: --series {tmp_path / 'no' / 's.json'}: the folder {tmp_path / 'no'} does not exist"
    ]
    assert not list(tmp_path.iterdir())


def test_video_size_bounds() -> None:
    assert render.parse_size(" 1920X1080 ") == (1920, 1080)
    assert render.parse_size("64x64") == (64, 64)
    for bad in ("62x64", "0x0", "640x", "x480", "-640x480", "640*480"):
        with pytest.raises(ValueError):
            render.parse_size(bad)


class _NaNController:
    """A controller gone wrong: the episode ends unstable, its trace holds NaN."""

    last_wrench = np.zeros(6)

    def torques(self, state, command, dt):  # type: ignore[no-untyped-def]
        return np.full(7, np.nan)


def test_an_unstable_episode_s_series_is_valid_json(tmp_path: Path) -> None:
    compiled = compile_file(PEG)
    assert compiled.task and compiled.tree
    target = tmp_path / "s.json"
    result, written = watched_episode(
        compiled.task,
        compiled.tree,
        sample_world(compiled.task, 0, 0),
        lambda robot, scene: _NaNController(),
        {},
        5.0,
        Watch(series=str(target)),
    )
    assert result.status == "unstable" and written == {"files": {"series": str(target)}}

    def refuse(constant: str) -> None:
        raise AssertionError(f"{constant} is not JSON (a browser's JSON.parse refuses it)")

    document = json.loads(target.read_text(), parse_constant=refuse)
    assert document["outcome"]["status"] == "unstable"
    assert document["steps"][0]["status"] == "running"


def test_decimation_keeps_impacts_and_writes_no_nan() -> None:
    """Three 20 ms windows of a hand-made trace: the window's largest contact wins (an impact
    between two samples is kept), non-finite values become null."""
    n = 30
    trace = Trace(
        t=np.arange(n) * 0.002,
        tool=np.ones((n, 3)),
        reference=np.zeros((n, 3)),
        wrench=np.zeros((n, 6)),
        contact=np.zeros((n, 3)),
        tau=np.zeros((n, 7)),
        q=np.zeros((n, 7)),
        dq=np.zeros((n, 7)),
    )
    trace.contact[13] = [0.0, 30.0, 40.0]  # 50 N between the samples at 20 and 40 ms
    trace.contact[25:] = np.nan
    trace.tool[20] = [np.nan, 0.0, np.inf]
    world = WorldInstance(0, 0, {}, {}, {})
    result = EpisodeResult(False, "unstable", 0.06, 1.0, 0.0, None, "unstable", trace, world)
    document = episode_series(result, StepRecorder(), 0.002)
    json.dumps(document, allow_nan=False)
    assert document["t"] == [0.0, 0.02, 0.04]
    assert document["contact_N"] == [0.0, 50.0, 0.0]  # the finite rows of the last window
    assert document["contact"][1] == [0.0, 30.0, 40.0]
    assert document["tool"] == [[1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [None, 0.0, None]]
    assert document["tool_height_m"] == [1.0, 1.0, None]
    assert document["steps"] == [] and document["outcome"]["status"] == "unstable"


@pytest.mark.slow
def test_chromium_plays_both_containers(tmp_path: Path) -> None:
    """Debian's Chromium, headless through chromedriver, plays the WebM (VP9) and the MP4
    (H.264) in a `<video>` element: a duration, decodable frames, and playback advancing."""
    chromium, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if chromium is None or driver is None:
        pytest.skip("no Chromium or chromedriver (Debian: apt install chromium chromium-driver)")
    webdriver = pytest.importorskip("selenium.webdriver")
    _gl()
    for name in ("v.webm", "v.mp4"):
        r = skilang("run", PUSH, "--episode", "0.8", "--video-size", "160x120", "--video",
                    str(tmp_path / name))  # fmt: skip
        assert r.returncode == 0, r.stderr
        (tmp_path / f"{name}.html").write_text(f'<video id="v" src="{name}" muted></video>')
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu"):
        options.add_argument(argument)
    browser = webdriver.Chrome(service=webdriver.ChromeService(driver), options=options)
    state = "const v = document.getElementById('v'); return [v.duration, v.readyState, v.error];"
    try:
        for name in ("v.webm", "v.mp4"):
            browser.get((tmp_path / f"{name}.html").as_uri())
            deadline = time.time() + 20
            while (found := browser.execute_script(state))[1] < 2 and not found[2]:
                assert time.time() < deadline, f"{name}: {found}"
                time.sleep(0.05)
            assert found[2] is None and found[0] == pytest.approx(0.8, abs=0.05), (name, found)
            browser.execute_script("document.getElementById('v').play()")
            time.sleep(0.3)
            assert browser.execute_script("return document.getElementById('v').currentTime") > 0
    finally:
        browser.quit()
