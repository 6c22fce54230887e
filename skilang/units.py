"""Units and dimensions. Every quantity is converted to SI (m, kg, s, rad, N) at compile time.

A dimension is a vector of exponents over (length, mass, time, angle). Angle is kept as a
dimension of its own so that a rotational stiffness in N/m, or an angle given in mm, is caught.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

Dim = tuple[int, int, int, int]  # length, mass, time, angle

DIMENSIONLESS: Dim = (0, 0, 0, 0)

#: The dimensions that have a name, used for property kinds and for messages.
NAMED_DIMS: dict[str, Dim] = {
    "scalar": DIMENSIONLESS,
    "length": (1, 0, 0, 0),
    "mass": (0, 1, 0, 0),
    "time": (0, 0, 1, 0),
    "angle": (0, 0, 0, 1),
    "velocity": (1, 0, -1, 0),
    "acceleration": (1, 0, -2, 0),
    "angular_velocity": (0, 0, -1, 1),
    "force": (1, 1, -2, 0),
    "torque": (2, 1, -2, 0),
    "stiffness": (0, 1, -2, 0),
    "rotational_stiffness": (2, 1, -2, -1),
    "damping": (0, 1, -1, 0),
    "frequency": (0, 0, -1, 0),
    "area": (2, 0, 0, 0),
}

_DIM_NAMES = {v: k for k, v in NAMED_DIMS.items()}

#: Unit atoms: SI scale factor and dimension. The grammar's UNIT terminal lists the same atoms.
ATOMS: dict[str, tuple[float, Dim]] = {
    "m": (1.0, (1, 0, 0, 0)),
    "cm": (1e-2, (1, 0, 0, 0)),
    "mm": (1e-3, (1, 0, 0, 0)),
    "um": (1e-6, (1, 0, 0, 0)),
    "km": (1e3, (1, 0, 0, 0)),
    "rad": (1.0, (0, 0, 0, 1)),
    "deg": (math.pi / 180.0, (0, 0, 0, 1)),
    "s": (1.0, (0, 0, 1, 0)),
    "ms": (1e-3, (0, 0, 1, 0)),
    "us": (1e-6, (0, 0, 1, 0)),
    "min": (60.0, (0, 0, 1, 0)),
    "kg": (1.0, (0, 1, 0, 0)),
    "g": (1e-3, (0, 1, 0, 0)),
    "N": (1.0, (1, 1, -2, 0)),
    "kN": (1e3, (1, 1, -2, 0)),
    "mN": (1e-3, (1, 1, -2, 0)),
    "Nm": (1.0, (2, 1, -2, 0)),
    "Nmm": (1e-3, (2, 1, -2, 0)),
    "Hz": (1.0, (0, 0, -1, 0)),
}


def atom_alternation() -> str:
    """The unit atoms as a regular-expression alternation, longest first (so that `mm` is not
    read as `m` followed by `m`): the grammar's UNIT terminal is built from it."""
    return "|".join(sorted(ATOMS, key=lambda a: (-len(a), a)))


SI_UNIT: dict[Dim, str] = {
    (1, 0, 0, 0): "m",
    (0, 1, 0, 0): "kg",
    (0, 0, 1, 0): "s",
    (0, 0, 0, 1): "rad",
    (1, 0, -1, 0): "m/s",
    (1, 0, -2, 0): "m/s^2",
    (0, 0, -1, 1): "rad/s",
    (1, 1, -2, 0): "N",
    (2, 1, -2, 0): "Nm",
    (0, 1, -2, 0): "N/m",
    (2, 1, -2, -1): "Nm/rad",
    (0, 1, -1, 0): "N*s/m",
    (0, 0, -1, 0): "Hz",
    (2, 0, 0, 0): "m^2",
    DIMENSIONLESS: "1",
}

_TOKEN = re.compile(r"([*/]?)([A-Za-z]+)(?:\^(-?\d+))?")


class UnitError(ValueError):
    """An unknown unit atom; the message names it."""


@dataclass(frozen=True)
class Unit:
    text: str
    scale: float
    dim: Dim

    def to_si(self, value: float) -> float:
        return value * self.scale


def parse_unit(text: str) -> Unit:
    """Parses `N/m`, `Nm/rad`, `m/s^2`, `kg*m^2`; `/` divides the atom right after it."""
    pos = 0
    scale = 1.0
    dim = [0, 0, 0, 0]
    first = True
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None or (first and m.group(1)) or (not first and not m.group(1)):
            raise UnitError(f"malformed unit '{text}'")
        op, atom, exp = m.group(1), m.group(2), int(m.group(3) or 1)
        if atom not in ATOMS:
            raise UnitError(f"unknown unit '{atom}'")
        s, d = ATOMS[atom]
        sign = -1 if op == "/" else 1
        scale *= s ** (sign * exp)
        for i in range(4):
            dim[i] += sign * exp * d[i]
        pos = m.end()
        first = False
    return Unit(text=text, scale=scale, dim=(dim[0], dim[1], dim[2], dim[3]))


def si_dim(unit: str) -> Dim:
    """The dimension of an SI unit as the task model writes it (`si_unit`; "1": none)."""
    return DIMENSIONLESS if unit == "1" else parse_unit(unit).dim


def dim_name(dim: Dim) -> str:
    """A readable name for a dimension: `length`, `force`, or the SI unit when it has no name."""
    if dim in _DIM_NAMES:
        return _DIM_NAMES[dim]
    parts = [
        f"{sym}^{e}" if e != 1 else sym
        for sym, e in zip(("m", "kg", "s", "rad"), dim, strict=True)
        if e != 0
    ]
    return "*".join(parts)


def si_unit(dim: Dim) -> str:
    return SI_UNIT.get(dim) or dim_name(dim)


#: The unit a value of an SI unit is shown in when its task wrote no unit for it: 0.012 m
#: and 0.5236 rad read badly.
READABLE: dict[str, str] = {"m": "mm", "m/s": "mm/s", "rad": "deg", "rad/s": "deg/s"}


def display_unit(unit: str, declared: str | None = None) -> str:
    """The unit values of SI `unit` are shown in: `declared` (the one the task wrote, `mm`)
    where it is a unit of the same dimension, else a readable one (READABLE), else `unit`."""
    if declared:
        try:
            if parse_unit(declared).dim == si_dim(unit):
                return declared
        except UnitError:
            pass  # a unit this version cannot read: shown in the SI one instead
    return READABLE.get(unit, unit)


def from_si(value: float, unit: str) -> float:
    """`value` in SI units expressed in `unit` ("1": unchanged)."""
    return value if unit == "1" else value / parse_unit(unit).scale


def shown_value(
    value: int | float | str,
    unit: str,
    type_: str = "real",
    declared: str | None = None,
    digits: int = 6,
) -> str:
    """`value` (in SI `unit`) as a person reads it, in the unit the task declared where it did
    (`display_unit`): `12 mm`, `-3.5 N`, `45 deg`, `3`; `digits` significant digits. The one
    formatter of parameter values (`skilang compile`, `pareto`, the closest list, policy files'
    `shown`)."""
    if isinstance(value, str) or type_ == "choice":
        return str(value)
    if type_ == "int":
        return str(value) if unit == "1" else f"{value} {unit}"
    shown = display_unit(unit, declared)
    number = f"{from_si(float(value), shown):.{digits}g}"
    return number if shown == "1" else f"{number} {shown}"
