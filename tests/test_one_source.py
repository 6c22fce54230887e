"""One source per family of names and defaults: each test pins a copy that cannot be derived
(a file shipped to another program) to its source, or shows that the users read the source."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import ROOT

from skilang.compiler import compile_file
from skilang.model import LearnSpec, TaskModel
from skilang.parser import _parser, keywords
from skilang.schema import LEARN_SETTINGS
from skilang.units import ATOMS

_FIELD = {"episode": "episode_s"}


def test_the_grammar_s_units_are_the_unit_table() -> None:
    (unit,) = [t for t in _parser().terminals if t.name == "UNIT"]
    groups = re.findall(r"\(\?:((?:[A-Za-z]+\|)+[A-Za-z]+)\)", str(unit.pattern.value))
    assert len(groups) == 2 and all(set(g.split("|")) == set(ATOMS) for g in groups)


def test_the_editor_grammar_s_units_are_the_unit_table() -> None:
    """The VS Code grammar is a file another program reads: it repeats the atoms, pinned here."""
    text = (ROOT / "editors/vscode/syntaxes/skilang.tmLanguage.json").read_text(encoding="utf-8")
    json.loads(text)
    alternations = {
        frozenset(m.split("|"))
        for m in re.findall(r"\(\?:((?:[A-Za-z]+\|)+[A-Za-z]+)\)", text)
        if set(m.split("|")) & {"mm", "rad"}
    }
    assert alternations == {frozenset(ATOMS)}


def test_learn_settings_default_to_the_task_model_s_defaults() -> None:
    defaults = LearnSpec()
    for name, spec in LEARN_SETTINGS.items():
        assert spec.default == getattr(defaults, _FIELD.get(name, name)), name
    bare = TaskModel(name="t", file="t.sk")
    assert bare.learning is None and bare.learn_settings == defaults


def _own_entry_points(group: str) -> dict[str, str]:
    """skilang's own entry points of `group` (pyproject.toml): name -> value."""
    import importlib.metadata

    dist = importlib.metadata.distribution("skilang")
    return {ep.name: ep.value for ep in dist.entry_points if ep.group == group}


def test_the_optimiser_back_ends_are_the_schema_s_optimisers(tmp_path: Path) -> None:
    """skilang's back ends are its entry points of `skilang.optimizers`, each carrying the
    schema's declaration of its options (the one source the checker reads too)."""
    from skilang.runtime.learning.optimizers import BACKENDS, FAMILY, make_optimizer, resolve
    from skilang.runtime.learning.space import SearchSpace
    from skilang.schema import BUILTIN_OPTIMIZERS, DEFAULT_OPTIMIZER, OPTIMIZERS

    assert set(_own_entry_points(FAMILY.group)) == set(BUILTIN_OPTIMIZERS)
    assert set(BACKENDS) | {"default"} == set(OPTIMIZERS) == set(BUILTIN_OPTIMIZERS) | {"default"}
    assert resolve("default") == DEFAULT_OPTIMIZER in BACKENDS
    compiled = compile_file(str(ROOT / "tasks" / "peg_in_hole.sk"))
    assert compiled.scenario is not None
    space = SearchSpace(compiled.scenario.parameters)
    for name in BACKENDS:
        assert FAMILY.load(name).spec is BUILTIN_OPTIMIZERS[name] is OPTIMIZERS[name]
        opt = make_optimizer(name, {}, space, 2, 0, budget=4, workers=1, workdir=tmp_path / name)
        assert opt.name == name
        opt.close()


def test_the_reward_terms_are_the_schema_s_reward_terms() -> None:
    """skilang's reward terms are its entry points of `skilang.rewards`, each function
    carrying the schema's declaration of its arguments."""
    from skilang.runtime.learning.rewards import TERMS
    from skilang.schema import BUILTIN_REWARD_TERMS, REWARD_TERMS

    assert set(_own_entry_points(TERMS.group)) == set(BUILTIN_REWARD_TERMS) == set(REWARD_TERMS)
    for name, spec in BUILTIN_REWARD_TERMS.items():
        assert TERMS.load(name).spec is spec is REWARD_TERMS[name]


def test_the_planner_names_are_one_list() -> None:
    from skilang.cli import _parser
    from skilang.planners import DEFAULT_PLANNER, FAMILY, PLANNERS, get_planner

    assert set(_own_entry_points(FAMILY.group)) == set(PLANNERS)
    compile_parser = _parser(plugins=False)._subparsers._group_actions[0].choices["compile"]
    (planner,) = [a for a in compile_parser._actions if a.dest == "planner"]
    assert tuple(planner.choices) == PLANNERS and planner.default == DEFAULT_PLANNER
    assert PLANNERS[0] == DEFAULT_PLANNER == FAMILY.default
    assert [get_planner(name).name for name in PLANNERS] == list(PLANNERS)


