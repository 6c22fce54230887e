"""The Cartesian impedance controller (runtime/control): the law, the QP, its solvers, and the
closed loop in MuJoCo. Real pinocchio, MuJoCo, OSQP and cvxpy throughout; no mocks.

Agreement tolerance (OSQP vs cvxpy/Clarabel on ddq): max |x_osqp - x_cvxpy| <=
AGREE_RTOL * max(1, max |x_cvxpy|), AGREE_RTOL = 1e-4 (rad/s^2, relative to the solution's size).
"""

from __future__ import annotations

import collections
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from skilang.runtime.control import (
    CartesianImpedanceController,
    ControllerConfig,
    ImpedanceTarget,
    JointPositionLimit,
    JointVelocityLimit,
    impedance_wrench,
    nullspace_torque,
    pose_error,
)
from skilang.runtime.control.context import ControlContext
from skilang.runtime.robot import IIWA14, RobotModel, RobotState

#: the iiwa 14's arm as its model file describes it
ARM = IIWA14.arm
DT = 0.002  # control period, s
PHYSICS_PER_CONTROL = 2  # MuJoCo steps (1 ms) per control step
AGREE_RTOL = 1e-4
RATE = 1000.0  # Nm/s


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel(IIWA14)


@pytest.fixture(scope="module")
def mj_model() -> mujoco.MjModel:
    model = mujoco.MjModel.from_xml_path(str(IIWA14.mjcf))
    assert model.opt.timestep == pytest.approx(0.001)
    return model


def rel_err(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.abs(x - ref).max() / max(1.0, float(np.abs(ref).max())))


# ------------------------------------------------------------------------------------------
# The impedance law


def test_target_validation() -> None:
    with pytest.raises(ValueError, match="damping_factor"):
        ImpedanceTarget(np.zeros(3), np.eye(3), damping_factor=3.0, rest_posture=ARM.home)
    with pytest.raises(ValueError, match="damping_factor"):
        ImpedanceTarget(np.zeros(3), np.eye(3), damping_factor=0.001, rest_posture=ARM.home)
    with pytest.raises(ValueError, match="rotation"):
        ImpedanceTarget(np.zeros(3), 2.0 * np.eye(3), rest_posture=ARM.home)
    with pytest.raises(ValueError, match="rotation"):
        ImpedanceTarget(np.zeros(3), np.diag([1.0, 1.0, -1.0]), rest_posture=ARM.home)
    with pytest.raises(ValueError, match="translational_stiffness"):
        ImpedanceTarget(
            np.zeros(3), np.eye(3), translational_stiffness=[1.0, -1.0, 0.0], rest_posture=ARM.home
        )


def test_damping_law_and_floor() -> None:
    peg = ImpedanceTarget(
        np.zeros(3), np.eye(3), translational_stiffness=[500, 500, 0], rest_posture=ARM.home
    )
    floor = 2.0 * np.sqrt(500.0)
    # K = 0 along z (force control) still gets ~2 sqrt(500) N s/m (REFERENCE section 6).
    assert peg.damping()[:3] == pytest.approx([floor, floor, floor])
    assert peg.damping()[3:] == pytest.approx(2.0 * np.sqrt(50.0) * np.ones(3))
    push = ImpedanceTarget(
        np.zeros(3), np.eye(3), translational_stiffness=700.0, rest_posture=ARM.home
    )
    assert push.damping()[:3] == pytest.approx(2.0 * np.sqrt(700.0) * np.ones(3))
    stiff = ImpedanceTarget(
        np.zeros(3),
        np.eye(3),
        translational_stiffness=4000.0,
        damping_factor=0.5,
        rest_posture=ARM.home,
    )
    assert stiff.damping()[:3] == pytest.approx(np.sqrt(4000.0) * np.ones(3))
    pure = ImpedanceTarget(
        np.zeros(3),
        np.eye(3),
        translational_stiffness=[500, 500, 0],
        translational_damping_floor=0,
        rest_posture=ARM.home,
    )
    assert pure.damping()[:3] == pytest.approx([floor, floor, 0.0])


def test_pose_error_is_world_axis_angle(robot: RobotModel) -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        state = robot.state(rng.uniform(-1, 1, 7), np.zeros(7))
        w = rng.normal(size=3)
        w *= rng.uniform(0.0, 3.0) / np.linalg.norm(w)  # angle < pi
        dp = rng.normal(size=3)
        target = ImpedanceTarget(
            state.position + dp, pin.exp3(w) @ state.rotation, rest_posture=ARM.home
        )
        e = pose_error(state.position, state.rotation, target)
        assert e[:3] == pytest.approx(dp, abs=1e-12)
        assert e[3:] == pytest.approx(w, abs=1e-9)


