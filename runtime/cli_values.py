"""Command-line values of the runtime's commands (`run`, `learn`, `evaluate`, `pareto`): one
argparse `type=` function per kind of value, shared by every command.

Each function takes the option's text and returns the value, or raises
`argparse.ArgumentTypeError` with the reason: argparse then prints
`skilang CMD: error: argument --X: REASON` and exits with status 2 (a usage error), never a
traceback and never a silent default. Numbers are read in plain decimal notation only: `nan`,
`inf`, `1e309` (which overflows to inf), `0x10`, `1_000` and non-ASCII digits are refused.
The bounds of the learn settings (seed, evaluations, worlds, episode) come from
`skilang.schema.LEARN_SETTINGS`, the same source the compiler checks a learn block against.
`parse_setting` reads a `--set SKILL.PARAM=VALUE[unit]` (a ValueError, checked when the
command runs).

Light on purpose: importing it loads neither MuJoCo nor an optimiser.
"""

from __future__ import annotations

import argparse
import math
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

from skilang.diagnostics import printable, shortened
from skilang.fileio import check_output
from skilang.plugins import PluginError
from skilang.schema import LEARN_SETTINGS, MAX_COUNT, MAX_WORKERS, OPTIMIZERS, ArgSpec

_INT = re.compile(r"[+-]?[0-9]+")
_FLOAT = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
#: A setting given on the command line (`--set`, `--range`): a number and an optional unit.
_VALUE = re.compile(r"^\s*([+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*(\S*)\s*$")


def _shown(text: str) -> str:
    return repr(printable(shortened(text, 60)))


def _whole(text: str) -> int:
    stripped = text.strip()
    if not _INT.fullmatch(stripped):
        raise argparse.ArgumentTypeError(f"expected a whole number, got {_shown(text)}")
    if len(stripped) > 100:  # int() refuses 4300 digits and more; nothing here needs 100
        raise argparse.ArgumentTypeError(f"number too large, got {_shown(text)}")
    return int(stripped)


def _number(text: str) -> float:
    stripped = text.strip()
    if not _FLOAT.fullmatch(stripped):
        raise argparse.ArgumentTypeError(f"expected a number, got {_shown(text)}")
    value = float(stripped)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {_shown(text)}")
    return value


def _bounded(spec: ArgSpec, value: float, text: str, unit: str = "") -> None:
    # Bounds.contains compares a Python int exactly: 10**400 is out of range, not an overflow.
    if not spec.bounds.contains(value):
        raise argparse.ArgumentTypeError(f"must be {spec.bounds.text(unit)}, got {_shown(text)}")


def seed(text: str) -> int:
    """A seed: a whole number in the learn block's `seed` range (0 ... 2^32-1)."""
    value = _whole(text)
    _bounded(LEARN_SETTINGS["seed"], value, text)
    return value


def evaluations(text: str) -> int:
    """An evaluation budget: a whole number >= 1 (the learn block's `evaluations`)."""
    return _count(text, LEARN_SETTINGS["evaluations"])


def worlds(text: str) -> int:
    """Randomised worlds per evaluation (or per start): a whole number >= 1."""
    return _count(text, LEARN_SETTINGS["worlds"])


def race(text: str) -> int | Literal["off"]:
    """The most worlds a raced evaluation gets (the learn block's `race`): a whole number >= 2,
    or `off` (every evaluation gets its worlds)."""
    if text.strip() == "off":
        return "off"
    try:
        return _count(text, LEARN_SETTINGS["race"])
    except argparse.ArgumentTypeError as exc:  # the word is one of the values it takes
        raise argparse.ArgumentTypeError(
            str(exc).replace("a whole number", "a whole number or off", 1)
        ) from None


def episodes(text: str) -> int:
    """A budget in episodes (the learn block's `episodes`): a whole number >= 1."""
    return _count(text, LEARN_SETTINGS["episodes"])


def count(text: str) -> int:
    """How many of something (parameter sets, episodes): a whole number >= 1."""
    return _count(text, ArgSpec("int", minimum=1))


