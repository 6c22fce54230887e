"""`require success >= 90 %` in the learn block: syntax, layout, the checked value (a fraction
in the task model and the scenario) and the located errors E720-E723."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import ROOT
from hypothesis import given, settings
from hypothesis import strategies as st

from skilang import ast
from skilang.compiler import compile_file, write_outputs
from skilang.diagnostics import render_text
from skilang.formatter import format_text, significant_tokens
from skilang.frontend import CheckResult, check_file
from skilang.parser import parse

TASK = """use stdlib.manipulation
world {
    arm: Arm { start home }
    home: Pose { joints (0, 0.785, 0, -1.571, 0, 0.785, 0) rad }
    peg: Peg { radius 5 mm }
    box: HoleBox { pose (0.55, 0.0, 0.30) m, hole_radius 7.5 mm }
    above_box: Pose { relative_to box, offset (0, 0, 0.10) m }
    at(arm, home)
    holding(arm, peg)
    approach_of(above_box, box)
}
goal inserted(peg, box)
learn {
    evaluations 10
%s
    objective insertion maximize { task_completion }
}
"""


def _check(lines: str, tmp_path: Path) -> CheckResult:
    path = tmp_path / "task.sk"
    return check_file(str(path), TASK % lines)


def _required(lines: str, tmp_path: Path) -> float | None:
    result = _check(lines, tmp_path)
    assert result.ok, [(d.code, d.message) for d in result.diagnostics]
    assert result.task is not None and result.task.learning is not None
    return result.task.learning.require_success


def _errors(lines: str, tmp_path: Path) -> list[tuple[str, int, int, str]]:
    """(code, line, column, message) of every error, lines counted in the learn block's text
    (`lines`' first line is 1)."""
    result = _check(lines, tmp_path)
    first = TASK.split("\n").index("%s") + 1
    return [
        (d.code, d.line - first + 1, d.column, d.message)
        for d in result.diagnostics
        if d.severity == "error"
    ]


# ---- syntax and layout ----------------------------------------------------------------------


def test_the_parser_keeps_quantity_operator_value_and_percent() -> None:
    module, diags = parse("learn {\n    require success >= 90 %\n}\n", "t.sk")
    assert not diags and module is not None
    (req,) = module.learn[0].requirements
    assert (req.quantity.text, req.op, req.value.value, req.percent) == ("success", ">=", 90, True)
    assert (req.span.line, req.span.column, req.span.end_column) == (2, 5, 27)
    assert (req.op_span.column, req.op_span.end_column) == (21, 22)
    # the parser's own construction builds exactly what validation would
    assert ast.Requirement.model_validate(req.model_dump()) == req
    module, _ = parse("learn { require success >= 0.9 }", "t.sk")
    assert module is not None and not module.learn[0].requirements[0].percent


def test_require_is_a_keyword_only_inside_the_learn_block() -> None:
    module, diags = parse("world { require: Pose { joints (0) rad } }\n", "t.sk")
    assert not diags and module is not None
    assert module.worlds[0].objects[0].name.text == "require"


def test_formatting_spaces_the_percent_and_is_idempotent() -> None:
    text = "learn {\n  require   success>=90%\n        require success >=0.9\n}\n"
    once = format_text(text)
    assert once == "learn {\n    require success >= 90 %\n    require success >= 0.9\n}\n"
    assert format_text(once) == once
    assert significant_tokens(once) == significant_tokens(text)


def test_the_formatted_task_checks_to_the_same_model(tmp_path: Path) -> None:
    messy = TASK % "   require success>=  95%"
    path = tmp_path / "task.sk"
    before = check_file(str(path), messy)
    after = check_file(str(path), format_text(messy))
    assert before.ok and after.ok and before.task is not None and after.task is not None
    assert before.task.learning == after.task.learning
    assert after.task.learning is not None and after.task.learning.require_success == 0.95


# ---- the checked value ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("line", "fraction"),
    [
        ("require success >= 90 %", 0.9),
        ("require success >= 90%", 0.9),
        ("require success >= 0.9", 0.9),
        ("require success >= 100 %", 1.0),
        ("require success >= 1", 1.0),
        ("require success >= 0.5 %", 0.005),
        ("", None),
    ],
)
def test_the_model_holds_the_fraction(line: str, fraction: float | None, tmp_path: Path) -> None:
    assert _required(f"    {line}", tmp_path) == fraction


@settings(max_examples=15, deadline=None)
@given(st.integers(min_value=-50, max_value=250))
def test_a_percentage_is_accepted_exactly_in_0_to_100(percent: int) -> None:
    text = TASK % f"    require success >= {percent} %"
    result = check_file("/nonexistent/task.sk", text)
    codes = [d.code for d in result.diagnostics if d.severity == "error"]
    if 0 < percent <= 100:
        assert codes == [] and result.task is not None and result.task.learning is not None
        assert result.task.learning.require_success == percent / 100
    else:
        assert codes == ["E721"]


