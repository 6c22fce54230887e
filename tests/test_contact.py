"""The recorded contact force of the robot side (runtime/trace.py): its sign and magnitude
against known loads and MuJoCo's own `mj_contactForce`, grasped objects' internal contacts,
the touchdown peak, and where the peaks are reported (`skilang run --json`, evaluations.csv)."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skilang.compiler import CompileResult, compile_file
from skilang.runtime import contact
from skilang.runtime.learning.evaluation import Evaluation, WorldOutcome
from skilang.runtime.learning.records import (
    FORCE_COLUMNS,
    LATER_COLUMNS,
    RunDirectory,
    RunDirectoryError,
)
from skilang.runtime.learning.space import SearchSpace
from skilang.runtime.runner import summarize
from skilang.runtime.trace import (
    TOUCHDOWN_FREE_S,
    TOUCHDOWN_THRESHOLD_N,
    TOUCHDOWN_WINDOW_S,
    Trace,
    TraceRecorder,
    contact_peaks,
    robot_contact_force,
)

ROOT = Path(__file__).resolve().parent.parent
G = 9.81
_DEFAULTS = (
    f'condim="{contact.CONDIM}" friction="{" ".join(map(str, contact.FRICTION))}" '
    f'solref="{" ".join(map(str, contact.SOLREF))}" solimp="{" ".join(map(str, contact.SOLIMP))}"'
)


def _model(bodies: str, cone: str = "elliptic") -> tuple[mujoco.MjModel, mujoco.MjData]:
    """A scene with the runtime's contact settings: a floor and `bodies` (MJCF)."""
    xml = f"""
    <mujoco>
      <option timestep="0.001" integrator="implicitfast" cone="{cone}" impratio="10"
              gravity="0 0 -{G}"/>
      <default><geom {_DEFAULTS}/></default>
      <worldbody>
        <geom name="floor" type="plane" size="1 1 0.1"/>
        {bodies}
      </worldbody>
    </mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    return model, mujoco.MjData(model)


def _settle(model: mujoco.MjModel, data: mujoco.MjData, steps: int = 1500) -> None:
    for _ in range(steps):
        mujoco.mj_step(model, data)


def _robot_side(model: mujoco.MjModel, *names: str) -> np.ndarray:
    side = np.zeros(model.ngeom, dtype=np.uint8)
    for name in names:
        side[model.geom(name).id] = 1
    return side


def _reference(model: mujoco.MjModel, data: mujoco.MjData, side: np.ndarray) -> np.ndarray:
    """The same net force from `mj_contactForce`, contact by contact (N, world)."""
    total = np.zeros(3)
    f = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        r1, r2 = bool(side[c.geom1]), bool(side[c.geom2])
        if r1 == r2 or c.efc_address < 0:
            continue
        mujoco.mj_contactForce(model, data, i, f)
        world = c.frame.reshape(3, 3).T @ f[:3]  # the force on geom2
        total += world if r2 else -world
    return total


# ---- sign and magnitude -------------------------------------------------------------------

PEG_ON_BOX = """
    <body name="box" pos="0 0 0.05"><geom name="box" type="box" size="0.05 0.05 0.05"/></body>
    <body name="peg" pos="0 0 0.131">
      <freejoint/>
      <geom name="peg" type="cylinder" size="0.005 0.03" mass="0.2"/>
    </body>
"""


def test_a_resting_robot_side_object_carries_its_weight() -> None:
    model, data = _model(PEG_ON_BOX)
    _settle(model, data)
    side = _robot_side(model, "peg")
    got = robot_contact_force(data, side)
    # the box pushes the peg up with its weight: the world's force on the robot side (a thin
    # cylinder on a face rocks by micrometres: its soft contacts jitter sideways a little)
    assert got[2] == pytest.approx(0.2 * G, rel=0.005)
    assert np.hypot(got[0], got[1]) < 0.02 * 0.2 * G
    assert got == pytest.approx(_reference(model, data, side), abs=1e-9)
    # seen from the box's side, the same contact pushes down
    assert robot_contact_force(data, _robot_side(model, "box")) == pytest.approx(-got, abs=1e-9)


@pytest.mark.parametrize("press", [5.0, 20.0])
def test_a_peg_pressed_with_a_known_force_records_that_force(press: float) -> None:
    model, data = _model(PEG_ON_BOX)
    peg = model.body("peg").id
    data.xfrc_applied[peg, 2] = -press  # pressed down onto the box (N, world)
    _settle(model, data)
    got = robot_contact_force(data, _robot_side(model, "peg"))
    assert got[2] == pytest.approx(press + 0.2 * G, rel=0.01)
    assert np.hypot(got[0], got[1]) < 0.01 * press


CLAMP = """
    <body name="fingers" pos="0 0 0.5">
      <geom name="left" type="box" size="0.01 0.02 0.02" pos="-0.0295 0 0"/>
      <geom name="right" type="box" size="0.01 0.02 0.02" pos="0.0295 0 0"/>
    </body>
    <body name="held" pos="0 0 0.5">
      <freejoint/>
      <geom name="held" type="box" size="0.02 0.015 0.015" mass="0.1"/>
    </body>
