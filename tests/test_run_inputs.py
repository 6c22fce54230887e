"""`skilang run` on inputs the runtime cannot execute: every one gets a clear `error: ...` (or,
where a randomised value is at fault, a per-world `invalid` status) and never a traceback.
Real compiler, real MuJoCo scenes; the few episodes run are a fraction of a second long."""

from __future__ import annotations

import io
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from helpers import PICK_WITH_A_PEG_TOOL, skilang
from hypothesis import given, settings
from hypothesis import strategies as st

from skilang.compiler import CompileResult, compile_file
from skilang.frontend import check_file
from skilang.model import TaskModel
from skilang.runtime import plugins, render, robot, tools
from skilang.runtime.runner import RunError, check_runnable, run_task
from skilang.runtime.scene import OBJECT_PREFIX, StartError, build_scene, place_start
from skilang.runtime.world import (
    WorldError,
    WorldInstance,
    WorldObjectState,
    _resolved,
    nominal_world,
    task_arm,
)

ROOT = Path(__file__).resolve().parent.parent
PEG = (ROOT / "tasks" / "peg_in_hole.sk").read_text()
PUSH = (ROOT / "tasks" / "push.sk").read_text()
HOME = "home: Pose { joints (0, 0.2652, 0, -1.5307, 0, 1.3456, 0) rad }"


@pytest.fixture(scope="module")
def peg() -> TaskModel:
    task = check_file(str(ROOT / "tasks" / "peg_in_hole.sk")).task
    assert task is not None
    return task


PEG_STARTS = """    arm.start from known { home, start2, start3, start4, start5 }
    unknown { u1, u2, u3, u4, u5, u6, u7, u8, u9, u10 }
"""


def _variant(tmp_path: Path, text: str, *edits: tuple[str, str], regex: bool = False) -> Path:
    for old, new in edits:
        changed = re.sub(old, new, text) if regex else text.replace(old, new)
        assert changed != text, f"edit {old!r} changed nothing"
        text = changed
    path = tmp_path / "task.sk"
    path.write_text(text)
    return path


def _compiled(path: Path) -> CompileResult:
    result = compile_file(str(path))
    assert result.ok, [d.message for d in result.diagnostics]
    return result


def _run(path: Path, **options: object) -> dict:  # type: ignore[type-arg]
    report = run_task(str(path), [], progress=io.StringIO(), **options)  # type: ignore[arg-type]
    assert report is not None
    return report


def _no_traceback(r: object) -> None:
    assert "Traceback" not in r.stderr, r.stderr  # type: ignore[attr-defined]


# ---- skills without an implementation, the arm ------------------------------------------


@pytest.mark.parametrize(
    ("task", "skills"),
    [("blocksworld.sk", ["pick_up", "put_down", "stack", "unstack"])],
)
def test_skills_without_implementation_are_named(task: str, skills: list[str]) -> None:
    r = skilang("run", f"tasks/{task}", timeout=120)
    _no_traceback(r)
    assert r.returncode == 1
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("error: no implementation is installed for the planned skill")
    for skill in skills:
        assert re.search(rf"\b{skill}\b", line), line
    assert "skilang.skills" in line


def test_a_skill_declared_otherwise_than_its_implementation_is_refused() -> None:
    # the classic gripper domain declares its own pick(b, r, g); the installed pick takes
    # (arm, obj, where, approach): found by name, it cannot run this declaration
    r = skilang("run", "tasks/gripper.sk", timeout=120)
    _no_traceback(r)
    assert r.returncode == 1
    (line,) = r.stderr.strip().splitlines()
    assert "pick(b, r, g) is declared" in line and "(arm, obj, where, approach)" in line


def test_the_arm_is_the_tasks_object_of_type_arm(tmp_path: Path) -> None:
    path = _variant(tmp_path, PEG, (r"\barm\b", "manipulator"), regex=True)
    compiled = _compiled(path)
    assert compiled.task and compiled.tree
    assert task_arm(compiled.task) == "manipulator"
    scene = build_scene(compiled.task, nominal_world(compiled.task))
    assert scene.arm == "manipulator" and scene.tool == "peg"
    report = _run(path, episode_s=0.3)
    assert [w["status"] for w in report["worlds"]] == ["timeout"]