def workers(text: str) -> int:
    """Parallel evaluations: a whole number from 1 to MAX_WORKERS."""
    return _count(text, ArgSpec("int", minimum=1, maximum=MAX_WORKERS))


def _count(text: str, spec: ArgSpec) -> int:
    value = _whole(text)
    if value > MAX_COUNT and spec.maximum is None:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_COUNT}, got {_shown(text)}")
    _bounded(spec, value, text)
    return value


def episode(text: str) -> float:
    """An episode length in seconds: finite, > 0 and at most one simulated hour (the learn
    block's `episode` range, skilang.schema.MAX_EPISODE_S)."""
    value = _number(text)
    _bounded(LEARN_SETTINGS["episode"], value, text, "s")
    return value


def add_episode_option(parser: argparse.ArgumentParser) -> None:
    """`--episode S` (default: the task's learn block), the same for every command."""
    spec = LEARN_SETTINGS["episode"]
    parser.add_argument(
        "--episode",
        type=episode,
        default=None,
        metavar="S",
        help=f"episode length in s, {spec.bounds.text()} (default: the task's learn block, "
        f"else {spec.default:g})",
    )


def _check_path(text: str) -> Path:
    if not text or "\0" in text:
        raise argparse.ArgumentTypeError(f"expected a path, got {_shown(text)}")
    return Path(text)


def out_dir(text: str) -> Path:
    """A directory to write into: an existing directory, or one that can be created (its
    nearest existing parent is a directory this process may write to)."""
    path = _check_path(text)
    try:
        if path.exists():
            if not path.is_dir():
                raise argparse.ArgumentTypeError(f"{_shown(text)} exists and is not a directory")
            if not os.access(path, os.W_OK | os.X_OK):
                raise argparse.ArgumentTypeError(f"{_shown(text)}: not writable")
            return path
        parent = path.absolute().parent
        while not parent.exists():
            parent = parent.parent
    except OSError as exc:  # a name too long, a loop of links
        raise argparse.ArgumentTypeError(f"{_shown(text)}: {exc.strerror or exc}") from None
    if not parent.is_dir():
        raise argparse.ArgumentTypeError(f"{_shown(text)}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{_shown(text)}: cannot create it in {parent}")
    return path


def run_dir(text: str) -> Path:
    """An existing directory to read (a learning run)."""
    path = _check_path(text)
    try:
        if not path.is_dir():
            raise argparse.ArgumentTypeError(f"{_shown(text)}: no such directory")
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{_shown(text)}: {exc.strerror or exc}") from None
    return path


def check_output_file(option: str, path: str) -> None:
    """Refuses (ValueError naming `option` and `path`) an output file that cannot be one: its
    folder does not exist, or a FIFO, device or directory is where it goes (a FIFO would block
    the writer for good). Checked before the work that makes its content."""
    try:
        check_output(path)
    except FileNotFoundError:
        folder = os.path.dirname(path) or "."
        raise ValueError(f"{option} {path}: the folder {folder} does not exist") from None
    except OSError as exc:
        raise ValueError(f"{option} {path}: {exc.strerror or exc}") from None


def is_policy_file(text: str) -> bool:
    """Whether a `--policy` value names a policy file (an existing regular file) rather than
    DIR#K."""
    if not text or "\0" in text:
        return False
    try:
        return Path(text).is_file()
    except (OSError, ValueError):  # a name too long: no file, so it is read as DIR#K
        return False


def policy(text: str) -> str:
    """`DIR#K` (Pareto solution K, a whole number >= 0, of the run in DIR), `DIR#chosen` (the
    one its validation on known starts picks), `DIR#all`, or the path of a policy file (an
    existing file: `skilang export`); the run or the file is read later
    (skilang.runtime.learning.parameter_sets.policy_sets)."""
    if is_policy_file(text):
        return text
    folder, sep, which = text.rpartition("#")
    if not sep or not folder or "\0" in folder:
        missing = " (no such file)" if text.endswith(".json") else ""
        raise argparse.ArgumentTypeError(
            f"expected DIR#K, DIR#chosen, DIR#all or a policy file, got {_shown(text)}{missing}"
        )
    if which not in ("all", "chosen") and not re.fullmatch(r"[0-9]+", which):
        raise argparse.ArgumentTypeError(
            "expected DIR#K with K a solution's rank (0, 1, ...), DIR#chosen or DIR#all, got "
            f"{_shown(text)}"
        )
    return text