def test_wrench_formula(robot: RobotModel) -> None:
    rng = np.random.default_rng(4)
    state = robot.state(ARM.home + rng.uniform(-0.3, 0.3, 7), rng.uniform(-0.5, 0.5, 7))
    target = ImpedanceTarget(
        state.position + np.array([0.01, -0.02, 0.03]),
        pin.exp3(np.array([0.05, 0.0, -0.1])) @ state.rotation,
        translational_stiffness=[300, 500, 0],
        rotational_stiffness=[20, 40, 60],
        damping_factor=0.7,
        wrench=[1, 2, -3, 0.1, 0.2, 0.3],
        rest_posture=ARM.home,
    )
    k = np.r_[300, 500, 0, 20, 40, 60.0]
    d = np.maximum(0.7 * 2 * np.sqrt(k), np.r_[np.full(3, 2 * np.sqrt(500)), np.zeros(3)])
    expected = (
        k * pose_error(state.position, state.rotation, target)
        - d * (state.jac @ state.dq)
        + target.wrench
    )
    assert impedance_wrench(state, target) == pytest.approx(expected, abs=1e-12)


# ------------------------------------------------------------------------------------------
# The QP: closed form, limits, solvers


def test_unconstrained_optimum_is_the_impedance_law(robot: RobotModel) -> None:
    """With eps = 0 the QP's unconstrained optimum commands exactly
    tau = J^T F + N^T tau_ns + bias + D dq (dynamically consistent nullspace), for any posture
    weight."""
    rng = np.random.default_rng(5)
    for weight in (1e-3, 1e-2, 1.0):
        ctrl = CartesianImpedanceController(
            ARM, ControllerConfig(regularization=0.0, posture_weight=weight)
        )
        for _ in range(20):
            state = robot.state(
                rng.uniform(-0.7, 0.7, 7) * ARM.position_upper, rng.normal(0, 0.1, 7)
            )
            target = ImpedanceTarget(
                state.position + rng.normal(0, 0.005, 3),
                state.rotation,
                nullspace_stiffness=rng.uniform(0, 20),
                rest_posture=ARM.home,
            )
            ctrl.reset()
            ctrl.compute(state, target, DT)
            # x* = -P^-1 q, whether or not a limit then made the QP path necessary
            tau = state.mass @ ctrl.diagnostics.unconstrained + state.bias + 0.1 * state.dq
            m_inv = np.linalg.inv(state.mass)
            jac = state.jac
            lam = np.linalg.inv(jac @ m_inv @ jac.T)
            n_t = np.eye(7) - jac.T @ lam @ jac @ m_inv
            expected = (
                jac.T @ impedance_wrench(state, target)
                + n_t @ nullspace_torque(state, target)
                + state.bias
                + 0.1 * state.dq
            )
            assert tau == pytest.approx(expected, rel=1e-8, abs=1e-8)


def test_task_inertia_factorisation(robot: RobotModel) -> None:
    ctx = ControlContext(np.zeros(7))
    rng = np.random.default_rng(6)
    for _ in range(20):
        state = robot.state(rng.uniform(-2, 2, 7), np.zeros(7))
        ctx.update(state, DT, None)
        jac, m_inv = state.jac, np.linalg.inv(state.mass)
        lam = np.linalg.inv(jac @ m_inv @ jac.T)
        assert ctx.task_inertia == pytest.approx(jac.T @ lam @ jac, rel=1e-7, abs=1e-9)
        assert ctx.r_mat.T @ ctx.r_mat == pytest.approx(jac @ m_inv @ jac.T, rel=1e-9, abs=1e-12)


def _brake_stops_before(q: float, v: float, a: float, limit: float, brake: float) -> bool:
    q1 = q + DT * v + 0.5 * DT * DT * a
    v1 = v + DT * a
    return q1 <= limit + 1e-12 and q1 + max(v1, 0.0) ** 2 / (2 * brake) <= limit + 1e-9