def test_a_task_with_two_arms_or_none_is_refused(tmp_path: Path) -> None:
    two = _variant(tmp_path, PEG, (HOME, HOME + "\n    arm2: Arm { robot iiwa, start home }"))
    compiled = _compiled(two)
    assert compiled.task and compiled.tree
    with pytest.raises(RunError, match=r"2 objects of type Arm \(arm, arm2\)"):
        check_runnable(compiled.task, compiled.tree)
    blocks = check_file(str(ROOT / "tasks" / "blocksworld.sk")).task
    assert blocks is not None
    with pytest.raises(WorldError, match="no object of type Arm"):
        task_arm(blocks)


# ---- poses ---------------------------------------------------------------------------


def _world(objects: dict[str, dict[str, object]]) -> WorldInstance:
    states = {n: WorldObjectState(n, "Pose", dict(p)) for n, p in objects.items()}
    return WorldInstance(0, 0, states, {}, {})


def test_relative_to_cycles_and_unplaced_references_are_world_errors() -> None:
    with pytest.raises(WorldError, match=r"cycle: a -> b -> c -> a"):
        _resolved(
            _world(
                {"a": {"relative_to": "b"}, "b": {"relative_to": "c"}, "c": {"relative_to": "a"}}
            )
        )
    with pytest.raises(WorldError, match=r"cycle: s -> s"):
        _resolved(_world({"s": {"relative_to": "s"}}))
    with pytest.raises(WorldError, match=r"'p' is relative_to 'home', which has no position"):
        _resolved(_world({"home": {"joints": np.zeros(7)}, "p": {"relative_to": "home"}}))
    with pytest.raises(WorldError, match=r"'p' is relative_to 'ghost', which is not a world"):
        _resolved(_world({"p": {"relative_to": "ghost"}}))


def test_a_long_relative_to_chain_resolves_without_recursion() -> None:
    n = 5_000
    objects: dict[str, dict[str, object]] = {"p0": {"position": np.zeros(3)}}
    for i in range(1, n):
        objects[f"p{i}"] = {"relative_to": f"p{i - 1}", "offset": np.array([0.0, 0.0, 1e-3])}
    world = _resolved(_world(dict(reversed(objects.items()))))
    assert world.objects[f"p{n - 1}"].position == pytest.approx([0, 0, (n - 1) * 1e-3])


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.one_of(st.none(), st.integers(0, 7), st.just("placed"), st.just("joints")),
        min_size=1,
        max_size=8,
    )
)
def test_any_relative_to_graph_resolves_or_is_a_world_error(links: list[object]) -> None:
    """Each object is placed, has joints only, or is relative_to another (by index, possibly
    itself or one missing): resolution either places every relative object or raises
    WorldError, nothing else."""
    objects: dict[str, dict[str, object]] = {}
    for i, link in enumerate(links):
        if link == "placed":
            objects[f"o{i}"] = {"position": np.array([i, 0.0, 0.0])}
        elif link == "joints":
            objects[f"o{i}"] = {"joints": np.zeros(7)}
        elif link is None:
            objects[f"o{i}"] = {}
        else:
            objects[f"o{i}"] = {"relative_to": f"o{link}", "offset": np.ones(3)}
    try:
        world = _resolved(_world(objects))
    except WorldError as exc:
        assert "relative_to" in str(exc) or "cycle" in str(exc)
    else:
        for name, props in objects.items():
            if "relative_to" in props:
                assert world.objects[name].position is not None