def rate(text: str) -> float:
    """A least success rate, as a learn block's `require success >= ...` takes it: a
    percentage (`90 %`, `90%`) in (0, 100] or a fraction in (0, 1] (`0.9`); returns the
    fraction. A number above 1 without `%` is refused with the `%` that would make it one
    (never read as a percentage silently)."""
    stripped = text.strip()
    percent = stripped.endswith("%")
    number = stripped[:-1].strip() if percent else stripped
    if not _FLOAT.fullmatch(number):
        raise argparse.ArgumentTypeError(
            f"expected a percentage (90%) or a fraction (0.9), got {_shown(text)}"
        )
    value = float(number)
    fraction = value / 100.0 if percent else value
    if not (math.isfinite(fraction) and 0.0 < fraction <= 1.0):
        hint = f" (a percentage takes %: {number}%)" if not percent and 1 < value <= 100 else ""
        raise argparse.ArgumentTypeError(
            f"must be in (0, 100] % or a fraction in (0, 1], got {_shown(text)}{hint}"
        )
    return fraction


def ranks(text: str) -> list[int]:
    """`K[,K...]`: front solutions by rank (whole numbers >= 0, each once), in the given order."""
    out: list[int] = []
    for item in text.split(","):
        value = _whole(item.strip())
        if value < 0:
            raise argparse.ArgumentTypeError(f"a rank is 0 or more, got {_shown(item)}")
        if value in out:
            raise argparse.ArgumentTypeError(f"rank {value} given twice")
        out.append(value)
    return out


def optimizer_options(text: str) -> dict[str, Any]:
    """`KEY=VALUE[,KEY=VALUE...]`: options of the optimiser back ends (docs/learning.md),
    whole numbers read as such (`initial_samples=20,sampler=gp`). A key no back end has is
    refused here; the chosen back end checks its own when the run starts."""
    known: dict[str, ArgSpec] = {}
    for name in OPTIMIZERS:
        try:
            known.update(OPTIMIZERS[name].args)
        except PluginError:
            continue  # an installed back end that cannot load is reported if it is chosen
    out: dict[str, Any] = {}
    for item in text.split(","):
        key, sep, value = (part.strip() for part in item.partition("="))
        if not sep or not key or not value:
            raise argparse.ArgumentTypeError(
                f"expected KEY=VALUE[,KEY=VALUE...], got {_shown(text)}"
            )
        if key not in known:
            raise argparse.ArgumentTypeError(
                f"unknown optimiser option {_shown(key)} (options: {', '.join(sorted(known))})"
            )
        if key in out:
            raise argparse.ArgumentTypeError(f"option {_shown(key)} given twice")
        out[key] = _whole(value) if known[key].kind == "int" else value
    return out


def parse_setting(text: str) -> tuple[str, float, str | None]:
    """`skill.param=VALUE[unit]` -> (qualified name, number, unit text or None): a `--set`
    value (and each end of a `--range`). Not an argparse type: raises ValueError, which the
    command reports when it runs (the unit is checked against the task there)."""
    if "=" not in text:
        raise ValueError(f"--set {text!r}: expected SKILL.PARAM=VALUE")
    name, value = text.split("=", 1)
    m = _VALUE.match(value)
    if "." not in name or m is None:
        raise ValueError(
            f"--set {text!r}: expected SKILL.PARAM=VALUE, e.g. peg_insertion.force=-3N"
        )
    return name.strip(), float(m.group(1)), m.group(2) or None


#: Every type function, by the kind of value (what a fuzzer or another command reuses).
TYPES: dict[str, Callable[[str], Any]] = {
    "seed": seed,
    "evaluations": evaluations,
    "worlds": worlds,
    "count": count,
    "workers": workers,
    "episode": episode,
    "out_dir": out_dir,
    "run_dir": run_dir,
    "policy": policy,
    "ranks": ranks,
    "rate": rate,
    "optimizer_options": optimizer_options,
}