def test_joint_position_bound_is_safe_and_tight(robot: RobotModel) -> None:
    """For viable states the bound keeps the state viable (and is the largest such
    acceleration); for non-viable ones it asks for the braking deceleration."""
    brake, margin = 10.0, 0.05
    lim = JointPositionLimit(
        ARM.position_lower, ARM.position_upper, margin=margin, braking_acceleration=brake
    )
    ctx = ControlContext(np.zeros(7))
    rng = np.random.default_rng(7)
    upper = ARM.position_upper - margin
    viable_seen = unviable_seen = 0
    for _ in range(300):
        q = upper - rng.uniform(-0.01, 0.4, 7)
        v = rng.uniform(-1.0, 1.0, 7) * ARM.velocity_limits
        ctx.update(robot.state(np.clip(q, -3.0, 3.0), v), DT, None)
        ctx.state.q = q  # type: ignore[union-attr]  # allow states beyond the range
        lim.compute_bounds(ctx)
        for j in range(7):
            a = lim.upper[j]
            viable = q[j] <= upper[j] and q[j] + max(v[j], 0) ** 2 / (2 * brake) <= upper[j]
            if viable:
                viable_seen += 1
                assert a >= -brake - 1e-9
                assert _brake_stops_before(q[j], v[j], a, upper[j], brake)
                assert not _brake_stops_before(q[j], v[j], a + 1e-3 * (1 + abs(a)), upper[j], brake)
            else:
                unviable_seen += 1
                assert a == pytest.approx(-brake)
    assert viable_seen > 500 and unviable_seen > 50


def test_joint_velocity_bound_is_safe(robot: RobotModel) -> None:
    lim = JointVelocityLimit(ARM.velocity_limits, scale=0.95)
    ctx = ControlContext(np.zeros(7))
    rng = np.random.default_rng(8)
    vlim = 0.95 * ARM.velocity_limits
    for _ in range(300):
        v = rng.uniform(-1.0, 1.0, 7) * vlim
        ctx.update(robot.state(rng.uniform(-2, 2, 7), v), DT, None)
        lim.compute_bounds(ctx)
        assert np.all(v + DT * lim.upper <= vlim + 1e-12)
        assert np.all(v + DT * lim.lower >= -vlim - 1e-12)
        assert np.all(lim.lower <= 0.0) and np.all(lim.upper >= 0.0)


KINDS = ("free", "torque", "rate", "velocity", "position")


def random_case(
    rng: np.random.Generator, kind: str, robot: RobotModel, probe: CartesianImpedanceController
) -> tuple[RobotState, ImpedanceTarget, np.ndarray | None]:
    """A random state / target / previous torque meant to activate the limits of `kind`."""
    q = rng.uniform(-0.85, 0.85, 7) * (ARM.position_upper - 0.05)
    dq = rng.uniform(-0.4, 0.4, 7) * ARM.velocity_limits
    offset, kt = rng.normal(0, 0.05, 3), rng.uniform(0, 1500, 3)
    rot_offset, kr = rng.normal(0, 0.2, 3), rng.uniform(0, 150, 3)
    if kind == "torque":
        offset, kt = rng.normal(0, 0.4, 3), rng.uniform(2000, 5000, 3)
        rot_offset, kr = rng.normal(0, 0.6, 3), rng.uniform(200, 400, 3)
    elif kind == "velocity":
        j = rng.choice(7, size=int(rng.integers(1, 4)), replace=False)
        dq[j] = rng.choice([-1, 1], j.size) * rng.uniform(0.85, 1.0, j.size) * 0.95
        dq[j] *= ARM.velocity_limits[j]
    elif kind == "position":
        j = rng.choice(7, size=int(rng.integers(1, 3)), replace=False)
        sign = rng.choice([-1, 1], j.size)
        q[j] = sign * (ARM.position_upper[j] - 0.05 - rng.uniform(0.0, 0.2, j.size))
        dq[j] = sign * rng.uniform(0.2, 0.9, j.size) * ARM.velocity_limits[j]
    state = robot.state(q, dq)
    target = ImpedanceTarget(
        state.position + offset,
        pin.exp3(rot_offset) @ state.rotation,
        translational_stiffness=kt,
        rotational_stiffness=kr,
        damping_factor=rng.uniform(0.01, 2.0),
        wrench=rng.uniform(-15, 15, 6) * np.r_[1, 1, 1, 0.2, 0.2, 0.2],
        rest_posture=rng.uniform(-0.5, 0.5, 7) * ARM.position_upper,
        nullspace_stiffness=rng.uniform(0, 30),
    )
    tau_prev = None
    if kind == "rate":
        probe.reset()
        tau = probe.compute(state, target, DT)
        noise = rng.uniform(-0.03, 0.03, 7) * ARM.torque_limits
        tau_prev = np.clip(tau + noise, -ARM.torque_limits, ARM.torque_limits)
    return state, target, tau_prev


