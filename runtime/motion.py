"""Motion generators: reference trajectories for the impedance controller's set point.

Units: m, s, m/s; positions in the world frame. Each generator is stepped once per control
period with `step(dt)` and returns the reference (or the overlay offset) for that instant, in
an array it owns and overwrites at the next step (per-step arithmetic on 3-vectors is done in
Python floats: numpy's per-call overhead on arrays this small was ~1.5 µs of each 2 ms step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class LinearMotion:
    """Straight-line interpolation from `start` to `goal` at constant `speed` (m/s), with a
    short ramp at both ends (`accel`, m/s^2) so the reference has no velocity jumps."""

    start: np.ndarray
    goal: np.ndarray
    speed: float
    accel: float = 0.5
    t: float = 0.0
    _delta: np.ndarray = field(init=False)
    _length: float = field(init=False)
    _duration: float = field(init=False)
    _t_ramp: float = field(init=False)
    _line: tuple[float, ...] = field(init=False)  # delta then start, as floats
    _out: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.start = np.asarray(self.start, dtype=float)
        self.goal = np.asarray(self.goal, dtype=float)
        self._delta = self.goal - self.start
        self._length = float(np.linalg.norm(self._delta))
        self._line = (*self._delta.tolist(), *self.start.tolist())
        self._out = np.empty(3)
        v = max(self.speed, 1e-6)
        a = max(self.accel, 1e-6)
        if self._length <= v * v / a:  # triangular profile: never reaches full speed
            self._t_ramp = math.sqrt(self._length / a)
            self.speed = a * self._t_ramp
            self._duration = 2 * self._t_ramp
        else:
            self._t_ramp = v / a
            self._duration = self._length / v + self._t_ramp

    @property
    def duration(self) -> float:
        return self._duration

    @property
    def done(self) -> bool:
        return self.t >= self._duration

    def _distance(self, t: float) -> float:
        a, v, tr, T = self.accel, self.speed, self._t_ramp, self._duration
        if t <= 0:
            return 0.0
        if t >= T:
            return self._length
        if t < tr:
            return 0.5 * a * t * t
        if t > T - tr:
            return self._length - 0.5 * a * (T - t) ** 2
        return 0.5 * a * tr * tr + v * (t - tr)

    def step(self, dt: float) -> np.ndarray:
        self.t += dt
        out = self._out
        if self._length == 0.0:
            out[:] = self.goal
            return out
        f = self._distance(self.t) / self._length
        dx, dy, dz, sx, sy, sz = self._line
        out[0], out[1], out[2] = dx * f + sx, dy * f + sy, dz * f + sz
        return out


@dataclass
class SpiralOverlay:
    """Archimedes spiral search in the plane normal to z (REFERENCE section 1).

    Each control step: dtheta = v dt / (r + 0.001), dr = dtheta * d / (2 pi); the radius is
    capped at `radius`; with `allow_decrease` it then spirals back inward and out again.
    `velocity` = path velocity (m/s), `distance` = distance between turns (m).
    """

    radius: float
    velocity: float
    distance: float
    allow_decrease: bool = True
    r: float = 0.0
    theta: float = 0.0
    _direction: float = 1.0
    _out: np.ndarray = field(default_factory=lambda: np.zeros(3), init=False)

    def step(self, dt: float) -> np.ndarray:
        """The (x, y, 0) offset (m) to add to the reference."""
        out = self._out
        if self.radius <= 0.0 or self.velocity <= 0.0:
            out[0] = out[1] = 0.0
            return out
        dtheta = self.velocity * dt / (self.r + 0.001)
        self.theta += dtheta
        self.r += self._direction * dtheta * self.distance / (2 * math.pi)
        if self.r >= self.radius:
            self.r = self.radius
            if self.allow_decrease:
                self._direction = -1.0
        elif self.r <= 0.0:
            self.r = 0.0
            self._direction = 1.0
        out[0], out[1] = self.r * math.cos(self.theta), self.r * math.sin(self.theta)
        return out
