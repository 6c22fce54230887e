"""One source per family of names and defaults: each test pins a copy that cannot be derived
(a file shipped to another program) to its source, or shows that the users read the source."""

from __future__ import annotations

import json
import re
from pathlib import Path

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
