"""place: set the held object down on a location under impedance, find the opening when it
stands on a rim, let go once it presses on the surface, and retreat.

Phases:

- `align`: a position-controlled move until the held object's bottom is ALIGN_HEIGHT above the
  believed location plus the approach offsets (the last FINAL_DISTANCE at FINAL_SPEED). Where
  the bottom is comes from the world model alone: the object is held at its believed `grasp`
  anchor (where `pick` closed the fingers), so its bottom is its believed `bottom` relative to
  that, from the tool point.
- `lower`: still position-controlled (LOWER_STIFFNESS), the reference is lowered at
  `lowering_speed` until the sensed contact force pushes the object up by TOUCH_FORCE, more
  than sideways (`common.supported`). Where it touched decides: with the object's bottom
  within SEATED of the location's height it stands there (`press`); higher, it stands on
  something (a slot's collar, a fixture's rim): `search`. No surface within BELOW under the
  believed location fails the skill.
- `press`: the same descent goes on (the press rising at LOWER_STIFFNESS times the lowering
  speed) until the sensed upward force reaches `release_force`: the object is seated.
- `search`: the reference SEARCH_PRESS below where the tool stopped (pressing with about
  LOWER_STIFFNESS * SEARCH_PRESS), x and y compliant around that point plus an Archimedes
  spiral (`search_radius`, `search_speed`, `search_pitch`), until the tool drops DROP below
  where it stood (the object found the opening): `lower` again from there. A spiral that has
  gone out and back SEARCH_PASSES times without a drop fails the skill; with `search_radius` 0
  a place that stands high fails at once, saying how high.
- `release`: the reference where the tool is (the press taken off), the fingers open,
  RELEASE_S.
- `retreat`: up to the approach pose.

Every decision is taken from the tool point, the sensed contact force and the world model;
the final check (the object's bottom within PLACE_TOLERANCE of the location, the `object_at`
postcondition) is the simulated world's, for scoring. Fails, as a recorded outcome, when the
arm's tool cannot let go (no gripper), when a phase above fails, or when the object does not end
within PLACE_TOLERANCE of the location.
"""

from __future__ import annotations

import math

import numpy as np

from skilang.model import Condition
from skilang.runtime.motion import SpiralOverlay
from skilang.runtime.objects.base import BOTTOM
from skilang.stdlib.common import (
    ROT_STIFFNESS,
    TOUCH_FORCE,
    Descent,
    MotionSkill,
    Status,
    believed_in_hand,
    supported,
)

ALIGN_HEIGHT = 0.02  # m: the object's bottom this far above the location before lowering
ALIGN_SPEED = 0.1  # m/s
FINAL_DISTANCE = 0.015  # m: the last stretch of the align move ...
FINAL_SPEED = 0.03  # m/s: ... this slow (overshoots ~1 mm)
#: N/m in x, y, z while lowering and searching: the press rises at LOWER_STIFFNESS[2] times
#: the lowering speed once the object stands on something
LOWER_STIFFNESS = np.array([500.0, 500.0, 800.0])
#: N/m in x and y while searching: the spiral is followed closely against the friction on
#: the rim (at 500 N/m the tool lagged it by ~2 mm, and cut its turns short)
SEARCH_STIFFNESS = 1000.0
BELOW = 0.005  # m under the believed location: the lowering gives up there
#: m: a contact with the object's bottom this close to the location's height is the
#: location; higher, the object stands on something above it
SEATED = 0.005
SETTLE_S = 1.0  # s after the lowering's end for a contact to build up
SEARCH_PRESS = 0.002  # m: the search's reference below where the tool stood
DROP = 0.0015  # m: the tool this far below where it stood: the object found the opening
SEARCH_PASSES = 2  # times the spiral goes out to its radius and back before giving up
RELEASE_S = 0.4  # s for the fingers to open
RETREAT_SPEED = 0.1  # m/s
PLACE_TOLERANCE = 0.01  # m: the object's bottom this close to the location: placed