def feasibility_margin(ctrl: CartesianImpedanceController) -> float:
    """Largest t with every row of the full (unrelaxed) QP of `ctrl`'s last step tightened by t
    (Nm on torque rows, 10 t rad/s^2 on acceleration rows) still feasible (an LP)."""
    import cvxpy as cp

    qp = ctrl.qp
    qp.reset_bounds()
    for lim in ctrl.limits:
        qp.intersect(lim.space, lim.lower, lim.upper)
    x, t = cp.Variable(7), cp.Variable()
    a = np.vstack([qp.mass, np.eye(7)])
    w = np.r_[np.ones(7), 10.0 * np.ones(7)]
    lo, hi = np.maximum(qp.lower, -1e6), np.minimum(qp.upper, 1e6)
    prob = cp.Problem(cp.Maximize(t), [a @ x >= lo + t * w, a @ x <= hi - t * w, t <= 1e3])
    prob.solve(solver="CLARABEL")
    return float(t.value) if prob.status == "optimal" else -np.inf


@pytest.mark.slow
def test_osqp_agrees_with_cvxpy(robot: RobotModel) -> None:
    """>= 500 random states/targets, most with active limits: OSQP (warm-started across
    unrelated problems, polished) and the cvxpy/Clarabel reference give the same ddq, the same
    path and the same dropped limits. The one admitted difference: on a QP that is feasible
    only in a sliver (margin < 0.1 Nm), OSQP may stop at max_iter; then the controller either
    relaxes the torque-rate rows where Clarabel still finds the sliver, or uses OSQP's "solved
    inaccurate" iterate (checked to 1e-2); at most 1 % of the cases.

    The "torque" cases use a controller with a 1e6 Nm/s torque rate: with the default 1000 Nm/s
    the jerk-aware velocity rows keep the accelerations below what saturates the torques."""
    rng = np.random.default_rng(0)
    pairs = {
        rate: (
            CartesianImpedanceController(ARM, ControllerConfig(fast_path=False, torque_rate=rate)),
            CartesianImpedanceController(
                ARM, ControllerConfig(fast_path=False, torque_rate=rate, backend="cvxpy")
            ),
        )
        for rate in (RATE, 1e6)
    }
    probe = CartesianImpedanceController(ARM)
    n_cases = 600
    errors: list[float] = []
    tau_errors: list[float] = []  # same measure on the torques (Nm)
    hard_err = 0.0
    active: collections.Counter[str] = collections.Counter()
    for i in range(n_cases):
        kind = KINDS[i % len(KINDS)]
        state, target, tau_prev = random_case(rng, kind, robot, probe)
        osqp_ctrl, cvx_ctrl = pairs[1e6 if kind == "torque" else RATE]
        osqp_ctrl.reset(tau_prev)
        cvx_ctrl.reset(tau_prev)
        tau_o = osqp_ctrl.compute(state, target, DT)
        tau_c = cvx_ctrl.compute(state, target, DT)
        do, dc = osqp_ctrl.diagnostics, cvx_ctrl.diagnostics
        assert do.path in ("qp", "relaxed")
        result = osqp_ctrl.last_result
        assert result is not None
        mismatch = (do.path, do.dropped) != (dc.path, dc.dropped)
        if mismatch or result.status == "solved inaccurate":
            # OSQP hit max_iter on the full QP: it either relaxed, or returned its "solved
            # inaccurate" iterate; both only where the feasible set is a sliver.
            active["hard"] += 1
            assert "maximum iterations" in result.attempts[0] or result.status == (
                "solved inaccurate"
            ), (i, kind, result.attempts)
            assert feasibility_margin(osqp_ctrl) < 0.1, (i, kind)
            if do.path == "relaxed" and dc.path == "qp":
                continue
            hard_err = max(hard_err, rel_err(do.ddq, dc.ddq))
            assert hard_err <= 1e-2
            continue
        errors.append(rel_err(do.ddq, dc.ddq))
        assert errors[-1] <= AGREE_RTOL, (i, kind, errors[-1], do.active_limits, do.status)
        tau_errors.append(rel_err(tau_o, tau_c))
        if do.limit_active:
            active["any"] += 1
        for name in do.active_limits:
            active[name] += 1
        if do.dropped:
            active["relaxed"] += 1
    print(
        f"OSQP vs cvxpy: {len(errors)} compared, max rel err {max(errors):.2e} on ddq, "
        f"{max(tau_errors):.2e} on tau; "
        f"{active['hard']} hard (max rel err {hard_err:.1e}); {dict(active)}"
    )
    assert active["hard"] <= 0.01 * n_cases
    assert max(tau_errors) <= AGREE_RTOL
    assert active["any"] >= 0.6 * n_cases
    for name in ("torque", "torque_rate", "joint_velocity", "joint_position"):
        assert active[name] >= 15, (name, dict(active))


