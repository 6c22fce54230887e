"""The controller's `RobotState` read from MuJoCo's own forward pass of the simulated scene.

In simulation the arm's dynamics are already computed by MuJoCo every physics step: the episode
loop splits the control step's first physics step into `mj_step1` (kinematics, inertia, bias
forces at the current state) and `mj_step2` (actuation, constraints, integration), and reads
the state in between. That is the same model pinocchio loads from the same MJCF (the tests
hold M, J and the bias forces equal to 1e-8), without computing it twice. A controller on a
real arm reads its state from pinocchio (`RobotModel.state`); the episode loop can do the same
(`Rates(dynamics="pinocchio")`) to run the controller exactly as it would run there.

Frames and units as in `runtime.robot`: world frame, tool point = the scene's `tool_tip` site,
Jacobian LOCAL_WORLD_ALIGNED (linear rows first), SI units.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numba import njit

from skilang.runtime.robot import RobotState


@njit(cache=True, nogil=True, boundscheck=False)
def _gather(
    qpos: np.ndarray,
    qvel: np.ndarray,
    full_m: np.ndarray,
    qfrc_bias: np.ndarray,
    jacp: np.ndarray,
    jacr: np.ndarray,
    site_xpos: np.ndarray,
    site_xmat: np.ndarray,
    site: int,
    q: np.ndarray,
    dq: np.ndarray,
    mass: np.ndarray,
    bias: np.ndarray,
    jac: np.ndarray,
    position: np.ndarray,
    rotation: np.ndarray,
) -> None:
    """Copy the arm's block (its dofs come first in the scene) into the state's arrays."""
    n = q.shape[0]
    for i in range(n):
        q[i] = qpos[i]
        dq[i] = qvel[i]
        bias[i] = qfrc_bias[i]
        for j in range(n):
            mass[i, j] = full_m[i, j]
        for r in range(3):
            jac[r, i] = jacp[r, i]
            jac[3 + r, i] = jacr[r, i]
    for r in range(3):
        position[r] = site_xpos[site, r]
        for c in range(3):
            rotation[r, c] = site_xmat[site, 3 * r + c]


class MujocoStateReader:
    """Fills one `RobotState` from `data` after `mj_step1` (or `mj_forward`).

    The state's arrays are overwritten by every `read()`: copy what must outlive the control
    step. `djac_dq` (dJ/dt dq) is computed only with `jacobian_derivative=True` (the controller
    does not use it), else it is None.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        site: int,
        joints: int,
        *,
        jacobian_derivative: bool = False,
    ) -> None:
        """`joints`: the arm's (`Arm.n`), the scene's first degrees of freedom."""
        n = self.n = joints
        if n < 1 or model.nv < n or model.jnt_dofadr[n - 1] != n - 1:
            raise ValueError(f"the arm's {n} joints must be the scene's first degrees of freedom")
        self.model, self.data, self.site = model, data, site
        nv = model.nv
        self._full = np.zeros((nv, nv))
        self._jacp = np.zeros((3, nv))
        self._jacr = np.zeros((3, nv))
        self._jacp_dot = np.zeros((3, nv))
        self._jacr_dot = np.zeros((3, nv))
        self._derivative = jacobian_derivative
        # MjData's arrays are views of buffers that live as long as `data`: take them once.
        self._qpos, self._qvel = data.qpos, data.qvel
        self._bias, self._site_xpos, self._site_xmat = (
            data.qfrc_bias,
            data.site_xpos,
            data.site_xmat,
        )
        self._body = int(model.site_bodyid[site])
        self.state = RobotState(
            q=np.zeros(n),
            dq=np.zeros(n),
            position=np.zeros(3),
            rotation=np.eye(3),
            jac=np.zeros((6, n)),
            djac_dq=np.zeros(6) if jacobian_derivative else None,
            mass=np.eye(n),
            bias=np.zeros(n),
        )

    def read(self) -> RobotState:
        """The state at MuJoCo's current (forwarded) time."""
        m, d, s = self.model, self.data, self.state
        mujoco.mj_fullM(m, d, self._full)
        mujoco.mj_jacSite(m, d, self._jacp, self._jacr, self.site)
        _gather(
            self._qpos,
            self._qvel,
            self._full,
            self._bias,
            self._jacp,
            self._jacr,
            self._site_xpos,
            self._site_xmat,
            self.site,
            s.q,
            s.dq,
            s.mass,
            s.bias,
            s.jac,
            s.position,
            s.rotation,
        )
        if self._derivative and s.djac_dq is not None:
            point = self._site_xpos[self.site]
            mujoco.mj_jacDot(m, d, self._jacp_dot, self._jacr_dot, point, self._body)
            s.djac_dq[:3] = self._jacp_dot[:, : self.n] @ s.dq
            s.djac_dq[3:] = self._jacr_dot[:, : self.n] @ s.dq
        return s