def _refused_run(path: Path, culprit: str) -> subprocess.CompletedProcess[str] | None:
    """`skilang run` of a task the runtime must refuse: its result (exit 1, no traceback), or
    None where the compiler refuses the task first with a diagnostic naming `culprit`."""
    compiled = compile_file(str(path))
    if not compiled.ok:
        assert any(culprit in d.message for d in compiled.diagnostics)
        return None
    r = skilang("run", str(path), timeout=120)
    _no_traceback(r)
    assert r.returncode == 1
    return r


def test_a_pose_relative_to_an_object_without_position_fails_the_run_cleanly(
    tmp_path: Path,
) -> None:
    path = _variant(tmp_path, PEG, ("relative_to box", "relative_to home"))
    r = _refused_run(path, "home")
    if r is None:
        return
    assert "'above_box' is relative_to 'home', which has no position" in r.stderr


# ---- start sets and command-line values ------------------------------------------------


def test_unknown_starts_on_a_task_without_them_is_refused(tmp_path: Path) -> None:
    path = _variant(
        tmp_path, PEG, ("\n    unknown { u1, u2, u3, u4, u5, u6, u7, u8, u9, u10 }", "")
    )
    compiled = _compiled(path)
    assert compiled.task and compiled.tree
    with pytest.raises(RunError, match=r"arm\.start declares no unknown start configurations"):
        check_runnable(compiled.task, compiled.tree, "unknown")
    check_runnable(compiled.task, compiled.tree, "all")  # the known ones are all there is
    none = _variant(tmp_path, PEG, (PEG_STARTS, ""))
    compiled = _compiled(none)
    assert compiled.task and compiled.tree
    for starts in ("unknown", "all"):
        with pytest.raises(RunError, match=f"--starts {starts}: the task draws no start"):
            check_runnable(compiled.task, compiled.tree, starts)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("--episode", "inf"),
        ("--episode", "1e9"),
        ("--episode", "0"),
        ("--episode", "-1"),
        ("--episode", "nan"),
        ("--worlds", "0"),
        ("--worlds", "-3"),
        ("--seed", "-1"),
        ("--seed", "1" + "0" * 40),
        ("--policy", "nowhere"),
        ("--require", "90"),  # a percentage takes %
        ("--require", "120%"),
        ("--require", "0"),
        ("--require", "most"),
    ],
)
def test_bad_command_line_values_are_usage_errors(option: str, value: str) -> None:
    r = skilang("run", "tasks/peg_in_hole.sk", option, value, timeout=60)
    _no_traceback(r)
    assert r.returncode == 2
    assert f"error: argument {option}" in r.stderr


def test_unknown_starts_on_the_command_line(tmp_path: Path) -> None:
    path = _variant(
        tmp_path, PEG, ("\n    unknown { u1, u2, u3, u4, u5, u6, u7, u8, u9, u10 }", "")
    )
    r = skilang("run", str(path), "--starts", "unknown", timeout=120)
    _no_traceback(r)
    assert r.returncode == 1
    assert r.stderr.strip().splitlines()[-1].startswith("error: --starts unknown:")


# ---- a required success rate, a run where nothing succeeds -----------------------------