def gentle_case(rng: np.random.Generator, robot: RobotModel) -> tuple[RobotState, ImpedanceTarget]:
    """A random state and a nearby target: usually no row active (the fast path)."""
    q = rng.uniform(-0.8, 0.8, 7) * ARM.position_upper
    state = robot.state(q, rng.uniform(-0.05, 0.05, 7) * ARM.velocity_limits)
    target = ImpedanceTarget(
        state.position + rng.normal(0, 0.003, 3),
        pin.exp3(rng.normal(0, 0.01, 3)) @ state.rotation,
        translational_stiffness=rng.uniform(0, 1000, 3),
        wrench=rng.uniform(-2, 2, 6),
        rest_posture=q + rng.normal(0, 0.05, 7),
    )
    return state, target


def test_fast_path_equals_qp_solution(robot: RobotModel) -> None:
    """Where no row is active, the closed-form x* is the QP's solution: it matches OSQP and
    cvxpy solving the full QP."""
    rng = np.random.default_rng(1)
    fast = CartesianImpedanceController(ARM)
    osqp_ctrl = CartesianImpedanceController(ARM, ControllerConfig(fast_path=False))
    cvx_ctrl = CartesianImpedanceController(ARM, ControllerConfig(fast_path=False, backend="cvxpy"))
    n_fast = 0
    for _ in range(150):
        state, target = gentle_case(rng, robot)
        fast.reset()
        tau_f = fast.compute(state, target, DT)
        # Half the cases with a torque-rate box around the command (present, not active).
        tau_prev = tau_f + rng.uniform(-0.5, 0.5, 7) if rng.random() < 0.5 else None
        fast.reset(tau_prev)
        tau_f = fast.compute(state, target, DT)
        if fast.diagnostics.path != "fast":
            continue
        n_fast += 1
        assert not fast.diagnostics.limit_active
        for ctrl in (osqp_ctrl, cvx_ctrl):
            ctrl.reset(tau_prev)
            tau = ctrl.compute(state, target, DT)
            assert ctrl.diagnostics.path == "qp" and not ctrl.diagnostics.active_limits
            assert rel_err(fast.diagnostics.ddq, ctrl.diagnostics.ddq) <= AGREE_RTOL
            assert tau_f == pytest.approx(tau, abs=1e-4)
    assert n_fast >= 100


def test_fused_kernel_equals_the_per_term_path(robot: RobotModel) -> None:
    """The fused step (one compiled call) and the generic path (one call per task and limit)
    compute the same step: the same torques, rows and QP on every kind of random case."""
    rng = np.random.default_rng(7)
    fused = CartesianImpedanceController(ARM)
    generic = CartesianImpedanceController(ARM, ControllerConfig(fused=False))
    probe = CartesianImpedanceController(ARM)
    paths: collections.Counter[str] = collections.Counter()
    for i in range(300):
        if i % 6 == 5:
            state, target = gentle_case(rng, robot)
            tau_prev = None
        else:
            state, target, tau_prev = random_case(rng, KINDS[i % len(KINDS)], robot, probe)
        fused.reset(tau_prev)
        generic.reset(tau_prev)
        tau_f = fused.compute(state, target, DT)
        tau_g = generic.compute(state, target, DT)
        df, dg = fused.diagnostics, generic.diagnostics
        assert df.path == dg.path
        paths[df.path] += 1
        assert tau_f == pytest.approx(tau_g, rel=1e-12, abs=1e-9)
        assert df.unconstrained == pytest.approx(dg.unconstrained, rel=1e-12, abs=1e-9)
        assert df.wrench == pytest.approx(dg.wrench, rel=1e-12, abs=1e-12)
        for lf, lg in zip(fused.limits, generic.limits, strict=True):
            assert np.array_equal(lf.lower, lg.lower) and np.array_equal(lf.upper, lg.upper)
    assert paths["fast"] >= 40 and paths["qp"] + paths["relaxed"] >= 40, paths


def test_log3_matches_pinocchio() -> None:
    """The compiled rotation logarithm inverts the exponential map to 1e-9 rad, near 0 and near
    pi too, and agrees with pinocchio's."""
    from skilang.runtime.control import kernels

    rng = np.random.default_rng(3)
    out = np.zeros(3)
    angles = np.r_[
        rng.uniform(0, np.pi, 300), [0.0, 1e-9, 1e-5, 2e-4], np.pi - 10.0 ** -np.arange(2, 9)
    ]
    for angle in angles:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        rot = pin.exp3(angle * axis)
        kernels.log3(np.ascontiguousarray(rot), out)
        assert out == pytest.approx(angle * axis, abs=1e-9), angle
        assert out == pytest.approx(pin.log3(rot), abs=1e-7), angle