"""


def test_a_held_object_s_finger_contacts_are_internal() -> None:
    """Two fingers clamp an object in the air: not held, the object's weight hangs on the
    fingers (the world pulls the robot side down); held (its geoms robot-side, as
    `SimulationBackend.grasped` marks them), every contact is internal and nothing counts."""
    model, data = _model(CLAMP)
    _settle(model, data)
    assert data.ncon >= 2 and data.qpos[2] == pytest.approx(0.5, abs=2e-3)  # it is clamped
    side = _robot_side(model, "left", "right")
    recorder = TraceRecorder(data, 2, {}, side, 0)  # no arm
    recorder.record(0, 0.0, *(np.zeros(3),) * 3, np.zeros(6), np.zeros(7))
    side[model.geom("held").id] = 1  # grasped: changed in place, read at the next step
    recorder.record(1, 0.002, *(np.zeros(3),) * 3, np.zeros(6), np.zeros(7))
    loose, held = recorder.trace.contact
    assert loose == pytest.approx([0.0, 0.0, -0.1 * G], abs=0.01 * 0.1 * G)
    assert held == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    # each finger alone feels the squeeze (sideways, far above the weight)
    left = robot_contact_force(data, _robot_side(model, "left"))
    assert left[0] < -5 * 0.1 * G


@settings(max_examples=12, deadline=None)
@given(
    cone=st.sampled_from(["elliptic", "pyramidal"]),
    steps=st.integers(20, 400),
    side=st.lists(st.booleans(), min_size=4, max_size=4),
)
def test_the_kernel_agrees_with_mj_contact_force(cone: str, steps: int, side: list[bool]) -> None:
    """Tumbling boxes on the floor and on each other, any split into robot side and world."""
    bodies = "".join(
        f'<body pos="{0.03 * i} {0.01 * i} {0.06 + 0.05 * i}" euler="{20 * i} {35 * i} 10">'
        f'<freejoint/><geom name="b{i}" type="box" size="0.03 0.02 0.015" mass="0.3"/></body>'
        for i in range(3)
    )
    model, data = _model(bodies, cone)
    _settle(model, data, steps)
    robot = np.array(side, dtype=np.uint8)
    got = robot_contact_force(data, robot)
    assert got == pytest.approx(_reference(model, data, robot), abs=1e-9)


def test_the_recorder_refuses_a_robot_side_of_the_wrong_shape() -> None:
    model, data = _model(PEG_ON_BOX)
    with pytest.raises(ValueError, match="one entry per geom"):
        TraceRecorder(data, 1, {}, np.zeros(model.ngeom + 1, dtype=np.uint8), 0)


# ---- the touchdown peak -------------------------------------------------------------------


def _trace(force_z: np.ndarray, dt: float = 0.002) -> Trace:
    n = len(force_z)
    contact_force = np.zeros((n, 3))
    contact_force[:, 2] = force_z
    z3 = np.zeros((n, 3))
    return Trace(
        np.arange(n) * dt, z3, z3, np.zeros((n, 6)), contact_force, np.zeros((n, 7)),
        np.zeros((n, 7)), np.zeros((n, 7)),
    )  # fmt: skip


def test_touchdown_is_the_peak_within_the_window_after_first_contact() -> None:
    dt = 0.002
    force = np.zeros(2000)  # 4 s
    force[500] = 0.5  # below the threshold: not yet a touchdown
    force[501:] = 10.0  # first contact at 1.002 s, pressing with 10 N
    force[510] = 40.0  # the impact
    force[501 + round(TOUCHDOWN_WINDOW_S / dt) + 5] = 90.0  # a later peak, outside the window
    peaks = contact_peaks(_trace(force, dt))
    assert peaks.first_contact_s == pytest.approx(501 * dt)
    assert peaks.touchdown_N == pytest.approx(40.0)
    assert peaks.max_N == pytest.approx(90.0)
    force[501 + round(TOUCHDOWN_WINDOW_S / dt) - 1] = 60.0  # late in the window: it counts
    assert contact_peaks(_trace(force, dt)).touchdown_N == pytest.approx(60.0)


def test_every_touchdown_counts_the_largest_is_reported() -> None:
    dt = 0.002
    free = round(TOUCHDOWN_FREE_S / dt)
    force = np.zeros(3000)
    force[100:200] = 5.0  # a gentle first touch (fingers on a peg)
    force[150] = 12.0
    force[200 + free - 10 : 200 + free + 50] = 3.0  # back too soon: the same contact goes on
    force[1000:1200] = 8.0  # after a free flight: a second touchdown (the peg on a box) ...
    force[1010] = 45.0  # ... that hits harder
    peaks = contact_peaks(_trace(force, dt))
    assert peaks.touchdowns == 2
    assert peaks.first_contact_s == pytest.approx(100 * dt)
    assert peaks.touchdown_N == pytest.approx(45.0)


def test_touchdown_without_contact_and_after_instability() -> None:
    quiet = contact_peaks(_trace(np.full(100, TOUCHDOWN_THRESHOLD_N / 2)))
    assert (quiet.touchdown_N, quiet.first_contact_s) == (0.0, None)
    assert quiet.max_N == pytest.approx(TOUCHDOWN_THRESHOLD_N / 2)
    assert contact_peaks(_trace(np.zeros(0))).max_N == 0.0
    force = np.full(100, 3.0)
    force[50:] = np.nan  # the physics went unstable: what follows is not a force
    force[70] = np.inf
    peaks = contact_peaks(_trace(force))
    assert (peaks.max_N, peaks.touchdown_N, peaks.first_contact_s) == (3.0, 3.0, 0.0)


# ---- evaluations.csv ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def peg() -> CompileResult:
    result = compile_file(str(ROOT / "tasks" / "peg_in_hole.sk"))
    assert result.ok and result.scenario is not None
    return result


def test_run_json_metrics_come_from_the_same_peaks(peg: CompileResult) -> None:
    from skilang.runtime.episode import EpisodeResult
    from skilang.runtime.world import nominal_world

    assert peg.task is not None
    force = np.zeros(500)
    force[100:] = 7.0
    force[120] = 33.333
    trace = _trace(force)
    world = nominal_world(peg.task)
    result = EpisodeResult(True, "success", 1.0, 1.0, 0.1, None, "done", trace, world)
    metrics = summarize(result)
    assert metrics["max_contact_N"] == metrics["touchdown_N"] == 33.33
    assert metrics["first_contact_s"] == 0.2


def _evaluation(i: int) -> Evaluation:
    params: dict[str, Any] = {
        "peg_insertion.force": -3.0,
        "peg_insertion.radius": 0.02,
        "peg_insertion.path_velocity": 0.05,
    }
    worlds = [
        WorldOutcome(2 * i, "success", True, {}, 1.0, max_contact_N=31.25, touchdown_N=12.5),
        WorldOutcome(2 * i + 1, "invalid", False, {}, 0.0, "cannot start"),  # no episode: nan
    ]
    return Evaluation(i, params, {"insertion": 1.0, "force": 2.0}, worlds, 0.5, 1.0)


def _run(tmp_path: Path, peg: CompileResult, n: int = 2) -> RunDirectory:
    assert peg.scenario is not None
    run = RunDirectory(tmp_path, SearchSpace(peg.scenario.parameters), ["insertion", "force"])
    for i in range(n):
        run.append(_evaluation(i), 0.001)
    return run


def test_evaluations_csv_round_trips_the_force_columns(tmp_path: Path, peg: CompileResult) -> None:
    run = _run(tmp_path, peg)
    header, first = run.evaluations_path.read_text().splitlines()[:2]
    assert ",statuses,max_contact_N,touchdown_N,reasons,sim_s," in header
    assert (
        ',0:success;1:invalid,0:31.25;1:nan,0:12.5;1:nan,"{""1"":["""",""cannot start""]}",'
        in first
    )
    got = [ev for ev, _ in run.read()]
    for ev, want in zip(got, (_evaluation(0), _evaluation(1)), strict=True):
        for w, x in zip(ev.worlds, want.worlds, strict=True):
            for column in FORCE_COLUMNS:
                a, b = getattr(w, column), getattr(x, column)
                assert a == b or (math.isnan(a) and math.isnan(b)), (column, a, b)


