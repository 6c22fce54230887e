"""The plug-in families (skilang/plugins.py): a separately installed package adds an optimiser,
a planner, a reward term and an object type's shape, which are listed (from metadata, nothing
imported) and used by the real command line; and the model's rules, shown on every family:
the conflict rule, the interface check at load, registration in code, listing without
importing."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path
from typing import cast

import pytest
from helpers import ROOT

from skilang import plugins
from skilang.kinematics import ToolPoint
from skilang.plugins import (
    FAMILIES,
    ConflictingPlugins,
    InvalidPlugin,
    PluginFamily,
    UnknownPlugin,
)
from skilang.schema import OPTIMIZERS, REWARD_TERMS, ArgSpec, TermSpec
from skilang.shapes import Cylinder, FixedVolume

# ---- a third-party package: myplug ------------------------------------------------------------

#: The entry points' module: light (skilang.schema only), as the checker imports it to read a
#: plug-in's schema; the back end itself is imported inside `create`.
MYPLUG_INIT = '''
"""myplug: a Sobol optimiser, a breadth-first planner and a reward term for skilang."""

from skilang.schema import ArgSpec, TermSpec, specified


class SobolBackend:
    """The optimiser `sobol`: a scrambled Sobol sequence over the learnable ranges."""

    spec = TermSpec(
        "sobol",
        "a scrambled Sobol sequence over the ranges, after the prior design",
        {"skip": ArgSpec("int", 0, minimum=0, maximum=1024, doc="points of it to skip")},
    )

    def create(self, run):
        from myplug.sobol import SobolOptimizer

        return SobolOptimizer(
            run.space, run.n_objectives, run.seed, run.initial_samples, int(run.options["skip"])
        )


SOBOL = SobolBackend()


@specified(TermSpec("tool_height", "the tool point's height (m) per step", {}))
def tool_height(view, args):
    from skilang.runtime.learning.rewards import TermValues

    z = view.result.trace.tool[:, 2]
    return TermValues(z, float(z[-1]) if len(z) else 0.0)
'''

MYPLUG_SOBOL = '''
"""The Sobol back end: the base class's prior design, then quasi-random points."""

import math

from scipy.stats import qmc
from skilang.runtime.learning.optimizers import Optimizer, Suggestion


class SobolOptimizer(Optimizer):
    name = "sobol"

    def __init__(self, space, n_objectives, seed, initial_samples, skip):
        super().__init__(space, n_objectives, seed, initial_samples)
        self._sobol = qmc.Sobol(len(space.parameters), scramble=True, seed=seed)
        if skip:
            self._sobol.fast_forward(skip)

    def _point(self, u):
        params = {}
        for p, x in zip(self.space.parameters, u):
            if p.type == "choice":
                params[p.name] = p.choices[min(int(x * len(p.choices)), len(p.choices) - 1)]
            elif p.type == "int":
                params[p.name] = min(int(p.low + math.floor(x * (p.high - p.low + 1))), p.high)
            else:
                params[p.name] = p.low + x * (p.high - p.low)
        return params

    def _ask(self, n):
        return [self._register(self._point(u)) for u in self._sobol.random(n)]
'''

MYPLUG_PLANNER = '''
"""The planner `bfs`: skilang's STRIPS compilation, pyperplan's grounding and breadth-first
search (shortest plans)."""

from dataclasses import dataclass

from pyperplan import grounding, search
from pyperplan.pddl.parser import Parser
from skilang.pddl import plan_from_actions
from skilang.planners import PlanningError
from skilang.planners.pyperplan_adapter import compile_for_pyperplan, quiet_logging


@dataclass(frozen=True)
class BreadthFirst:
    description = "pyperplan's breadth-first search (myplug)"
    search: str = "iterated"  # every search mode is this one search
    name: str = "bfs"

    def prepare(self):
        return None

    def solve(self, task, pddl=None, *, timeout_s=None, prepared=None, notes=None):
        strips = compile_for_pyperplan(task)
        parser = Parser(None)
        parser.domInput, parser.probInput = strips.pddl.domain, strips.pddl.problem
        domain = parser.parse_domain(read_from_file=False)
        with quiet_logging():
            grounded = grounding.ground(parser.parse_problem(domain, read_from_file=False))
            solution = search.breadth_first_search(grounded)
        if solution is None:
            raise PlanningError("E802", "bfs: no plan exists")
        actions = [(n, args) for n, *args in (op.name.strip("()").split() for op in solution)]
        return plan_from_actions(actions, task, strips.pddl, self.name)