def test_infeasible_limits_are_relaxed_by_priority(robot: RobotModel) -> None:
    """A torque-rate box that contradicts the velocity rows: the rate limit is dropped (and
    reported), the velocity rows still hold."""
    state = robot.state(ARM.home, 0.93 * ARM.velocity_limits * np.r_[0, 0, 0, 0, 0, 0, 1.0])
    target = ImpedanceTarget.hold(state)
    ctrl = CartesianImpedanceController(ARM)
    ctrl.reset()
    tau = ctrl.compute(state, target, DT)
    # Demand a torque on joint 7 that accelerates it further, inside a 2 Nm rate box.
    ctrl.reset(tau + np.r_[0, 0, 0, 0, 0, 0, 30.0])
    ctrl.compute(state, target, DT)
    d = ctrl.diagnostics
    assert d.path == "relaxed" and d.dropped == ("torque_rate",) and d.limit_active
    assert state.dq[6] + DT * d.ddq[6] <= 0.95 * ARM.velocity_limits[6] + 1e-9


def test_solver_failure_falls_back_to_clipped_optimum(robot: RobotModel) -> None:
    """OSQP limited to one iteration fails at every level: the controller returns x* clipped
    into the acceleration rows and clips the torque (path "fallback")."""
    state = robot.state(ARM.home, 0.94 * ARM.velocity_limits * np.r_[0, 0, 0, 0, 0, 0, 1.0])
    target = ImpedanceTarget.hold(state, rotational_stiffness=150.0)
    target.rotation = pin.exp3(np.array([0.0, 0.0, 0.5])) @ target.rotation
    ctrl = CartesianImpedanceController(ARM, ControllerConfig(osqp_settings={"max_iter": 1}))
    tau = ctrl.compute(state, target, DT)
    d = ctrl.diagnostics
    assert d.path == "fallback" and d.limit_active
    vel = ctrl.limits[3]
    assert np.all(d.ddq <= vel.upper + 1e-12) and np.all(d.ddq >= vel.lower - 1e-12)
    assert np.all(np.abs(tau) <= ARM.torque_limits)


# ------------------------------------------------------------------------------------------
# Closed loop in MuJoCo


@dataclass
class Episode:
    """Traces of one closed-loop run (per control step unless noted)."""

    final: RobotState
    paths: list[str] = field(default_factory=list)
    dropped: list[tuple[str, ...]] = field(default_factory=list)
    active: list[tuple[str, ...]] = field(default_factory=list)
    compute_us: list[float] = field(default_factory=list)
    tau: list[np.ndarray] = field(default_factory=list)
    tau_clip: list[float] = field(default_factory=list)
    q_max: np.ndarray = field(default_factory=lambda: np.zeros(7))  # max |q| per joint, rad
    q_ratio: float = 0.0  # max over physics steps and joints of |q| / limit
    dq_ratio: float = 0.0  # max |dq| / limit
    tau_ratio: float = 0.0  # max |tau| / limit


def simulate(
    model: mujoco.MjModel,
    robot: RobotModel,
    ctrl: CartesianImpedanceController,
    target: ImpedanceTarget,
    seconds: float,
    *,
    update: Callable[[ImpedanceTarget, float], None] | None = None,
    force: np.ndarray | None = None,
    q0: np.ndarray = ARM.home,
) -> Episode:
    """Physics 1 ms, control every 2 ms (data.ctrl = tau clipped to the limits); `force` (N,
    world) acts on link7 at the flange point through xfrc_applied."""
    data = mujoco.MjData(model)
    data.qpos[:] = q0
    mujoco.mj_forward(model, data)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "link7")
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "flange")
    ctrl.reset()
    q_max = np.zeros(7)
    dq_ratio = 0.0
    ep = Episode(final=robot.state(data.qpos.copy(), data.qvel.copy()))
    for k in range(round(seconds / DT)):
        if update is not None:
            update(target, k * DT)
        state = robot.state(data.qpos.copy(), data.qvel.copy())
        tau = ctrl.compute(state, target, DT)
        d = ctrl.diagnostics
        ep.paths.append(d.path)
        ep.dropped.append(d.dropped)
        ep.active.append(d.active_limits)
        ep.compute_us.append(d.compute_time_us)
        ep.tau.append(tau)
        ep.tau_clip.append(d.tau_clip)
        data.ctrl[:] = np.clip(tau, -ARM.torque_limits, ARM.torque_limits)
        for _ in range(PHYSICS_PER_CONTROL):
            if force is not None:
                # xfrc_applied acts at the body's centre of mass: add the moment of moving it
                # to the flange point.
                data.xfrc_applied[body, :3] = force
                data.xfrc_applied[body, 3:] = np.cross(
                    data.site_xpos[site] - data.xipos[body], force
                )
            mujoco.mj_step(model, data)
            np.maximum(q_max, np.abs(data.qpos), out=q_max)
            dq_ratio = max(dq_ratio, float(np.max(np.abs(data.qvel) / ARM.velocity_limits)))
    mujoco.mj_forward(model, data)
    ep.final = robot.state(data.qpos.copy(), data.qvel.copy())
    ep.q_max, ep.dq_ratio = q_max, dq_ratio
    ep.q_ratio = float(np.max(q_max / ARM.position_upper))
    ep.tau_ratio = float(np.max(np.abs(np.array(ep.tau)) / ARM.torque_limits))
    return ep


