"""The Wilson score interval of a success rate: what the validation reports and what a race
over worlds (runtime/learning/race.py) decides a success requirement by."""

from __future__ import annotations

import math

#: The 97.5 % quantile of the standard normal: the z of a two-sided 95 % interval.
Z95 = 1.959963984540054
#: The 84 % quantile (one-sided): the z at which a race over worlds judges a success
#: requirement (runtime/learning/race.py), both what it stops and what it admits to the front.
RACE_Z = 1.0


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (`successes` of `n` trials), with
    the normal quantile `z` (95 %: Z95):

        centre = (p + z^2 / 2n) / (1 + z^2 / n)
        half   = z / (1 + z^2 / n) * sqrt(p (1 - p) / n + z^2 / 4n^2)

    with p = successes / n. Unlike the normal (Wald) interval it stays inside [0, 1] and does
    not collapse to a point at 0 or n successes, which is where a robot skill's rates sit."""
    if n <= 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n and n >= 1, got {successes} of {n}")
    p = successes / n
    z2 = z * z
    denominator = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denominator
    half = z / denominator * math.sqrt(p * (1.0 - p) / n + z2 / (4 * n * n))
    # exact at the ends: 0 successes has lower bound 0, n successes upper bound 1
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


def shown_rate(successes: int, n: int) -> float:
    """The success rate `successes` of `n` worlds show: the lower end of its Wilson interval
    at RACE_Z (3 of 3: 75 %, 15 of 15: 94 %), what a race admits by and the closest are
    ranked by."""
    return wilson_interval(successes, n, RACE_Z)[0]
