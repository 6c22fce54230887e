"""Per-control-step records of an episode: what the reward terms need, written in one call.

Units and frames: s, m, N, Nm, rad, rad/s; positions and forces in the world frame. Rows are
control steps; `Trace.trim(n)` keeps the ones actually run. `TraceRecorder.record(n, ...)`
writes one row with a single compiled call from arrays it took from MuJoCo's buffers, so
recording costs a few microseconds per step instead of one numpy call per field.

The `contact` column is the net contact force (N, world frame) the rest of the world exerts on
the robot side: every geom `g` with `robot_geoms[g] == 1` (the links, the tool, the gripper, and
an object while the gripper holds it: `SimulationBackend.grasped`). Contacts between two
robot-side geoms (fingers squeezing a held peg) are internal and not counted. It is summed from
MuJoCo's contacts and constraint forces of the last physics step of the control step
(`_contact_force`); `contact_peaks` reduces it to an episode's peak and touchdown peak.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from numba import njit

#: Contact force (N) above which the robot side touches something (a held object's weight
#: stays below it for objects under ~100 g).
TOUCHDOWN_THRESHOLD_N = 1.0
#: Seconds after a touchdown within which its peak is taken: the impact and the controller's
#: first rebound, before a skill's steady pressing.
TOUCHDOWN_WINDOW_S = 0.3
#: Seconds without contact before a touching step that make it a new touchdown.
TOUCHDOWN_FREE_S = 0.2


@dataclass
class Trace:
    """Per control step records (rows = control steps actually run)."""

    t: np.ndarray  # (n,) s
    tool: np.ndarray  # (n, 3) m: the tool point
    reference: np.ndarray  # (n, 3) m: the controller's reference (incl. the search overlay)
    wrench: np.ndarray  # (n, 6) N, Nm: the controller's commanded task-space wrench
    contact: np.ndarray  # (n, 3) N: net contact force of the world on the robot side
    tau: np.ndarray  # (steps, joints) Nm: the commanded joint torques
    q: np.ndarray  # (steps, joints) rad
    dq: np.ndarray  # (steps, joints) rad/s
    objects: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (n, 3) m
    #: name -> (n, 4) orientation quaternions (w, x, y, z), world frame
    orientations: dict[str, np.ndarray] = field(default_factory=dict)

    def trim(self, n: int) -> Trace:
        return Trace(
            self.t[:n],
            self.tool[:n],
            self.reference[:n],
            self.wrench[:n],
            self.contact[:n],
            self.tau[:n],
            self.q[:n],
            self.dq[:n],
            {k: v[:n] for k, v in self.objects.items()},
            {k: v[:n] for k, v in self.orientations.items()},
        )


@dataclass(frozen=True)
class ContactPeaks:
    """An episode's contact-force peaks (N, magnitudes of `Trace.contact`).

    `max_N`: the largest of the episode. A *touchdown* is a control step over
    TOUCHDOWN_THRESHOLD_N after at least TOUCHDOWN_FREE_S without contact (the tool, or what
    the robot holds, meeting something: a peg on a box, fingers on a peg, a pusher on a crate);
    `touchdown_N` is the largest force within TOUCHDOWN_WINDOW_S after any touchdown,
    `touchdowns` how many there were, `first_contact_s` (s) when the first was: 0, 0 and None
    for an episode that never touched anything."""

    max_N: float
    touchdown_N: float
    first_contact_s: float | None
    touchdowns: int = 0
    #: when (s) the episode's peak and the touchdown peak were (None: no such force)
    max_s: float | None = None
    touchdown_s: float | None = None


def contact_peaks(trace: Trace) -> ContactPeaks:
    """The peaks of `trace` up to its first non-finite contact row (an unstable episode's
    forces after that are not physical)."""
    force = np.linalg.norm(trace.contact, axis=1)
    bad = np.flatnonzero(~np.isfinite(force))
    n = int(bad[0]) if bad.size else len(force)
    force, t = force[:n], trace.t[:n]
    if n == 0:
        return ContactPeaks(0.0, 0.0, None)
    top = int(np.argmax(force))
    touching = force > TOUCHDOWN_THRESHOLD_N
    if not touching.any():
        return ContactPeaks(float(force[top]), 0.0, None, max_s=float(t[top]))
    dt = float(t[1] - t[0]) if n > 1 else 1.0
    free = max(1, round(TOUCHDOWN_FREE_S / dt))
    steps = np.arange(n)
    before = np.concatenate([[0], np.cumsum(touching)])  # touching steps before each step
    recent = before[steps] - before[np.maximum(steps - free, 0)]
    onsets = np.flatnonzero(touching & (recent == 0))
    peak, when = max(_window_peak(force, t, int(i)) for i in onsets)
    return ContactPeaks(
        float(force[top]), peak, float(t[onsets[0]]), int(onsets.size), float(t[top]), when
    )


def _window_peak(force: np.ndarray, t: np.ndarray, onset: int) -> tuple[float, float]:
    """The largest force (N) within TOUCHDOWN_WINDOW_S after step `onset`, and its time (s)."""
    window = np.flatnonzero((t >= t[onset]) & (t <= t[onset] + TOUCHDOWN_WINDOW_S))
    k = int(window[np.argmax(force[window])])
    return float(force[k]), float(t[k])


# Column layout of the recorder's block, one row per control step: then the arm's n torques,
# positions and velocities (from _TAU: `_joint_columns`), then the free objects' poses.
_T, _TOOL, _REF, _WRENCH, _CONTACT, _TAU = 0, 1, 4, 7, 13, 16


def _joint_columns(n: int) -> tuple[int, int, int]:
    """Where the positions, the velocities and the objects start in a block of n joints."""
    return _TAU + n, _TAU + 2 * n, _TAU + 3 * n


@njit(cache=True, nogil=True, boundscheck=False)
def _contact_force(
    geom: np.ndarray,
    efc_address: np.ndarray,
    dim: np.ndarray,
    frame: np.ndarray,
    friction: np.ndarray,
    efc_force: np.ndarray,
    pyramidal: bool,
    robot_geoms: np.ndarray,
    block: np.ndarray,
    n: int,
) -> float:
    """Writes into row n of `block` (its contact columns) the net force (N, world) of the
    contacts `geom` (ncon, 2) on the robot-side geoms, from each contact's constraint forces in
    its frame (rows of `frame`: normal from geom1 to geom2, then the two tangents). Elliptic
    cones: the first efc row is the normal force, the next two the frictional forces along the
    tangents; pyramidal ones are decoded as `mju_decodePyramid` does. The force acts on geom2
    (the normal pushes geom2 away from geom1) and its opposite on geom1, as in
    `mj_contactForce`. Returns the force's squared magnitude (N^2)."""
    fx = fy = fz = 0.0
    for c in range(geom.shape[0]):
        g1, g2 = geom[c, 0], geom[c, 1]
        r1 = g1 >= 0 and robot_geoms[g1] != 0
        r2 = g2 >= 0 and robot_geoms[g2] != 0
        adr = efc_address[c]
        if r1 == r2 or adr < 0:  # internal, not the robot's, or excluded from the solver
            continue
        d = dim[c]
        if d == 1:
            fn, f1, f2 = efc_force[adr], 0.0, 0.0
        elif pyramidal:
            fn = 0.0
            for i in range(2 * (d - 1)):
                fn += efc_force[adr + i]
            f1 = (efc_force[adr] - efc_force[adr + 1]) * friction[c, 0]
            f2 = (efc_force[adr + 2] - efc_force[adr + 3]) * friction[c, 1]
        else:
            fn, f1, f2 = efc_force[adr], efc_force[adr + 1], efc_force[adr + 2]
        sign = 1.0 if r2 else -1.0
        fx += sign * (fn * frame[c, 0] + f1 * frame[c, 3] + f2 * frame[c, 6])
        fy += sign * (fn * frame[c, 1] + f1 * frame[c, 4] + f2 * frame[c, 7])
        fz += sign * (fn * frame[c, 2] + f1 * frame[c, 5] + f2 * frame[c, 8])
    row = block[n]
    row[_CONTACT], row[_CONTACT + 1], row[_CONTACT + 2] = fx, fy, fz
    return fx * fx + fy * fy + fz * fz