'''

#: The shape of the package's object type `Crate`, declared as data (no builder: the checker
#: reads it without the runtime). A module of its own, as light as skilang.shapes.
MYPLUG_SHAPES = '''
"""myplug's object shapes (data only)."""

from skilang.shapes import Box

#: A crate of `size` (default 0.2 x 0.2 x 0.1 m), its pose the centre of its top face.
CRATE = Box("size", (0.2, 0.2, 0.1), "top")
'''

#: A task using the crate: its top face 50 mm above the floor, so its default 100 mm of height
#: reach 50 mm below it (the package's type is declared in the task).
CRATE_TASK = """use stdlib.manipulation
type Crate: Object {
    size: length[3] > 0
}
world {
    crate: Crate { pose (0.5, 0, 0.05) m }
    spot: Pose { relative_to crate, offset (0, 0, 0.1) m }
    arm: Arm { start home }
    home: Pose { joints (0, 0.785, 0, -1.571, 0, 0.785, 0) rad }
    at(arm, home)
    approach_of(spot, crate)
}
goal approach_of(spot, crate)
"""

MYPLUG_ENTRY_POINTS = """
[skilang.shapes]
Crate = myplug.shapes:CRATE

[skilang.optimizers]
sobol = myplug:SOBOL

[skilang.planners]
bfs = myplug.planner:BreadthFirst

[skilang.rewards]
tool_height = myplug:tool_height
"""


def _install(folder: Path, package: str, modules: dict[str, str], entry_points: str) -> Path:
    """A distribution installed in `folder`: its package and a `.dist-info` with METADATA and
    entry_points.txt (what pip writes; `folder` goes on the path)."""
    (folder / package).mkdir(parents=True)
    for name, text in modules.items():
        (folder / package / f"{name}.py").write_text(textwrap.dedent(text).lstrip())
    dist = folder / f"{package}-0.1.dist-info"  # pip's name for it
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {package}\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(textwrap.dedent(entry_points).lstrip())
    return folder


@pytest.fixture
def myplug(tmp_path: Path) -> Path:
    return _install(
        tmp_path / "site",
        "myplug",
        {
            "__init__": MYPLUG_INIT,
            "sobol": MYPLUG_SOBOL,
            "planner": MYPLUG_PLANNER,
            "shapes": MYPLUG_SHAPES,
        },
        MYPLUG_ENTRY_POINTS,
    )


def _env(*path: Path) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join(str(p) for p in path)}


def _skilang(site: Path, *args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    """The real command line (`python -m skilang`, as the console starts it) with `site` on
    the path."""
    return subprocess.run(
        [sys.executable, "-m", "skilang", *args],
        cwd=cwd,
        env=_env(site),
        capture_output=True,
        text=True,
        timeout=600,
    )


def _python(site: Path, code: str) -> str:
    r = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        cwd=ROOT,
        env=_env(site),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    return r.stdout


# ---- the installed package, end to end ---------------------------------------------------------


def test_a_package_s_plugins_are_listed_without_importing_it(myplug: Path) -> None:
    out = _python(
        myplug,
        """
        import json, sys
        from skilang.planners import PLANNERS
        from skilang.schema import OPTIMIZERS, REWARD_TERMS
        listed = {"planners": list(PLANNERS), "optimizers": list(OPTIMIZERS),
                  "rewards": list(REWARD_TERMS), "sobol" : "sobol" in OPTIMIZERS}
        loaded = ("myplug", "skilang.runtime")
        listed["imported"] = sorted(m for m in sys.modules if m.startswith(loaded))
        print(json.dumps(listed))
        """,
    )
    listed = json.loads(out)
    assert listed["planners"] == ["fast-downward", "bfs", "pyperplan"]  # the default first
    assert listed["optimizers"] == ["hypermapper", "optuna", "gp", "random", "sobol", "default"]
    assert listed["rewards"][-1] == "tool_height" and listed["sobol"]
    assert listed["imported"] == []
    r = _skilang(myplug, "compile", "--help")
    assert r.returncode == 0 and "bfs" in r.stdout
    r = _skilang(myplug, "learn", "--help")
    assert r.returncode == 0 and "sobol" in r.stdout


def test_checking_a_task_reads_a_plugin_s_schema_without_the_runtime(
    myplug: Path, tmp_path: Path
) -> None:
    """A learn block naming the plug-ins is checked against their schemas (their module is
    light), loading no runtime module."""
    text = (ROOT / "tasks" / "peg_in_hole.sk").read_text()
    block = "optimizer sobol { skip 4 }\n    objective lift maximize { tool_height }\n"
    good = tmp_path / "good.sk"
    good.write_text(text.replace("optimizer default { initial_samples 60 }\n", block))
    out = _python(
        myplug,
        f"""
        import sys
        from skilang.frontend import check_file
        result = check_file({str(good)!r})
        assert result.ok, [d.message for d in result.diagnostics]
        print(sorted(m for m in sys.modules if m.startswith(("skilang.runtime", "mujoco"))))
        """,
    )
    assert out.strip() == "[]"
    bad = tmp_path / "bad.sk"
    bad.write_text(good.read_text().replace("skip 4", "skip 4000"))
    r = _skilang(myplug, "check", str(bad))
    assert r.returncode == 1 and "error[E704]" in r.stderr and "skip" in r.stderr, r.stderr


def test_an_installed_shape_is_checked_without_a_builder_or_the_runtime(
    myplug: Path, tmp_path: Path
) -> None:
    """A package declares the shape of its object type `Crate` (an entry point of
    `skilang.shapes`, no builder): `skilang check` reads it, through the type hierarchy, and
    finds the crate reaching below the floor (E620) at its height; without the package the
    crate is no solid. Checking imports the package's shape module, no runtime module."""
    task = tmp_path / "crate.sk"
    task.write_text(CRATE_TASK)
    r = _skilang(myplug, "check", str(task))
    assert r.returncode == 1, r.stderr
    assert f"{task}:6:34: error[E620]: 'crate' reaches 50 mm below the floor" in r.stderr, r.stderr
    sub = tmp_path / "sub.sk"  # a subtype without a shape of its own uses its parent's
    sub.write_text(
        CRATE_TASK.replace("world {", "type Bin: Crate\nworld {").replace(
            "crate: Crate", "crate: Bin"
        )
    )
    r = _skilang(myplug, "check", str(sub))
    assert r.returncode == 1 and "error[E620]" in r.stderr, r.stderr
    out = _python(
        myplug,
        f"""
        import sys
        from skilang.frontend import check_file
        result = check_file({str(task)!r})
        print([d.code for d in result.diagnostics])
        loaded = ("skilang.runtime", "mujoco", "myplug")
        print(sorted(m for m in sys.modules if m.startswith(loaded)))
        """,
    )
    assert out.splitlines() == ["['E620']", "['myplug', 'myplug.shapes']"]
    r = subprocess.run(
        [sys.executable, "-m", "skilang", "check", str(task)],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr


@pytest.mark.slow
def test_an_installed_planner_plans_for_compile(myplug: Path, tmp_path: Path) -> None:
    r = _skilang(
        myplug, "compile", "tasks/gripper.sk", "--planner", "bfs", "--out", str(tmp_path / "out"),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    # breadth-first: a shortest plan, as long as the optimal search's
    from skilang.compiler import compile_file

    optimal = compile_file(
        str(ROOT / "tasks" / "gripper.sk"), planner="pyperplan", search="optimal"
    )
    assert optimal.plan is not None
    steps = len(optimal.plan.steps)
    assert r.stdout.startswith(f"gripper: {steps}-step plan (bfs, "), r.stdout
    assert len((tmp_path / "out" / "plan.txt").read_text().splitlines()) == steps
    r = _skilang(myplug, "compile", "tasks/gripper.sk", "--planner", "nope")
    assert r.returncode == 2 and "'bfs'" in r.stderr, r.stderr


@pytest.mark.slow
def test_an_installed_optimiser_and_reward_term_learn(myplug: Path, tmp_path: Path) -> None:
    """`skilang learn --optimizer sobol` on a task whose objective is the plug-in's reward term:
    three evaluations (one from the prior design, two from the Sobol sequence), one short world
    each."""
    text = (ROOT / "tasks" / "peg_in_hole.sk").read_text()
    task = tmp_path / "peg.sk"
    task.write_text(
        text.replace(
            "    objective force minimize {\n",
            "    objective lift maximize { tool_height }\n    objective force minimize {\n",
        )
    )
    run = tmp_path / "run"
    r = _skilang(
        myplug, "learn", str(task), "--optimizer", "sobol", "--options", "initial_samples=1,skip=2",
        "--evaluations", "3", "--worlds", "1", "--episode", "1", "--workers", "1", "--out",
        str(run), "--quiet",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    settings = json.loads((run / "run.json").read_text())
    assert settings["optimizer"] == "sobol" and settings["options"]["skip"] == 2
    with (run / "evaluations.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3
    heights = [float(row["lift"]) for row in rows]
    assert all(math.isfinite(h) and h > 0 for h in heights), heights  # the tool stays above 0
    # the Sobol points are the plug-in's: inside the ranges, all different
    forces = [float(row["peg_insertion.force"]) for row in rows]
    assert len(set(forces)) == 3


# ---- the model's rules, on every family ---------------------------------------------------------


@pytest.fixture
def site(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A folder on `sys.path` for distributions written by the test; the metadata is re-read
    before and after."""
    folder = tmp_path / "site"
    folder.mkdir()
    monkeypatch.syspath_prepend(str(folder))
    plugins.refresh()
    yield folder
    monkeypatch.undo()
    plugins.refresh()


def _distribution(site: Path, name: str, group: str, entries: dict[str, str]) -> None:
    # pip's folder name: the name's `-` as `_` (importlib.metadata reads the name up to the
    # first `-` of the folder's when it tells distributions apart)
    dist = site / f"{name.replace('-', '_')}-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    lines = "".join(f"{k} = {v}\n" for k, v in entries.items())
    (dist / "entry_points.txt").write_text(f"[{group}]\n{lines}")


def test_every_family_has_one_declaration_and_skilang_registers_its_own() -> None:
    import importlib.metadata

    assert set(FAMILIES) == {
        "skilang.skills", "skilang.objects", "skilang.shapes", "skilang.tools", "skilang.robots",
        "skilang.robot_volumes", "skilang.robot_reach", "skilang.tool_points",
        "skilang.optimizers", "skilang.planners", "skilang.rewards", "skilang.commands",
    }  # fmt: skip
    own = {ep.group for ep in importlib.metadata.distribution("skilang").entry_points}
    assert set(FAMILIES) <= own
    # the defaults are declared once, with their family, and are installed
    for family in FAMILIES.values():
        assert family.default is None or family.default in family.names(), family
    from skilang.planners import DEFAULT_PLANNER
    from skilang.runtime import plugins as runtime_plugins
    from skilang.runtime import tools
    from skilang.schema import DEFAULT_OPTIMIZER

    assert plugins.TOOL_PLUGINS.default == tools.DEFAULT_TOOL
    assert plugins.ROBOT_PLUGINS.default == runtime_plugins.DEFAULT_ROBOT
    assert plugins.OPTIMIZER_PLUGINS.default == DEFAULT_OPTIMIZER
    assert plugins.PLANNER_PLUGINS.default == DEFAULT_PLANNER


@pytest.mark.parametrize("group", sorted(FAMILIES))
def test_two_distributions_claiming_a_name_is_an_error_naming_both(site: Path, group: str) -> None:
    family = FAMILIES[group]
    for dist in ("zeta-plug", "alpha-plug"):
        _distribution(site, dist, group, {"clash": f"{dist.replace('-', '_')}:THING"})
    _distribution(site, "same-plug", group, {"twice": "same_plug:THING"})
    _distribution(site, "same-plug-too", group, {"twice": "same_plug:THING"})
    plugins.refresh()
    assert "clash" in family.names() and "clash" in family  # listed once, nothing imported
    assert family.registered()["clash"] == "alpha_plug:THING | zeta_plug:THING"
    with pytest.raises(ConflictingPlugins) as error:
        family.load("clash")
    message = str(error.value)
    # deterministic: sorted by distribution, whatever the order on the path
    assert "alpha-plug (alpha_plug:THING), zeta-plug (zeta_plug:THING)" in message
    assert group in message and isinstance(error.value, LookupError)
    assert [r.distribution for r in error.value.registrations] == ["alpha-plug", "zeta-plug"]
    # the same value twice is one plug-in: not a conflict (it fails as a missing module)
    assert len(family.registrations("twice")) == 1
    with pytest.raises(InvalidPlugin, match="cannot be imported: ModuleNotFoundError"):
        family.load("twice")
    # registering in code resolves a conflict, in this process, for the block
    chosen = _valid_plugin(group, "clash")
    with family.registered_as("clash", chosen):
        assert family.load("clash") is chosen
    with pytest.raises(ConflictingPlugins):
        family.load("clash")


def _valid_plugin(group: str, name: str) -> object:
    """An object that satisfies the interface of `group`'s family under `name`."""
    spec = TermSpec(name, "a test plug-in")

    class Thing:
        def __call__(self, *args: object) -> None: ...
        def geometry(self) -> None: ...
        def build(self) -> None: ...
        def create(self) -> None: ...
        def prepare(self) -> None: ...
        def solve(self) -> None: ...

    Thing.spec = spec  # type: ignore[attr-defined]
    if group == "skilang.skills":
        return Thing
    if group == "skilang.planners":
        return Thing  # a class: called with the options, it makes the adapter
    if group == "skilang.robots":
        from skilang.runtime.robot import IIWA14

        return IIWA14
    if group == "skilang.shapes":
        return Cylinder("radius", 0.01, "length", 0.1)
    if group == "skilang.robot_volumes":
        return (FixedVolume("base", 0.1, 0.0, 0.2),)
    if group == "skilang.tool_points":
        return ToolPoint(0.1)
    return Thing()


@pytest.mark.parametrize(
    ("group", "bad", "why"),
    [
        ("skilang.skills", "not_a_class", "is not a class"),
        ("skilang.objects", "not_a_class", "is not an object builder"),
        ("skilang.tools", "not_a_class", "is not a tool builder"),
        ("skilang.shapes", "not_a_class", "is not a skilang.shapes.Shape"),
        ("skilang.shapes", "flat_box", "its `default` is (0.1, 0.1), not a size"),
        ("skilang.robot_volumes", "not_a_class", "not a tuple of skilang.shapes.FixedVolume"),
        ("skilang.robot_volumes", "upside_down", "the z range of 'base' is [0.2, 0.1]"),
        ("skilang.robot_reach", "not_a_class", "is not callable"),
        ("skilang.robot_reach", "no_joints", "it has no joints"),
        ("skilang.tool_points", "not_a_class", "not a skilang.kinematics.ToolPoint"),
        ("skilang.tool_points", "negative_tool", "its lengths are negative"),
        ("skilang.optimizers", "no_spec", "its `spec` is None"),
        ("skilang.optimizers", "wrong_spec", "its `spec` is named 'other', not 'bad'"),
        ("skilang.planners", "no_solve", "it has no `prepare`, `solve`"),
        ("skilang.rewards", "no_spec", "its `spec` is None"),
        ("skilang.commands", "not_a_class", "is not callable"),
    ],
)
def test_a_plugin_that_is_not_what_its_family_needs_is_an_error_naming_it(
    site: Path, group: str, bad: str, why: str
) -> None:
    (site / "broken_plug.py").write_text(
        "from skilang.schema import TermSpec\n"
        "from skilang.shapes import Box, FixedVolume\n\n"
        "not_a_class = 42\n\n"
        "flat_box = Box('size', (0.1, 0.1), 'top')\n"
        "upside_down = (FixedVolume('base', 0.1, 0.2, 0.1),)\n\n"
        "from skilang.kinematics import SerialChain, ToolPoint\n"
        "no_joints = SerialChain('arm', (), (0.0, 0.0, 0.0), 0.0, ((),))\n"
        "negative_tool = ToolPoint(-0.1)\n\n"
        "def no_spec(*args):\n    pass\n\n"
        "def wrong_spec(*args):\n    pass\n\n"
        "wrong_spec.spec = TermSpec('other', '')\n"
        "wrong_spec.create = wrong_spec\n\n"
        "class no_solve:\n    pass\n"
    )
    _distribution(site, "broken-plug", group, {"bad": f"broken_plug:{bad}"})
    plugins.refresh()
    family = FAMILIES[group]
    with pytest.raises(InvalidPlugin) as error:
        family.load("bad")
    message = str(error.value)
    assert f"the entry point 'bad = broken_plug:{bad}' of the distribution 'broken-plug'" in message
    assert group in message and why in message, message
    assert isinstance(error.value, TypeError) and error.value.registration is not None
    # registering it in code is refused the same way, naming it
    with pytest.raises(InvalidPlugin, match="registered in code as 'bad'"):
        family.register("bad", getattr(__import__("broken_plug"), bad))
    assert "bad" in family.registered() and family.registered()["bad"] == f"broken_plug:{bad}"
    sys.modules.pop("broken_plug", None)


def test_a_robot_is_checked_against_the_runtime_s_type() -> None:
    from skilang.runtime import plugins as runtime_plugins
    from skilang.runtime.world import WorldError

    with pytest.raises(InvalidPlugin, match=r"is not a skilang\.runtime\.robot\.RobotDescription"):
        runtime_plugins.ROBOTS.register("toy", object())
    with (
        plugins.ROBOT_PLUGINS.registered_as("toy", object()),  # the family checks less
        pytest.raises(WorldError, match=r"registered in code as 'toy'.*RobotDescription"),
    ):
        runtime_plugins.robot("toy")
    with pytest.raises(WorldError, match="no robot named 'toy'"):
        runtime_plugins.robot("toy")


def test_names_come_from_metadata_without_importing(site: Path) -> None:
    (site / "lazy_plug.py").write_text("raise RuntimeError('imported')\n")
    for group in FAMILIES:
        _distribution(site, f"lazy-plug-{group.split('.')[1]}", group, {"lazy": "lazy_plug:X"})
    plugins.refresh()
    for family in FAMILIES.values():
        assert "lazy" in family.names() and "lazy" in family
        assert family.registered()["lazy"] == "lazy_plug:X"
    assert "lazy" in OPTIMIZERS and "lazy" in list(REWARD_TERMS)
    assert "lazy_plug" not in sys.modules
    with pytest.raises(InvalidPlugin, match="cannot be imported: RuntimeError: imported"):
        plugins.TOOL_PLUGINS.load("lazy")
    # the compiler's table of schemas reads a plug-in's only when it is looked up
    with pytest.raises(InvalidPlugin, match="lazy-plug-optimizers"):
        OPTIMIZERS["lazy"]


def test_unknown_names_say_what_is_installed() -> None:
    family = plugins.TOOL_PLUGINS
    with pytest.raises(UnknownPlugin) as error:
        family.load("hammer")
    assert str(error.value) == (
        "no tool named 'hammer' is installed (entry-point group 'skilang.tools': "
        "gripper, none, peg, pusher)"
    )
    assert isinstance(error.value, LookupError)


def test_registering_in_code_is_for_this_process_and_the_block() -> None:
    family: PluginFamily[type] = plugins.SKILL_PLUGINS

    class Mine:
        pass

    class Other:
        pass

    assert "mine" not in family
    with family.registered_as("mine", Mine):
        assert family.load("mine") is Mine and "mine" in family.names()
        assert family.registered()["mine"] == f"{__name__}:{Mine.__qualname__}"
        with family.registered_as("mine", Other):
            assert family.load("mine") is Other
        assert family.load("mine") is Mine  # the previous registration is back
    assert "mine" not in family
    # it takes precedence over an installed entry point of that name (rule 1)
    with family.registered_as("go_to_linear", Mine):
        assert family.load("go_to_linear") is Mine
    assert family.load("go_to_linear").__name__ == "GoToLinear"


def test_an_optimiser_registered_in_code_is_checked_and_made(tmp_path: Path) -> None:
    """The optimiser family end to end in this process: its schema joins the compiler's table,
    its options are checked against it, `make_optimizer` makes it (and refuses a back end that
    makes no Optimizer)."""
    from skilang.compiler import compile_file
    from skilang.runtime.learning.optimizers import (
        BACKENDS,
        Backend,
        OptimizerError,
        check_options,
        make_optimizer,
    )
    from skilang.runtime.learning.optimizers.random_search import RandomOptimizer
    from skilang.runtime.learning.space import SearchSpace

    spec = TermSpec("mine", "random search under another name", {"n": ArgSpec("int", 1, minimum=1)})
    made = Backend(spec, lambda run: RandomOptimizer(run.space, run.n_objectives, run.seed, 2))
    compiled = compile_file(str(ROOT / "tasks" / "peg_in_hole.sk"))
    assert compiled.scenario is not None
    space = SearchSpace(compiled.scenario.parameters)
    with plugins.OPTIMIZER_PLUGINS.registered_as("mine", made):
        assert "mine" in BACKENDS and OPTIMIZERS["mine"] is spec
        assert check_options("mine", {"n": 3}) == {"initial_samples": 10, "n": 3}
        with pytest.raises(OptimizerError, match="mine option 'n': must be >= 1, got 0"):
            check_options("mine", {"n": 0})
        opt = make_optimizer("mine", {}, space, 2, 0, budget=4, workers=1)
        assert isinstance(opt, RandomOptimizer) and opt.name == "mine"
        assert len(opt.ask(3)) == 3
    assert "mine" not in BACKENDS
    with pytest.raises(OptimizerError, match="unknown optimizer 'mine'"):
        make_optimizer("mine", {}, space, 2, 0, budget=4, workers=1)
    nothing = Backend(TermSpec("none", ""), lambda run: None)
    with (
        plugins.OPTIMIZER_PLUGINS.registered_as("none", nothing),
        pytest.raises(OptimizerError, match="made None, not a"),
    ):
        make_optimizer("none", {}, space, 2, 0, budget=4, workers=1)


def test_a_reward_term_registered_in_code_is_computed() -> None:
    import numpy as np

    from skilang.model import RewardTerm
    from skilang.runtime.learning.rewards import EpisodeView, RewardError, TermValues, compute
    from skilang.schema import specified

    @specified(TermSpec("constant", "a constant per step", {"value": ArgSpec("scalar", 1.0)}))
    def constant(view: EpisodeView, args: dict[str, float | str]) -> TermValues:
        return TermValues(np.full(3, float(args["value"])), float(args["value"]))

    view = cast(EpisodeView, None)  # the term reads nothing of the episode

    with plugins.REWARD_PLUGINS.registered_as("constant", constant):
        assert REWARD_TERMS["constant"].args["value"].default == 1.0
        values = compute(view, RewardTerm(name="constant", args={"value": 2.0}))
        assert values.tail == 2.0 and values.steps.sum() == 6.0
    with pytest.raises(RewardError, match="unknown reward term 'constant'"):
        compute(view, RewardTerm(name="constant"))


@pytest.mark.slow
def test_a_broken_installed_optimiser_is_an_error_not_a_traceback(tmp_path: Path) -> None:
    """An installed back end that cannot be imported: `learn` names it and stops; the other
    back ends' options still parse, and `check` reports it at the task's optimiser line."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "broken_opt.py").write_text("raise ImportError('a missing dependency')\n")
    _distribution(site, "broken-opt", "skilang.optimizers", {"broken": "broken_opt:BACKEND"})
    task = tmp_path / "peg.sk"
    text = (ROOT / "tasks" / "peg_in_hole.sk").read_text()
    task.write_text(text)
    r = _skilang(site, "learn", str(task), "--optimizer", "broken", "--evaluations", "1")
    assert r.returncode != 0 and "Traceback" not in r.stderr, r.stderr
    assert "broken" in r.stderr and "cannot be imported" in r.stderr, r.stderr
    assert not list(tmp_path.glob("runs")), "nothing is written for a back end that cannot load"
    r = _skilang(site, "learn", str(task), "--options", "initial_samples=2", "--help")
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    broken_block = text.replace("learn {", "learn {\n    optimizer broken", 1)
    task.write_text(broken_block)
    r = _skilang(site, "check", str(task))
    assert "Traceback" not in r.stderr and "error[E313]" in r.stdout + r.stderr, r.stdout