def test_the_editor_grammar_s_keywords_are_the_parser_s() -> None:
    """The VS Code grammar repeats the keywords (`require`, ...): the same set as the parser's."""
    text = (ROOT / "editors/vscode/syntaxes/skilang.tmLanguage.json").read_text(encoding="utf-8")
    grammar = json.loads(text)
    (pattern,) = grammar["repository"]["keywords"]["patterns"]
    listed = re.fullmatch(r"\\b\(\?:([a-z_|]+)\)\\b", pattern["match"])
    assert listed is not None
    assert sorted(listed.group(1).split("|")) == keywords()


def _built_bounds(builder: Any, world: Any, name: str) -> tuple[np.ndarray, np.ndarray]:
    """The axis-aligned bounds (m, the object's frame) of every geom the builder adds for
    object `name`, from the compiled MuJoCo model."""
    import mujoco

    spec = mujoco.MjSpec()
    builder.build(spec.worldbody.add_body(), world, name, builder.geometry(world, name))
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    corners = []
    for i in range(model.ngeom):
        kind, size = int(model.geom_type[i]), model.geom_size[i]
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
            half = size
        else:
            assert kind == mujoco.mjtGeom.mjGEOM_CYLINDER, kind
            half = np.array([size[0], size[0], size[1]])
        rot = data.geom_xmat[i].reshape(3, 3)
        for sign in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3):
            corners.append(data.geom_xpos[i] + rot @ (sign * half))
    points = np.array(corners)
    return points.min(axis=0), points.max(axis=0)


def test_each_builder_s_defaults_are_its_declared_shape_s() -> None:
    """The declared shapes (skilang.shapes, the data the checker reads) are the one source of
    the object builders' defaults: skilang's builders and shapes name the same types, each
    builder's module holds the declared shape object itself (no copy), and an object given no
    values is built with the shape's defaults: its extent where its pose is, a hole through
    the whole height, a tray's slots (radius, depth, the face they lie on)."""
    import mujoco

    from skilang.plugins import OBJECT_PLUGINS, SHAPE_PLUGINS
    from skilang.runtime.objects import tray
    from skilang.runtime.world import WorldInstance, WorldObjectState
    from skilang.shapes import Box

    assert set(_own_entry_points(OBJECT_PLUGINS.group)) == set(
        _own_entry_points(SHAPE_PLUGINS.group)
    )
    for name in _own_entry_points(OBJECT_PLUGINS.group):
        builder, shape = OBJECT_PLUGINS.load(name), SHAPE_PLUGINS.load(name)
        module = sys.modules[type(builder).__module__]
        assert any(v is shape for v in vars(module).values()), name
        props: dict[str, object] = {}
        if isinstance(shape, Box) and shape.hole is not None:
            props[shape.hole.radius] = 0.006  # no default: a task gives it
        world = WorldInstance(0, 0, {"o": WorldObjectState("o", name, props)}, {}, {})
        low, high = _built_bounds(builder, world, "o")
        if isinstance(shape, Box):
            sx, sy, sz = shape.default
            z0 = -sz if shape.origin == "top" else 0.0
            expected = ((-sx / 2, -sy / 2, z0), (sx / 2, sy / 2, z0 + sz))
        else:
            r, length = shape.radius_default, shape.length_default
            expected = ((-r, -r, 0.0), (r, r, length))
        assert np.allclose(low, expected[0]) and np.allclose(high, expected[1]), name
        if isinstance(shape, Box) and shape.hole is not None:
            assert builder.geometry(world, "o").extra["hole_depth"] == shape.default[2]
    # the tray's slots: the locations on its face (within `on_face`), collars of the defaults
    slots = SHAPE_PLUGINS.load("Tray")
    assert isinstance(slots, Box) and slots.slots is not None
    face = slots.slots.on_face
    objects = {"o": WorldObjectState("o", "Tray", {})}
    for slot, z in (("s", 0.0), ("t", 0.9 * face), ("u", 1.1 * face)):
        offset = np.array([0.0, 0.0, z])
        objects[slot] = WorldObjectState(slot, "Pose", {"relative_to": "o", "offset": offset})
    world = WorldInstance(0, 0, objects, {}, {})
    assert tray.slots(world, "o") == ["s", "t"]
    spec = mujoco.MjSpec()
    builder = OBJECT_PLUGINS.load("Tray")
    builder.build(spec.worldbody.add_body(), world, "o", builder.geometry(world, "o"))
    model = spec.compile()
    collar = [i for i in range(model.ngeom) if model.geom(i).name.startswith("obj:o/s/collar")]
    assert collar
    inner = min(np.hypot(*model.geom_pos[i][:2]) - model.geom_size[i][0] for i in collar)
    assert inner == pytest.approx(slots.slots.radius_default)
    assert {round(2 * model.geom_size[i][2], 12) for i in collar} == {slots.slots.depth_default}