@njit(cache=True, nogil=True, boundscheck=False)
def _record(
    n: int,
    t: float,
    tool: np.ndarray,
    reference: np.ndarray,
    offset: np.ndarray,
    wrench: np.ndarray,
    tau: np.ndarray,
    qpos: np.ndarray,
    qvel: np.ndarray,
    xpos: np.ndarray,
    xquat: np.ndarray,
    bodies: np.ndarray,
    block: np.ndarray,
    q_at: int,
    dq_at: int,
    objects_at: int,
) -> None:
    row = block[n]
    row[_T] = t
    for i in range(3):
        row[_TOOL + i] = tool[i]
        row[_REF + i] = reference[i] + offset[i]
    for i in range(6):
        row[_WRENCH + i] = wrench[i]
    for i in range(q_at - _TAU):  # the arm's joints, as the block was laid out for
        row[_TAU + i] = tau[i]
        row[q_at + i] = qpos[i]
        row[dq_at + i] = qvel[i]
    k = bodies.shape[0]
    for j in range(k):
        b = bodies[j]
        for i in range(3):
            row[objects_at + 3 * j + i] = xpos[b, i]
        for i in range(4):
            row[objects_at + 3 * k + 4 * j + i] = xquat[b, i]


class TraceRecorder:
    """Preallocates a `Trace` of `steps` rows for a scene and records rows into it.

    `free_bodies`: object name -> MuJoCo body id of the simulated free objects;
    `robot_geoms`: 1 for each robot-side geom id (`Scene.robot_geoms`), else 0: read at every
    step, so a grasp that changes it in place counts from the next step on; `joints`: the
    arm's (`Arm.n`), its torques, positions and velocities recorded.
    The trace's arrays are column views of one block (a row per step).
    """

    def __init__(
        self,
        data: mujoco.MjData,
        steps: int,
        free_bodies: dict[str, int],
        robot_geoms: np.ndarray,
        joints: int,
    ) -> None:
        k, n = len(free_bodies), joints
        q_at, dq_at, objects_at = self._columns = _joint_columns(n)
        block = self._block = np.zeros((steps, objects_at + 7 * k))
        quats = objects_at + 3 * k
        self.trace = Trace(
            t=block[:, _T],
            tool=block[:, _TOOL : _TOOL + 3],
            reference=block[:, _REF : _REF + 3],
            wrench=block[:, _WRENCH : _WRENCH + 6],
            contact=block[:, _CONTACT : _CONTACT + 3],
            tau=block[:, _TAU : _TAU + n],
            q=block[:, q_at : q_at + n],
            dq=block[:, dq_at : dq_at + n],
            objects={
                name: block[:, objects_at + 3 * i : objects_at + 3 * i + 3]
                for i, name in enumerate(free_bodies)
            },
            orientations={
                name: block[:, quats + 4 * i : quats + 4 * i + 4]
                for i, name in enumerate(free_bodies)
            },
        )
        if robot_geoms.dtype != np.uint8 or robot_geoms.shape != (data.model.ngeom,):
            raise ValueError("robot_geoms must be a uint8 array with one entry per geom")
        self._bodies = np.array(list(free_bodies.values()), dtype=np.int64)
        self._robot_geoms = robot_geoms
        self._data = data
        self._pyramidal = data.model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
        # views of MjData's fixed buffers, valid as long as `data`; the contact and constraint
        # arrays move with every step's contact count, so they are fetched per step
        self._qpos, self._qvel = data.qpos, data.qvel
        self._xpos, self._xquat = data.xpos, data.xquat

    def record(
        self,
        n: int,
        t: float,
        tool: np.ndarray,
        reference: np.ndarray,
        offset: np.ndarray,
        wrench: np.ndarray,
        tau: np.ndarray,
    ) -> float:
        """Row n: time t (s), the tool point and reference + offset (m), the commanded wrench
        (N, Nm) and torques (Nm); the rest is read from MuJoCo's current data. Returns the
        squared magnitude (N^2) of the row's contact force (the arm's guard reads it)."""
        _record(
            n,
            t,
            tool,
            reference,
            offset,
            wrench,
            tau,
            self._qpos,
            self._qvel,
            self._xpos,
            self._xquat,
            self._bodies,
            self._block,
            *self._columns,
        )
        return _write_contact(self._data, self._pyramidal, self._robot_geoms, self._block, n)


_NO_FRICTION = np.zeros((0, 5))


def _write_contact(
    data: mujoco.MjData, pyramidal: bool, robot_geoms: np.ndarray, block: np.ndarray, n: int
) -> float:
    """Row n's contact force (see `_contact_force`); its squared magnitude (N^2)."""
    # free motion (no contact at all) skips fetching the contact arrays (~1 us of views)
    if data.ncon:
        contact = data.contact
        return _contact_force(
            contact.geom,
            contact.efc_address,
            contact.dim,
            contact.frame,
            contact.friction if pyramidal else _NO_FRICTION,
            data.efc_force,
            pyramidal,
            robot_geoms,
            block,
            n,
        )
    return 0.0


def robot_contact_force(data: mujoco.MjData, robot_geoms: np.ndarray) -> np.ndarray:
    """The net contact force (N, world frame) the rest of the world exerts on the robot-side
    geoms (`robot_geoms[g] == 1`) in MuJoCo's current contacts: what the trace's `contact`
    column records."""
    block = np.zeros((1, _CONTACT + 3))
    pyramidal = data.model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    _write_contact(data, pyramidal, robot_geoms, block, 0)
    return block[0, _CONTACT:]