class Place(MotionSkill):
    """Parameters: `approach_offset_x/y` (m, world axes) added to where the object is set down,
    `search_radius` (m; 0: no search), `lowering_speed` (m/s), `release_force` (N: the sensed
    upward force at which the seated object is let go), `search_speed` (m/s along the spiral)
    and `search_pitch` (m between its turns)."""

    ARGUMENTS = ("arm", "obj", "where", "approach")
    PARAMETERS = (
        "approach_offset_x",
        "approach_offset_y",
        "search_radius",
        "lowering_speed",
        "release_force",
        "search_speed",
        "search_pitch",
    )

    def initialise(self) -> None:
        super().initialise()
        backend = self.backend
        if backend is None:
            return
        self.obj, self.where = self.args["obj"], self.args["where"]
        self.placed = False
        if backend.gripper is None:
            return  # update() fails, saying why
        #: tool point to the held object's bottom, as the world model has it (m)
        self.bottom = believed_in_hand(backend, self.obj, BOTTOM)
        self.location = backend.believed_position(self.where)
        self.spot = self.location - self.bottom
        self.spot[:2] += [self.number("approach_offset_x"), self.number("approach_offset_y")]
        above = self.spot + np.array([0.0, 0.0, ALIGN_HEIGHT])
        self.move("align", above, ALIGN_SPEED, final=(FINAL_DISTANCE, FINAL_SPEED))

    # ---- phases ------------------------------------------------------------------------------
    def _lower(self) -> None:
        """Enters `lower` from where the tool is: down at the lowering speed, far enough to
        press with the release force on a surface BELOW under the believed location."""
        backend = self.backend
        assert backend is not None
        backend.hold(here=True)
        backend.set_compliance(
            stiffness=LOWER_STIFFNESS, rot_stiffness=np.full(3, ROT_STIFFNESS), wrench=np.zeros(6)
        )
        above = float(backend.tool_position()[2] - self.spot[2])
        press = self.number("release_force") / LOWER_STIFFNESS[2]
        speed = self.number("lowering_speed")
        self.descent = Descent(depth=max(0.0, above) + BELOW + press, speed=speed)
        #: s (simulated): the descent's end, and SETTLE_S for a contact to build up
        self._lower_until = float(backend.time) + self.descent.depth / speed + SETTLE_S
        backend.set_motion(None, self.descent)
        self.enter("lower")

    def _height(self) -> float:
        """How high (m) the held object's bottom stands above the believed location."""
        assert self.backend is not None
        return float(self.backend.tool_position()[2] + self.bottom[2] - self.location[2])

    def _search(self) -> Status:
        """Enters `search` around where the tool stands (or fails when there is none)."""
        backend = self.backend
        assert backend is not None
        radius = self.number("search_radius")
        height = self._height()
        if radius <= 0.0:
            backend.hold(here=True)
            self.feedback_message = (
                f"lower: '{self.obj}' stands {height * 1000:.1f} mm above '{self.where}' "
                "(no search: search_radius 0)"
            )
            return Status.FAILURE
        backend.hold(here=True)
        backend.set_compliance(
            stiffness=np.array([SEARCH_STIFFNESS, SEARCH_STIFFNESS, LOWER_STIFFNESS[2]])
        )
        self.stood = float(backend.tool_position()[2])
        backend.command.reference[2] = self.stood - SEARCH_PRESS
        speed, pitch = self.number("search_speed"), self.number("search_pitch")
        backend.set_motion(None, SpiralOverlay(radius=radius, velocity=speed, distance=pitch))
        # out to the radius and back in, SEARCH_PASSES times: the spiral's length each way
        self._search_s = SEARCH_PASSES * 2 * math.pi * radius**2 / (pitch * speed) + SETTLE_S
        self.enter("search")
        return Status.RUNNING

    def _release(self) -> None:
        backend = self.backend
        assert backend is not None
        backend.hold(here=True)
        backend.gripper.open()
        backend.grasped(self.obj, False)
        self.enter("release")

    def _judge(self) -> Status:
        """The simulated world's verdict (scoring only): where the object's bottom ended."""
        backend = self.backend
        assert backend is not None
        self.placed = True
        if self.obj in backend.scene.objects:
            where = backend.object_position(self.where)
            error = float(np.linalg.norm(backend.anchor(self.obj, BOTTOM) - where))
            self.placed = error <= PLACE_TOLERANCE
            if not self.placed:
                self.feedback_message = (
                    f"'{self.obj}' ended {error * 1000:.1f} mm from '{self.where}'"
                )
                return Status.FAILURE
        self.feedback_message = f"placed '{self.obj}'"
        return Status.SUCCESS

    def update(self) -> Status:
        backend = self.backend
        if backend is None:
            return self.no_backend()
        if backend.gripper is None:
            return self.no_gripper()
        phase = self.phase.name
        if phase in ("align", "retreat"):
            arrived = self.arrival()
            if arrived != Status.SUCCESS:
                return arrived
            if phase == "retreat":
                return self._judge()
            self._lower()
        elif phase in ("lower", "press"):
            force = self.number("release_force") if phase == "press" else TOUCH_FORCE
            if supported(backend, force):
                if phase == "press":
                    self.descent.stop()
                    self._release()
                elif self._height() > SEATED:
                    self.descent.stop()
                    return self._search()
                else:
                    self.enter("press")
            elif self.descent.done and backend.time > self._lower_until:
                backend.hold()
                self.feedback_message = (
                    f"lower: no surface within {BELOW * 1000:.0f} mm below '{self.where}'"
                    if phase == "lower"
                    else f"press: the press did not reach {force:.1f} N"
                )
                return Status.FAILURE
        elif phase == "search":
            if float(backend.tool_position()[2]) < self.stood - DROP:
                self._lower()
            elif self.in_phase() > self._search_s:
                backend.hold(here=True)
                self.feedback_message = (
                    f"search: no opening within {self.number('search_radius') * 1000:.1f} mm; "
                    f"'{self.obj}' stands {self._height() * 1000:.1f} mm above '{self.where}'"
                )
                return Status.FAILURE
        elif phase == "release" and self.in_phase() >= RELEASE_S:
            approach = backend.believed_position(self.args["approach"])
            self.move("retreat", approach, RETREAT_SPEED)
        self.feedback_message = self.phase.name
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.backend is not None and new_status != Status.SUCCESS:
            self.backend.hold()

    def observe(self, condition: Condition) -> bool | None:
        if condition.predicate == "object_at" and not condition.negated:
            return self.placed
        return None