def test_the_scenario_carries_the_requirement(tmp_path: Path) -> None:
    for line, expected in (("    require success >= 80 %", 0.8), ("", None)):
        result = compile_file(str(tmp_path / "task.sk"), text=TASK % line)
        assert result.scenario is not None, [d.message for d in result.diagnostics]
        out = tmp_path / ("with" if expected else "without")
        write_outputs(result, out)
        data = json.loads((out / "scenario.json").read_text())
        assert data["require_success"] == expected
        assert data["task"]["learning"]["require_success"] == expected


def test_the_paper_tasks_require_ninety_percent() -> None:
    for name in ("peg_in_hole.sk", "push.sk"):
        result = compile_file(str(ROOT / "tasks" / name))
        assert result.scenario is not None and result.scenario.require_success == 0.9


# ---- errors ---------------------------------------------------------------------------------


def test_an_unknown_quantity_is_e720_at_its_name(tmp_path: Path) -> None:
    ((code, line, column, message),) = _errors("    require speed >= 90 %", tmp_path)
    assert (code, line, column) == ("E720", 1, 13) and "'speed'" in message


@pytest.mark.parametrize(
    ("value", "shown"),
    [("120 %", "120 %"), ("0 %", "0 %"), ("-5 %", "-5 %"), ("0", "0"), ("1.5", "1.5")],
)
def test_a_rate_outside_its_range_is_e721_at_the_value(
    value: str, shown: str, tmp_path: Path
) -> None:
    ((code, line, column, message),) = _errors(f"    require success >= {value}", tmp_path)
    assert (code, line, column) == ("E721", 1, 24)
    assert message.endswith(f"got {shown}")


def test_a_bare_percentage_is_e721_with_a_hint(tmp_path: Path) -> None:
    result = _check("    require success >= 90", tmp_path)
    (d,) = [d for d in result.diagnostics if d.severity == "error"]
    assert d.code == "E721" and d.notes == ["a percentage is written with `%`: `90 %`"]
    assert "note: a percentage is written with `%`" in render_text(d, result.sources)


def test_a_rate_with_a_unit_is_e721_at_the_unit(tmp_path: Path) -> None:
    ((code, line, column, message),) = _errors("    require success >= 0.9 m", tmp_path)
    assert (code, line, column) == ("E721", 1, 28) and "'m'" in message


def test_a_second_requirement_is_e722_naming_the_first(tmp_path: Path) -> None:
    result = _check("    require success >= 90 %\n    require success >= 0.5", tmp_path)
    (d,) = [d for d in result.diagnostics if d.severity == "error"]
    first = TASK.split("\n").index("%s") + 1
    assert (d.code, d.line, d.column) == ("E722", first + 1, 5)
    assert d.notes == [f"first required at {tmp_path / 'task.sk'}:{first}"]
    # across two learn blocks too, and the first one is the one the model holds
    two = TASK.replace("goal", "learn {\n    require success >= 0.5\n}\ngoal", 1)
    result = check_file(str(tmp_path / "task.sk"), two % "    require success >= 0.7")
    assert [d.code for d in result.diagnostics if d.severity == "error"] == ["E722"]


@pytest.mark.parametrize("op", [">", "<", "<=", "==", "!="])
def test_an_operator_other_than_at_least_is_e723_at_the_operator(op: str, tmp_path: Path) -> None:
    ((code, line, column, message),) = _errors(f"    require success {op} 90 %", tmp_path)
    assert (code, line, column) == ("E723", 1, 21) and f"`{op}`" in message


def test_every_error_of_one_line_is_reported(tmp_path: Path) -> None:
    found = _errors("    require speed < 200", tmp_path)
    assert [(c, col) for c, _, col, _ in found] == [("E720", 13), ("E723", 19), ("E721", 21)]


def test_a_requirement_without_a_value_is_a_syntax_error(tmp_path: Path) -> None:
    found = _errors("    require success >=", tmp_path)
    assert [c for c, *_ in found] == ["E001"]


# ---- the language server ------------------------------------------------------------------


def test_completion_in_the_learn_block_offers_require_and_success(tmp_path: Path) -> None:
    from skilang.lsp import Document, completions
    from skilang.lsp.documents import _index

    text = TASK % "    "
    path = str(tmp_path / "task.sk")
    result = check_file(path, text)
    doc = Document(path, text, result, _index(result))
    line = TASK.split("\n").index("%s")
    labels = {c.label for c in completions(doc, line, 4)}
    assert {"require", "success", "evaluations"} <= labels


def test_the_editor_grammar_colours_a_requirement() -> None:
    from test_vscode_grammar import EXT, scopes
    from textmate_grammar.parsers.base import LanguageParser

    grammar = json.loads((EXT / "syntaxes" / "skilang.tmLanguage.json").read_text())
    s = scopes(LanguageParser(grammar), "learn {\n    require success >= 90 %\n}\n")
    assert "keyword.control.skilang" in s[(1, "require")]
    assert "keyword.operator.comparison.skilang" in s[(1, ">=")]
    assert "constant.numeric.skilang" in s[(1, "90")]
    assert "keyword.other.unit.percent.skilang" in s[(1, "%")]