def assert_within_limits(ep: Episode) -> None:
    """(c): no joint exceeds its position, velocity or torque limit, the QP's torque never
    needed clipping, and the torque rate held except where it was reported dropped."""
    assert ep.q_ratio < 1.0 and ep.dq_ratio < 1.0 and ep.tau_ratio <= 1.0
    assert max(ep.tau_clip) <= 1e-6
    taus = np.array(ep.tau)
    rate_ok = np.abs(np.diff(taus, axis=0)).max(axis=1) <= RATE * DT + 1e-6
    dropped = np.array(["torque_rate" in d for d in ep.dropped[1:]])
    assert np.all(rate_ok | dropped)


def summary(name: str, ep: Episode) -> str:
    paths = collections.Counter(ep.paths)
    us = np.array(ep.compute_us)
    p = np.array(ep.paths)
    times = {k: round(float(np.median(us[p == k])), 1) for k in paths}
    return (
        f"{name}: paths {dict(paths)} median us {times}; max |q|/lim {ep.q_ratio:.3f}, "
        f"|dq|/lim {ep.dq_ratio:.3f}, |tau|/lim {ep.tau_ratio:.3f}"
    )


def test_start_pose(robot: RobotModel) -> None:
    state = robot.state(ARM.home, np.zeros(7))
    assert state.position == pytest.approx([0.58, 0.0, 0.25], abs=0.005)
    assert state.rotation[:, 2] == pytest.approx([0.0, 0.0, -1.0], abs=1e-5)  # flange z down


@pytest.mark.parametrize(
    ("force", "stiffness"),
    [((10.0, 0.0, 0.0), 500.0), ((0.0, -8.0, 0.0), 400.0), ((0.0, 0.0, -5.0), 250.0)],
)
def test_static_force_displaces_by_f_over_k(
    mj_model: mujoco.MjModel, robot: RobotModel, force: tuple[float, ...], stiffness: float
) -> None:
    """(a) a static force on the flange moves it by F / K at steady state (within 10 %)."""
    ctrl = CartesianImpedanceController(ARM)
    start = robot.state(ARM.home, np.zeros(7))
    target = ImpedanceTarget.hold(start, translational_stiffness=stiffness)
    f = np.array(force)
    ep = simulate(mj_model, robot, ctrl, target, 3.0, force=f)
    disp = ep.final.position - start.position
    expected = f / stiffness
    print(summary(f"force {force}", ep), f"displacement {disp} vs F/K {expected}")
    axis = int(np.argmax(np.abs(f)))
    assert disp[axis] == pytest.approx(expected[axis], rel=0.10)
    others = np.delete(disp, axis)
    assert np.all(np.abs(others) <= 0.1 * abs(expected[axis]))
    assert np.linalg.norm(ep.final.jac[:3] @ ep.final.dq) < 1e-3  # at rest
    assert_within_limits(ep)