@pytest.mark.parametrize(
    ("old", "new", "column"),
    [
        ("0:31.25;1:nan", "0:-31.25;1:nan", "max_contact_N"),  # a negative magnitude
        ("0:12.5;1:nan", "0:12.5", "touchdown_N"),  # a world missing
        ("0:12.5;1:nan", "0:12.5;3:nan", "touchdown_N"),  # not the statuses' world
        ("0:31.25;1:nan", "0:inf;1:nan", "max_contact_N"),
        ("0:31.25;1:nan", "0:big;1:nan", "max_contact_N"),
    ],
)
def test_damaged_force_columns_are_refused_with_file_line_and_column(
    tmp_path: Path, peg: CompileResult, old: str, new: str, column: str
) -> None:
    run = _run(tmp_path, peg)
    text = run.evaluations_path.read_text()
    run.evaluations_path.write_text(text.replace(old, new, 1))
    with pytest.raises(RunDirectoryError, match=rf"evaluations.csv:2: {column} '"):
        run.read()


@pytest.mark.parametrize("later", [LATER_COLUMNS, LATER_COLUMNS[-1:]])
def test_a_run_directory_from_before_the_later_columns_is_refused_clearly(
    later: tuple[str, ...], tmp_path: Path, peg: CompileResult
) -> None:
    """Continuing it is refused (a resume inspects the file); reading it (pareto, validate,
    the console) gives its evaluations, what the older skilang did not record unknown."""
    run = _run(tmp_path, peg, 1)
    ((ev, _),) = run.read()
    lines = run.evaluations_path.read_text().splitlines()
    header = lines[0].split(",")
    kept = [i for i, c in enumerate(header) if c not in later]
    rows = [next(csv.reader([line])) for line in lines]
    with run.evaluations_path.open("w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows([[r[i] for i in kept] for r in rows])
    with pytest.raises(
        RunDirectoryError, match=rf"csv:1: not this run's columns: .*older skilang.*{later[-1]}"
    ):
        run.inspect()
    ((old, _),) = run.read()
    assert (old.id, old.params, old.objectives) == (ev.id, ev.params, ev.objectives)
    assert old.feasible(run.required) == ev.feasible(run.required)
    for was, now in zip(ev.worlds, old.worlds, strict=True):
        assert (now.status, now.success) == (was.status, was.success)
        if "touchdown_N" in later:
            assert math.isnan(now.touchdown_N) and math.isnan(now.max_contact_N)
        assert now.message == "" and now.failed_step == ""


# ---- the real pipeline ----------------------------------------------------------------------


@pytest.mark.slow
def test_the_controller_s_press_is_the_recorded_force_in_run_and_learning(
    peg: CompileResult,
) -> None:
    """A peg episode whose hole is 8 mm off: the peg ends up pressing on the box top with the
    skill's force, which the trace records to within 0.1 %; the learning worlds' outcomes carry
    the same peaks as `skilang run`'s metrics."""
    from skilang.runtime.control_adapter import make_controller
    from skilang.runtime.episode import run_episode
    from skilang.runtime.learning.evaluation import Problem, Request, run_world
    from skilang.runtime.world import sample_world

    assert peg.task and peg.tree and peg.scenario
    params = {"peg_insertion.force": -8.0}
    world = sample_world(peg.task, 0, 1)
    result = run_episode(peg.task, peg.tree, world, make_controller, params, 8.0)
    assert result.status == "timeout"
    pressing = result.trace.contact[-250:]  # the last 0.5 s
    assert pressing[:, 2] == pytest.approx(8.0, rel=1e-3)
    metrics = summarize(result)
    assert 8.0 <= metrics["touchdown_N"] <= metrics["max_contact_N"] < 50.0
    problem = Problem(peg.task, peg.tree, peg.scenario, seed=0, worlds=1, horizon_s=8.0)
    outcome = run_world(problem, Request(1, params), 0)  # world index 1, as above
    assert outcome.index == 1 and outcome.status == "timeout"
    assert round(outcome.max_contact_N, 2) == metrics["max_contact_N"]
    assert round(outcome.touchdown_N, 2) == metrics["touchdown_N"]
