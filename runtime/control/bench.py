"""Per-step cost of `CartesianImpedanceController.compute` in a MuJoCo closed loop.

Run: `.venv/bin/python -m skilang.runtime.control.bench [--scale F] [--robot NAME]` (one
core; numbers are medians over the control steps of each scenario, in microseconds; `compute`
excludes `RobotModel.state` and `mj_step`, which are reported separately). The robot (the
robots family's default unless named) stands alone, from its home posture.

Scenarios: a 0.3 m linear move at 0.1 m/s (free motion: the fast path every step), the same
move with the fast path disabled (OSQP every step, no row active), a 0.45 m target jump at
2000 N/m (velocity and torque-rate rows active: the OSQP path), and the move with the cvxpy
backend (reference; a subset of steps). `--scale F` multiplies every scenario's length (CI runs
0.1: the smallest size that still crosses every path).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import time
from collections.abc import Callable, Iterator

import mujoco
import numpy as np

from skilang.runtime import plugins
from skilang.runtime.control.controller import CartesianImpedanceController, ControllerConfig
from skilang.runtime.control.impedance import ImpedanceTarget
from skilang.runtime.robot import RobotModel, RobotState

DT = 0.002
Update = Callable[[ImpedanceTarget, float], None]


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """OSQP's C code prints "Polishing not needed ..." when no row is active: silence fd 1."""
    saved = os.dup(1)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)


def run(
    robot: RobotModel,
    ctrl: CartesianImpedanceController,
    target: ImpedanceTarget,
    seconds: float,
    update: Update | None = None,
) -> dict[str, list[float]]:
    """Closed loop (physics 1 ms, control 2 ms) of the robot alone from its home; per-path
    lists of compute() times (us), plus "state" and "mj_step" times."""
    model = mujoco.MjModel.from_xml_path(str(robot.description.mjcf))
    data = mujoco.MjData(model)
    n, limits = robot.arm.n, robot.arm.torque_limits
    data.qpos[:n] = robot.arm.home
    mujoco.mj_forward(model, data)
    ctrl.reset()
    times: dict[str, list[float]] = {"state": [], "mj_step": []}
    for k in range(round(seconds / DT)):
        if update is not None:
            update(target, k * DT)
        t0 = time.perf_counter()
        state = robot.state(data.qpos.copy(), data.qvel.copy())
        t1 = time.perf_counter()
        tau = ctrl.compute(state, target, DT)
        times.setdefault(ctrl.diagnostics.path, []).append(ctrl.diagnostics.compute_time_us)
        data.ctrl[:n] = np.clip(tau, -limits, limits)
        t2 = time.perf_counter()
        mujoco.mj_step(model, data)
        mujoco.mj_step(model, data)
        t3 = time.perf_counter()
        times["state"].append((t1 - t0) * 1e6)
        times["mj_step"].append((t3 - t2) * 1e6 / 2)
    return times


def _home(robot: RobotModel) -> RobotState:
    return robot.state(robot.arm.home, np.zeros(robot.arm.n))


def _move(robot: RobotModel, stiffness: float = 500.0) -> tuple[ImpedanceTarget, Update]:
    start = _home(robot)
    target = ImpedanceTarget.hold(start, translational_stiffness=stiffness)
    p0 = start.position.copy()
    goal = p0 + np.array([0.0, 0.3, 0.0])

    def update(tgt: ImpedanceTarget, t: float) -> None:
        tgt.position[:] = p0 + min(t / 3.0, 1.0) * (goal - p0)

    return target, update


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=1.0, help="scenario lengths x this (> 0)")
    ap.add_argument("--robot", default=plugins.DEFAULT_ROBOT, help="a robot model's name")
    args = ap.parse_args()
    scale = args.scale
    if not 0 < scale <= 100:
        ap.error("--scale: must be in (0, 100]")
    try:
        robot = RobotModel(plugins.robot(args.robot))
    except ValueError as exc:  # WorldError, RobotModelError
        ap.error(f"--robot: {exc}")
    arm = robot.arm
    rows: list[tuple[str, str, list[float]]] = []
    target, update = _move(robot)
    t = run(robot, CartesianImpedanceController(arm), target, 4.5 * scale, update)
    rows += [("move", k, v) for k, v in t.items()]
    target, update = _move(robot)
    with _quiet_stdout():
        ctrl = CartesianImpedanceController(arm, ControllerConfig(fast_path=False))
        t = run(robot, ctrl, target, 4.5 * scale, update)
    rows += [("move, fast path off", k, v) for k, v in t.items() if k not in ("state", "mj_step")]
    start = _home(robot)
    jump = ImpedanceTarget.hold(start, translational_stiffness=2000.0, rotational_stiffness=150.0)
    jump.position[:] = start.position + np.array([-0.1, 0.35, 0.25])
    with _quiet_stdout():
        t = run(robot, CartesianImpedanceController(arm), jump, 2.0 * scale)
    rows += [("jump", k, v) for k, v in t.items() if k not in ("state", "mj_step")]
    target, update = _move(robot)
    with _quiet_stdout():
        t = run(
            robot,
            CartesianImpedanceController(arm, ControllerConfig(fast_path=False, backend="cvxpy")),
            target,
            0.6 * scale,
            update,
        )
    rows += [("move, cvxpy backend", k, v) for k, v in t.items() if k not in ("state", "mj_step")]
    print(f"{'scenario':22s} {'path':14s} {'steps':>6s} {'median us':>10s} {'p90 us':>8s}")
    for scen, path, vals in rows:
        arr = np.array(vals)
        print(
            f"{scen:22s} {path:14s} {arr.size:6d} {np.median(arr):10.1f} "
            f"{np.percentile(arr, 90):8.1f}"
        )


if __name__ == "__main__":
    main()