@pytest.mark.parametrize("direction", [(0.0, 1.0, 0.0), (-0.6, 0.0, 0.8)])
def test_linear_move_reaches_target(
    mj_model: mujoco.MjModel, robot: RobotModel, direction: tuple[float, ...]
) -> None:
    """(b) a 0.3 m move, the reference interpolated at 0.1 m/s, ends within 2 mm and settles."""
    ctrl = CartesianImpedanceController(ARM)
    start = robot.state(ARM.home, np.zeros(7))
    target = ImpedanceTarget.hold(start, translational_stiffness=500.0)
    p0 = start.position.copy()
    goal = p0 + 0.3 * np.array(direction) / np.linalg.norm(direction)
    duration = 0.3 / 0.1

    def update(tgt: ImpedanceTarget, t: float) -> None:
        tgt.position[:] = p0 + min(t / duration, 1.0) * (goal - p0)

    ep = simulate(mj_model, robot, ctrl, target, duration + 2.0, update=update)
    err = np.linalg.norm(ep.final.position - goal)
    speed = np.linalg.norm(ep.final.jac[:3] @ ep.final.dq)
    print(summary(f"move {direction}", ep), f"final error {err * 1e3:.3f} mm, speed {speed:.2e}")
    assert err < 0.002
    assert speed < 0.005  # m/s
    assert ep.paths.count("fast") == len(ep.paths)  # free motion never needs the solver
    assert_within_limits(ep)


def test_aggressive_target_respects_velocity_and_torque_rate(
    mj_model: mujoco.MjModel, robot: RobotModel
) -> None:
    """(c) a 0.45 m target jump at 2000 N/m: the velocity rows and the torque-rate rows are
    active, the joints stay within their limits, and the arm still arrives."""
    ctrl = CartesianImpedanceController(ARM)
    start = robot.state(ARM.home, np.zeros(7))
    target = ImpedanceTarget.hold(start, translational_stiffness=2000.0, rotational_stiffness=150.0)
    target.position[:] = start.position + np.array([-0.1, 0.35, 0.25])
    ep = simulate(mj_model, robot, ctrl, target, 2.0)
    print(summary("jump", ep))
    active = collections.Counter(a for step in ep.active for a in step)
    assert active["joint_velocity"] > 50 and active["torque_rate"] > 5
    assert ep.dq_ratio > 0.9  # the velocity limit was reached ...
    assert_within_limits(ep)  # ... but not exceeded
    assert ep.paths.count("relaxed") <= 0.01 * len(ep.paths)
    assert np.linalg.norm(ep.final.position - target.position) < 0.002


def test_rotation_past_the_joint_range_respects_position_limits(
    mj_model: mujoco.MjModel, robot: RobotModel
) -> None:
    """(c) a reference turned 178 deg about the flange axis drives joints into their position
    rows; no joint passes its limit (the rows keep a 0.05 rad margin)."""
    ctrl = CartesianImpedanceController(ARM)
    start = robot.state(ARM.home, np.zeros(7))
    target = ImpedanceTarget(
        start.position,
        start.rotation @ pin.exp3(np.array([0.0, 0.0, np.deg2rad(178.0)])),
        rotational_stiffness=150.0,
        rest_posture=ARM.home,
    )
    ep = simulate(mj_model, robot, ctrl, target, 2.0)
    print(summary("rotate", ep))
    active = collections.Counter(a for step in ep.active for a in step)
    assert active["joint_position"] > 10 and active["joint_velocity"] > 10
    assert np.all(ep.q_max <= ARM.position_upper - 0.05 + 2e-3), ep.q_max
    assert_within_limits(ep)
    assert ep.paths.count("relaxed") <= 0.02 * len(ep.paths)


#: The solve of the Ctrl-C test, in a process of its own: pytest's output capture in the suite's
#: process swallowed the signal now and then (1 run of 3 of the whole suite), as it does the
#: learner's (tests/test_rundir.py runs those in subprocesses too).
_CTRL_C_IN_A_SOLVE = """
import os, signal, sys, threading
import numpy as np
from skilang.runtime.control.problem import QPProblem
from skilang.runtime.control.qp import OsqpBackend

endless = {"max_iter": 2_000_000_000, "check_termination": 0, "polishing": False}
backend = OsqpBackend(7, endless)
qp = QPProblem(7)
qp.reset(np.eye(7))
qp.P[:] = np.eye(7)
qp.q[:] = 1.0
threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT)).start()
try:
    backend.solve(qp, None)
except KeyboardInterrupt:
    sys.exit(42)
sys.exit(1)
"""


def test_a_ctrl_c_inside_an_osqp_solve_reaches_python() -> None:
    """OSQP's solve takes SIGINT with a handler of its own and reports it as the status
    "interrupted": the backend hands it back, so Ctrl-C stops an episode mid-solve. (A solve
    that never terminates, so the signal is sure to land inside it.)"""
    for _ in range(3):
        run = subprocess.run(
            [sys.executable, "-c", _CTRL_C_IN_A_SOLVE], capture_output=True, text=True, timeout=60
        )
        assert run.returncode == 42, run.stdout + run.stderr
