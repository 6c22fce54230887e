"""The per-episode measures a `require` line can limit (`require max_contact <= 50 N`).

One source of their names, dimensions and where the runtime records them: the checker reads
the name and dimension, the runtime reads `field`, the attribute of its per-world outcome
(runtime/learning/evaluation.py `WorldOutcome`) and the column of evaluations.csv that holds
the value, in SI units. A limit is an upper bound: an episode whose measure exceeds it fails.
"""

from __future__ import annotations

from dataclasses import dataclass

from skilang.units import NAMED_DIMS, Dim


@dataclass(frozen=True)
class Measure:
    """`name` as written in a task; `dimension` a name of skilang.units.NAMED_DIMS; `field`
    the runtime's attribute (SI); `unit` the SI unit it is recorded in."""

    name: str
    dimension: str
    field: str
    unit: str
    description: str

    @property
    def dim(self) -> Dim:
        return NAMED_DIMS[self.dimension]


MEASURES: dict[str, Measure] = {
    m.name: m
    for m in (
        Measure(
            "max_contact",
            "force",
            "max_contact_N",
            "N",
            "the largest contact force on the robot side (the links, the tool and what it "
            "holds) during the episode",
        ),
        Measure(
            "touchdown",
            "force",
            "touchdown_N",
            "N",
            "the largest contact force within 0.3 s after the robot side touches something",
        ),
        Measure(
            "duration",
            "time",
            "sim_s",
            "s",
            "the simulated time until the tree finished (the horizon for a timeout)",
        ),
    )
}

#: The arm's protective stop when the task sets none (`Arm { contact_guard 150 N }`), N: above
#: the forces the standard skills press with, below what hurts a part or a fixture.
DEFAULT_CONTACT_GUARD_N = 150.0