@pytest.mark.slow
def test_require_fails_a_run_below_it_and_a_run_without_success_says_so() -> None:
    short = ("run", "tasks/peg_in_hole.sk", "--worlds", "2", "--episode", "1")  # never inserts
    r = skilang(*short, timeout=120)
    _no_traceback(r)
    assert r.returncode == 0, r.stderr  # a measurement: no requirement, no failed command
    assert "success rate: 0 % (0/2)" in r.stdout
    assert r.stderr.strip().splitlines()[-1] == "0 of 2 worlds succeeded: see each world's message"
    r = skilang(*short, "--require", "50%", timeout=120)
    assert r.returncode == 1
    assert r.stderr.strip().splitlines()[-1] == (
        "error: 0 of 2 worlds succeeded (0 %), below the required 50 % (--require)"
    )
    r = skilang(*short, "--require", "0.5", "--json", timeout=120)
    assert r.returncode == 1 and "below the required 50 %" in r.stderr
    assert json.loads(r.stdout)["requirement"] == {"success_at_least": 0.5, "met": False}
    # the hand-picked spiral search inserts (docs/runtime.md, Measurements): met, exit 0
    hand_picked = ("--set", "peg_insertion.force=-3N", "--set", "peg_insertion.radius=12mm",
                   "--set", "peg_insertion.path_velocity=0.03")  # fmt: skip
    r = skilang("run", "tasks/peg_in_hole.sk", "--seed", "1", *hand_picked, "--require", "100%",
                "--json", timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["successes"] == 1 and report["requirement"]["met"] is True


def test_a_peg_tool_without_a_held_peg_is_named_as_such(tmp_path: Path) -> None:
    path = tmp_path / "pick.sk"
    path.write_text(PICK_WITH_A_PEG_TOOL)
    progress = io.StringIO()
    report = run_task(str(path), [], progress=progress)
    assert report is not None
    shown = progress.getvalue()
    # the compiler's located warning, before the worlds
    assert f"{path}:3:28: warning[W109]: arm 'arm' has the tool \"peg\"" in shown
    assert shown.index("warning[W109]") < shown.index("world 0:")
    (world,) = report["worlds"]
    assert world["status"] == "failure" and "pick" in (world["failed_step"] or "")
    # the world's reason names the tool the task chose, not what it mounted (nothing)
    assert "the arm's tool 'peg' cannot grasp" in world["message"]
    assert "'none'" not in world["message"]


# ---- start configurations --------------------------------------------------------------


@pytest.mark.parametrize(
    ("joints", "message"),
    [
        ("(0, 0.2652)", r"start 'home' has 2 joint values; the iiwa14 has 7 joints"),
        ("(0.5)", r"start 'home' has 1 joint value; the iiwa14 has 7 joints"),
        (f"({', '.join(['0.1'] * 20)})", r"start 'home' has 20 joint values"),
        (
            "(0, 2.5, 0, -1.5307, 0, 1.3456, 0)",
            r"start 'home': joint2 = 2.5 rad is beyond its limit \[-2.094, 2.094\] rad",
        ),
        (
            "(0, 0.2652, 0, -1.5307, 0, 1.3456, 3.2)",
            r"start 'home': joint7 = 3.2 rad is beyond its limit \[-3.054, 3.054\] rad",
        ),
        (
            "(0, 1.3, 0, -0.5, 0, 1.3, 0)",
            r"start 'home' puts the robot in collision: the tool is \d+\.\d mm inside the table",
        ),
        (
            "(0, 1.4, 0, -0.6, 0, 1.3, 0)",
            r"start 'home' puts the robot in collision: the robot's link5 is \d+\.\d mm inside "
            r"object 'box'",
        ),
    ],
)
def test_a_start_the_robot_cannot_take_is_refused_before_simulating(
    peg: TaskModel, joints: str, message: str
) -> None:
    values = [float(x) for x in joints.strip("()").split(",")]
    world = nominal_world(peg)
    world.obj("home").props["joints"] = np.array(values)
    scene = build_scene(peg, world)
    with pytest.raises(StartError, match=message):
        place_start(scene, world)


def test_a_start_with_the_wrong_joint_count_fails_the_run_cleanly(tmp_path: Path) -> None:
    path = _variant(
        tmp_path, PEG, (PEG_STARTS, ""), (HOME, "home: Pose { joints (0, 0.2652) rad }")
    )
    r = _refused_run(path, "home")
    if r is None:
        return
    assert r.stderr.strip().splitlines()[-1] == (
        "error: start 'home' has 2 joint values; the iiwa14 has 7 joints"
    )


def test_every_start_of_the_example_tasks_is_valid() -> None:
    """The nominal home and every known and unknown start of the shipped tasks are inside the
    limits and collision-free (so the checks refuse nothing real)."""
    for name in ("peg_in_hole.sk", "push.sk"):
        compiled = _compiled(ROOT / "tasks" / name)
        assert compiled.task and compiled.tree
        check_runnable(compiled.task, compiled.tree, "all")


def test_a_randomised_start_beyond_the_limits_is_its_own_world_status(tmp_path: Path) -> None:
    path = _variant(
        tmp_path,
        PEG,
        (PEG_STARTS, "    home.joints.y += uniform(0, 2.5) rad\n"),
    )
    report = _run(path, worlds=6, episode_s=0.2, seed=0)
    statuses = [w["status"] for w in report["worlds"]]
    assert "invalid" in statuses and "timeout" in statuses, statuses
    assert any("beyond its limit" in w["message"] for w in report["worlds"])
    for w in report["worlds"]:
        if w["status"] == "invalid":
            assert re.fullmatch(
                r"start 'home': joint2 = \d\.\d+ rad is beyond its limit \[-2.094, 2.094\] rad "
                r"\(iiwa14\)|start 'home' puts the robot in collision: .* mm inside .*",
                w["message"],
            ), w["message"]
            assert not w["success"] and "home.joints.y" in w["noise"]
            if "beyond its limit" in w["message"]:
                assert w["noise"]["home.joints.y"] > 2.0944 - 0.2652


def test_the_start_check_leaves_a_valid_start_as_it_was() -> None:
    task = check_file(str(ROOT / "tasks" / "peg_in_hole.sk")).task
    assert task is not None
    world = nominal_world(task)
    scene = build_scene(task, world)
    place_start(scene, world)
    assert scene.data.qpos[:7] == pytest.approx(world.joints("home"))
    world.obj("home").props["joints"] = np.array([0, 0.2652, 0, -1.5307, 0, 1.3456, np.nan])
    with pytest.raises(StartError, match="joint7 is nan"):
        place_start(scene, world)


# ---- object names the scene uses itself ---------------------------------------------------


def test_objects_named_like_the_scene_s_own_parts_work(tmp_path: Path) -> None:
    path = _variant(
        tmp_path,
        PEG,
        (r"\babove_box\b", "flange"),
        (r"\bbox\b", "table"),
        (r'(?<!")\bpeg\b(?!")', "base"),
        (r"\bhome\b", "link1"),
        regex=True,
    )
    compiled = _compiled(path)
    assert compiled.task and compiled.tree
    scene = build_scene(compiled.task, nominal_world(compiled.task))
    m = scene.model
    assert m.body(f"{OBJECT_PREFIX}table").id > 0 and m.body("table").id > 0
    assert m.site(f"{OBJECT_PREFIX}flange/marker").id != scene.flange_site
    assert m.body_pos[scene.objects["table"].body][2] == pytest.approx(0.30)
    report = _run(path, episode_s=0.3)
    assert [w["status"] for w in report["worlds"]] == ["timeout"]
    push = _variant(tmp_path, PUSH, (r"\bcrate\b", "link1"), (r"\bhome\b", "tool_tip"), regex=True)
    compiled = _compiled(push)
    assert compiled.task and compiled.tree
    scene = build_scene(compiled.task, nominal_world(compiled.task))
    assert scene.model.body(scene.free_bodies["link1"]).name == f"{OBJECT_PREFIX}link1"
    assert _run(push, episode_s=0.3)["worlds"][0]["status"] == "timeout"


# ---- tools and robots: the entry points are the one source --------------------------------


def _defined(module: object, kind: type | None = None) -> set[str]:
    names = set()
    for name, value in vars(module).items():
        if name.startswith("_") or isinstance(value, type):
            continue
        if kind is not None:
            if isinstance(value, kind):
                names.add(name)
        elif callable(value) and getattr(value, "__module__", None) == module.__name__:  # type: ignore[attr-defined]
            names.add(name)
    return names


def test_the_runtime_s_tools_and_robots_are_exactly_the_entry_points() -> None:
    assert plugins.names(plugins.TOOLS_GROUP) == ("gripper", "none", "peg", "pusher")
    assert _defined(tools) == set(plugins.names(plugins.TOOLS_GROUP))
    for name in plugins.names(plugins.TOOLS_GROUP):
        assert plugins.tool(name) is getattr(tools, name)
    assert tools.DEFAULT_TOOL in plugins.names(plugins.TOOLS_GROUP)
    robots = {
        getattr(robot, n).name: getattr(robot, n) for n in _defined(robot, robot.RobotDescription)
    }
    assert set(robots) == set(plugins.names(plugins.ROBOTS_GROUP)) == {"fr3", "iiwa14"}
    assert plugins.DEFAULT_ROBOT == "iiwa14"
    for name, description in robots.items():
        assert plugins.robot(name) is description
        model = mujoco.MjModel.from_xml_path(str(description.mjcf))
        assert model.body(description.mount_body).id > 0
        assert model.site(description.flange_site).id >= 0
        assert int(np.sum(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)) >= description.arm.n
        assert model.nu >= description.arm.n  # a motor per arm joint


def test_an_unknown_tool_or_robot_is_a_world_error_naming_the_installed_ones() -> None:
    task = check_file(str(ROOT / "tasks" / "peg_in_hole.sk")).task
    assert task is not None
    world = nominal_world(task)
    world.obj("arm").props["tool"] = "hammer"
    with pytest.raises(WorldError, match=r"no tool named 'hammer'.*none, peg, pusher"):
        build_scene(task, world)
    world = nominal_world(task)
    world.obj("iiwa").props["model"] = "/etc/passwd"
    with pytest.raises(WorldError, match=r"no robot named '/etc/passwd'.*fr3, iiwa14"):
        build_scene(task, world)


def test_a_bare_flange_has_no_tool_geom(tmp_path: Path) -> None:
    path = _variant(tmp_path, PEG, ('tool "peg"', 'tool "none"'))
    task: TaskModel | None = _compiled(path).task
    assert task is not None
    scene = build_scene(task, nominal_world(task))
    assert scene.tool == "none" and scene.tool_offset == 0.0
    assert "tool" not in {scene.model.geom(g).name for g in range(scene.model.ngeom)}


# ---- the offscreen rendering platform ------------------------------------------------------


def test_mujoco_gl_is_respected_when_set(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MUJOCO_GL", "osmesa")

    def no_probe(backend: str) -> str | None:
        raise AssertionError("a platform the user set is not probed")

    monkeypatch.setattr(render, "probe_gl", no_probe)
    assert render.available_gl() == ("osmesa", {})


def test_the_first_platform_that_renders_is_chosen(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MUJOCO_GL", "")  # unset for the platform choice; restored afterwards
    works = {"egl": "libEGL.so.1: cannot open shared object file", "osmesa": None}
    monkeypatch.setattr(render, "probe_gl", works.get)
    assert render.available_gl() == ("osmesa", {"egl": works["egl"]})
    assert render.select_gl() == "osmesa" and os.environ["MUJOCO_GL"] == "osmesa"
    monkeypatch.setenv("MUJOCO_GL", "")
    works["osmesa"] = "OSMesaCreateContextExt: the library it belongs to was not found"
    with pytest.raises(render.RenderUnavailable, match=r"egl: libEGL.*; osmesa: OSMesa"):
        render.select_gl()


def test_a_platform_that_cannot_render_gives_its_reason() -> None:
    reason = render.probe_gl("no-such-platform")
    assert reason is not None and "MUJOCO_GL" in reason


def test_video_without_a_working_platform_is_a_clean_error(tmp_path: Path) -> None:
    """MuJoCo refuses a MUJOCO_GL it does not know when it is imported."""
    env = {**os.environ, "MUJOCO_GL": "no-such-platform"}
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "skilang.cli",
            "run",
            str(ROOT / "tasks" / "peg_in_hole.sk"),
            "--video",
            "v.mp4",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    _no_traceback(r)
    assert r.returncode == 1
    assert r.stderr.strip().splitlines() == [
        "error: cannot load the simulator: invalid value for environment variable MUJOCO_GL: "
        "no-such-platform"
    ]
