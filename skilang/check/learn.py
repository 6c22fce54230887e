"""Checks the learn block (settings, optimiser, objectives, requirements, fix/free) and applies
fix/free to the skills' parameters."""

from __future__ import annotations

from typing import Literal

from skilang import ast
from skilang.check.declarations import range_dimension
from skilang.check.quantities import Ctx, to_si
from skilang.check.scope import Scope
from skilang.measures import MEASURES, Measure
from skilang.model import (
    LearnSpec,
    Limit,
    Objective,
    OptimizerSpec,
    RewardTerm,
    SkillDef,
    SkillParameter,
)
from skilang.plugins import PluginError
from skilang.schema import LEARN_SETTINGS, OPTIMIZERS, REWARD_TERMS, WEIGHT, ArgSpec
from skilang.units import DIMENSIONLESS, NAMED_DIMS, si_dim, si_unit


def arg_value(
    scope: Scope, ctx: Ctx, spec: ArgSpec, value: ast.Value, what: str, code: str
) -> float | str | None:
    """Converts one schema-typed argument (reward arguments, optimiser options, settings)."""
    if spec.kind in ("enum", "object"):
        if not isinstance(value, ast.NameValue):
            scope.bag.error(code, f"{what} takes a name", ctx.file, value.span)
            return None
        name = value.name.text
        if spec.kind == "enum" and name not in spec.choices:
            scope.bag.error(
                code,
                f"{what} is one of {', '.join(spec.choices)}; got '{name}'",
                ctx.file,
                value.span,
            )
            return None
        if spec.kind == "object" and name not in scope.objects:
            scope.bag.error("E204", f"unknown object '{name}' in {what}", ctx.file, value.span)
            return None
        return name
    if spec.choices and isinstance(value, ast.NameValue) and value.name.text in spec.choices:
        return value.name.text  # a number's named alternative (`race off`)
    if not isinstance(value, ast.Number):
        words = "".join(f" or {c}" for c in spec.choices)
        scope.bag.error(code, f"{what} takes a number{words}", ctx.file, value.span)
        return None
    if spec.kind == "int":
        if value.unit is not None or not value.value.is_integer():
            scope.bag.error(
                code, f"{what} takes a whole number without a unit", ctx.file, value.span
            )
            return None
        v: float | None = value.value
    else:
        v = to_si(ctx, value, NAMED_DIMS[spec.kind], what, bare_ok=True)
    if v is None:
        return None
    if not spec.bounds.contains(v):
        unit = "" if spec.kind == "int" else si_unit(NAMED_DIMS[spec.kind])
        scope.bag.error(
            code,
            f"{what} must be {spec.bounds.text(unit)}, got {value.text}"
            + (f" {value.unit}" if value.unit else ""),
            ctx.file,
            value.span,
        )
        return None
    return int(v) if spec.kind == "int" else v


def _kv_args(
    scope: Scope,
    ctx: Ctx,
    schema: dict[str, ArgSpec],
    kvs: list[ast.KeyValue],
    owner: str,
    code: str,
) -> dict[str, float | str]:
    out: dict[str, float | str] = {}
    for kv in kvs:
        key = kv.key.text
        spec = schema.get(key)
        if spec is None:
            known = ", ".join(schema) or "none"
            scope.bag.error(
                code,
                f"{owner} has no argument '{key}'",
                ctx.file,
                kv.key.span,
                f"arguments: {known}",
            )
            continue
        if key in out:
            scope.bag.error(
                "E201", f"argument '{key}' of {owner} is given twice", ctx.file, kv.key.span
            )
            continue
        v = arg_value(scope, ctx, spec, kv.value, f"argument '{key}' of {owner}", code)
        if v is not None:
            out[key] = v
    return dict(sorted(out.items()))


def check_learn(
    scope: Scope, blocks: list[tuple[ast.LearnBlock, str]], skills: list[SkillDef]
) -> tuple[LearnSpec | None, list[SkillDef]]:
    if not blocks:
        return None, skills
    settings: dict[str, float | str] = {}
    optimizer = OptimizerSpec(name="default")
    optimizer_seen = False
    objectives: list[Objective] = []
    # quantity -> where it is required and the fraction (None: the line was wrong)
    required: dict[str, tuple[str, ast.Requirement, float | Limit | None]] = {}
    for block, file in blocks:
        ctx = scope.ctx(file)
        for s in block.settings:
            spec = LEARN_SETTINGS.get(s.key.text)
            if spec is None:
                scope.bag.error(
                    "E705",
                    f"unknown learn setting '{s.key.text}'",
                    file,
                    s.key.span,
                    f"settings: {', '.join(LEARN_SETTINGS)}, optimizer, objective, fix, free, "
                    "require",
                )
                continue
            if s.key.text in settings:
                scope.bag.error(
                    "E201", f"learn setting '{s.key.text}' is given twice", file, s.key.span
                )
                continue
            v = arg_value(scope, ctx, spec, s.value, f"learn setting '{s.key.text}'", "E705")
            if v is not None:
                settings[s.key.text] = v
        for o in block.optimizers:
            if optimizer_seen:
                scope.bag.error("E201", "the optimiser is declared twice", file, o.span)
                continue
            optimizer_seen = True
            try:
                schema = OPTIMIZERS.get(o.name.text)
            except PluginError as exc:
                _broken_plugin(scope, file, o.name, "optimiser", exc)
                continue
            if schema is None:
                scope.bag.error(
                    "E703",
                    f"unknown optimiser '{o.name.text}'",
                    file,
                    o.name.span,
                    f"optimisers: {', '.join(OPTIMIZERS)}",
                )
                continue
            options = _kv_args(
                scope, ctx, schema.args, o.options, f"optimiser '{o.name.text}'", "E704"
            )
            optimizer = OptimizerSpec(name=o.name.text, options=options)
        for obj in block.objectives:
            if any(x.name == obj.name.text for x in objectives):
                scope.bag.error(
                    "E201", f"objective '{obj.name.text}' is declared twice", file, obj.name.span
                )
                continue
            objective = _objective(scope, ctx, obj)
            if objective is not None:
                objectives.append(objective)
        for r in block.requirements:
            first = required.get(r.quantity.text)
            if first is not None:
                scope.bag.error(
                    "E722",
                    f"'{r.quantity.text}' is already required",
                    file,
                    r.span,
                    f"first required at {first[0]}:{first[1].span.line}",
                )
                continue
            required[r.quantity.text] = (file, r, _requirement(scope, file, r))
    if not objectives:
        block, file = blocks[0]
        scope.bag.warning(
            "W104", "the learn block declares no objective: nothing to optimise", file, block.span
        )
    skills = _apply_fix_free(scope, blocks, skills)
    limits = [v[2] for v in required.values() if isinstance(v[2], Limit)]
    if limits and "success" not in required:
        file, r, _ = next(v for v in required.values() if isinstance(v[2], Limit))
        scope.bag.warning(
            "W107",
            "an episode over a limit fails, but without a success requirement the learner is "
            "not kept to it",
            file,
            r.span,
            "add `require success >= 90 %` (or the rate you need) to the learn block",
        )
    defaults = LearnSpec()
    learning = LearnSpec(
        evaluations=int(settings.get("evaluations", defaults.evaluations)),
        worlds=int(settings.get("worlds", defaults.worlds)),
        episode_s=float(settings.get("episode", defaults.episode_s)),
        seed=int(settings.get("seed", defaults.seed)),
        race=_race(scope, blocks, settings, "success" in required),
        episodes=int(settings["episodes"]) if "episodes" in settings else None,
        optimizer=optimizer,
        objectives=objectives,
        require_success=_rate(required.get("success")),
        limits=limits,
    )
    return learning, skills


def _race(
    scope: Scope,
    blocks: list[tuple[ast.LearnBlock, str]],
    settings: dict[str, float | str],
    required: bool,
) -> int | Literal["off"] | None:
    """`race N`: up to N worlds per evaluation, more than `worlds`, deciding a success
    requirement (E725 otherwise); `race off`, or None when unset (skilang.model.raced_over
    resolves it)."""
    if settings.get("race", "off") == "off":
        return settings.get("race")  # type: ignore[return-value]
    race = int(settings["race"])
    worlds = int(settings.get("worlds", LearnSpec().worlds))
    file, where = next(
        (f, s.value.span) for b, f in blocks for s in b.settings if s.key.text == "race"
    )
    if not required:
        scope.bag.error(
            "E725",
            "`race` decides a success requirement, and the learn block has none",
            file,
            where,
            "add `require success >= 90 %` (or the rate you need), or remove `race`",
        )
        return None
    if race <= worlds:
        scope.bag.error(
            "E725",
            f"`race {race}` must be above `worlds` ({worlds}): a race starts with one world "
            "and adds `worlds` at a time up to its N",
            file,
            where,
        )
        return None
    return race


def _rate(entry: tuple[str, ast.Requirement, float | Limit | None] | None) -> float | None:
    return entry[2] if entry is not None and isinstance(entry[2], float) else None


#: The rate `require` can bound from below; the per-episode measures it can limit from above
#: are skilang.measures.MEASURES.
RATES = ("success",)
#: Every quantity a `require` line can name (completion, messages).
REQUIRABLE = (*RATES, *MEASURES)


def _unknown_quantity(scope: Scope, file: str, r: ast.Requirement) -> None:
    scope.bag.error(
        "E720",
        f"unknown quantity '{r.quantity.text}' in a requirement",
        file,
        r.quantity.span,
        f"rates (`>=`): {', '.join(RATES)}; per-episode limits (`<=`): "
        + ", ".join(f"{m.name} ({m.dimension}, e.g. {m.unit})" for m in MEASURES.values()),
    )


def _either_kind(scope: Scope, file: str, r: ast.Requirement) -> None:
    """The rest of a line whose quantity is unknown, checked against what either kind of
    requirement takes (every error of the line is reported): `>=` or `<=`, and a value with
    `%` (a rate) or a unit (a limit)."""
    if r.op not in (">=", "<="):
        scope.bag.error(
            "E723",
            f"a requirement is a rate's lower bound (`>=`) or a limit (`<=`), not `{r.op}`",
            file,
            r.op_span,
            "for example `require success >= 90 %` or `require touchdown <= 30 N`",
        )
    if not r.percent and r.value.unit is None:
        scope.bag.error(
            "E721",
            f"a bare number ({r.value.text}): a rate takes `%`, a limit its unit",
            file,
            r.value.span,
        )


def _requirement(scope: Scope, file: str, r: ast.Requirement) -> float | Limit | None:
    """What `require QUANTITY OP VALUE` asks for: a rate's least fraction in (0, 1]
    (`require success >= 90 %`), a measure's upper bound (`require touchdown <= 30 N`), or
    None (with the line's errors reported)."""
    if r.quantity.text in MEASURES:
        return _limit(scope, file, r, MEASURES[r.quantity.text])
    if r.quantity.text not in RATES:
        _unknown_quantity(scope, file, r)
        _either_kind(scope, file, r)
        return None
    ok = _operator(scope, file, r, ">=", "a required rate is a lower bound", "success >= 90 %")
    value = r.value
    written = f"{value.text} %" if r.percent else value.text
    if value.unit is not None:
        scope.bag.error(
            "E721",
            f"a required rate takes a percentage or a fraction, not a unit ('{value.unit}')",
            file,
            value.unit_span or value.span,
        )
        return None
    fraction = value.value / 100.0 if r.percent else value.value
    if not 0.0 < fraction <= 1.0:
        hints = (
            [f"a percentage is written with `%`: `{value.text} %`"]
            if not r.percent and 1.0 < value.value <= 100.0
            else []
        )
        scope.bag.error(
            "E721",
            f"a required rate must be in (0, 100] % (a fraction in (0, 1]), got {written}",
            file,
            value.span,
            *hints,
        )
        return None
    return fraction if ok else None


def _operator(
    scope: Scope, file: str, r: ast.Requirement, op: str, what: str, example: str
) -> bool:
    """Whether the requirement is written with `op`; E723 (`what`, then `example`) if not."""
    if r.op == op:
        return True
    scope.bag.error(
        "E723",
        f"{what} written with `{op}`, not `{r.op}`",
        file,
        r.op_span,
        f"for example `require {example}`",
    )
    return False


def _limit(scope: Scope, file: str, r: ast.Requirement, measure: Measure) -> Limit | None:
    """`require MEASURE <= BOUND UNIT`: the bound in SI, dimension-checked (E402/E403), an
    upper bound (E723) and positive (E724)."""
    ok = _operator(
        scope,
        file,
        r,
        "<=",
        f"a limit on '{measure.name}' is an upper bound",
        f"{measure.name} <= 50 {measure.unit}",
    )
    if r.percent:
        scope.bag.error(
            "E724",
            f"'{measure.name}' is a {measure.dimension}: its limit takes a unit, not `%`",
            file,
            r.value.span,
            f"for example `require {measure.name} <= 50 {measure.unit}`",
        )
        return None
    bound = to_si(scope.ctx(file), r.value, measure.dim, f"the limit on '{measure.name}'")
    if bound is None:
        return None
    if not bound > 0.0:
        scope.bag.error(
            "E724",
            f"the limit on '{measure.name}' must be positive, got {r.value.text}"
            + (f" {r.value.unit}" if r.value.unit else ""),
            file,
            r.value.span,
        )
        return None
    unit = r.value.unit or si_unit(measure.dim)
    return Limit(measure=measure.name, bound=bound, unit=unit) if ok else None


def _broken_plugin(scope: Scope, file: str, name: ast.Name, what: str, exc: PluginError) -> None:
    """E313: the installed plug-in a name refers to cannot be loaded (it cannot be imported, is
    not what its family needs, or two distributions claim the name); `exc` says which and why."""
    scope.bag.error(
        "E313",
        f"the {what} '{name.text}' cannot be loaded: {exc.message}",
        file,
        name.span,
        f"fix or uninstall the distribution that provides it (entry-point group '{exc.group}')",
    )


def _objective(scope: Scope, ctx: Ctx, obj: ast.ObjectiveDecl) -> Objective | None:
    if not obj.terms:
        scope.bag.error(
            "E707", f"objective '{obj.name.text}' has no reward terms", ctx.file, obj.span
        )
        return None
    terms: list[RewardTerm] = []
    for t in obj.terms:
        try:
            schema = REWARD_TERMS.get(t.name.text)
        except PluginError as exc:
            _broken_plugin(scope, ctx.file, t.name, "reward term", exc)
            continue
        if schema is None:
            scope.bag.error(
                "E701",
                f"unknown reward term '{t.name.text}'",
                ctx.file,
                t.name.span,
                f"reward terms: {', '.join(REWARD_TERMS)}",
            )
            continue
        weight = 1.0
        if t.weight is not None:
            w = arg_value(scope, ctx, WEIGHT, t.weight, f"the weight of '{t.name.text}'", "E702")
            if not isinstance(w, float):
                continue
            weight = w
        args = _kv_args(scope, ctx, schema.args, t.args, f"reward term '{t.name.text}'", "E702")
        missing = [k for k, a in schema.args.items() if a.required and k not in args]
        if missing and len(args) == len(t.args):
            scope.bag.error(
                "E702", f"reward term '{t.name.text}' needs {', '.join(missing)}", ctx.file, t.span
            )
            continue
        full = {k: a.default for k, a in schema.args.items() if a.default is not None}
        full.update(args)
        terms.append(RewardTerm(name=t.name.text, weight=weight, args=dict(sorted(full.items()))))
    return Objective(name=obj.name.text, direction=obj.direction, terms=terms)


def _apply_fix_free(
    scope: Scope, blocks: list[tuple[ast.LearnBlock, str]], skills: list[SkillDef]
) -> list[SkillDef]:
    by_name = {s.name: s for s in skills}
    updates: dict[tuple[str, str], SkillParameter] = {}
    touched: dict[tuple[str, str], str] = {}
    for block, file in blocks:
        ctx = scope.ctx(file)
        for kind, items in (("fix", block.fixes), ("free", block.frees)):
            for item in items:
                found = _target(scope, ctx, item.target, by_name)
                if found is None:
                    continue
                skill, param = found
                key = (skill.name, param.name)
                if key in touched:
                    scope.bag.error(
                        "E706",
                        f"'{skill.name}.{param.name}' is already {touched[key]}ed",
                        file,
                        item.target.span,
                    )
                    continue
                touched[key] = kind
                base = updates.get(key, param)
                if isinstance(item, ast.FixParam):
                    new = _fix(scope, ctx, skill.name, base, item)
                else:
                    new = _free(scope, ctx, skill.name, base, item)
                if new is not None:
                    updates[key] = new
    out: list[SkillDef] = []
    for s in skills:
        params = [updates.get((s.name, p.name), p) for p in s.parameters]
        out.append(s.model_copy(update={"parameters": params}))
    return out


def _target(
    scope: Scope, ctx: Ctx, path: ast.Path, skills: dict[str, SkillDef]
) -> tuple[SkillDef, SkillParameter] | None:
    if len(path.parts) != 2:
        scope.bag.error("E206", "a parameter is named `skill.parameter`", ctx.file, path.span)
        return None
    sname, pname = path.parts
    skill = skills.get(sname.text)
    if skill is None:
        scope.bag.error("E205", f"unknown skill '{sname.text}'", ctx.file, sname.span)
        return None
    param = skill.parameter(pname.text)
    if param is None:
        known = ", ".join(p.name for p in skill.parameters) or "none"
        scope.bag.error(
            "E206",
            f"skill '{skill.name}' has no parameter '{pname.text}'",
            ctx.file,
            pname.span,
            f"parameters: {known}",
        )
        return None
    return skill, param


def _fix(
    scope: Scope, ctx: Ctx, skill: str, p: SkillParameter, item: ast.FixParam
) -> SkillParameter | None:
    what = f"'{skill}.{p.name}'"
    value: int | float | str
    if p.type == "choice":
        if not isinstance(item.value, ast.NameValue) or item.value.name.text not in p.choices:
            scope.bag.error(
                "E504", f"{what} is one of {{{', '.join(p.choices)}}}", ctx.file, item.value.span
            )
            return None
        value = item.value.name.text
    else:
        if not isinstance(item.value, ast.Number):
            scope.bag.error("E507", f"{what} takes a number", ctx.file, item.value.span)
            return None
        v = to_si(ctx, item.value, si_dim(p.unit), what)
        if v is None:
            return None
        if p.type == "int" and not item.value.value.is_integer():
            scope.bag.error("E506", f"{what} is an integer", ctx.file, item.value.span)
            return None
        if p.low is not None and p.high is not None and not p.low <= v <= p.high:
            scope.bag.error(
                "E502",
                f"{item.value.text} is outside the range of {what} "
                f"[{p.low:g}, {p.high:g}] {p.unit}",
                ctx.file,
                item.value.span,
            )
            return None
        value = int(v) if p.type == "int" else v
    return p.model_copy(update={"learnable": False, "default": value})


def _free(
    scope: Scope, ctx: Ctx, skill: str, p: SkillParameter, item: ast.FreeParam
) -> SkillParameter | None:
    what = f"'{skill}.{p.name}'"
    low, high = p.low, p.high
    if item.range is not None:
        if p.type == "choice":
            scope.bag.error(
                "E706", f"{what} is a choice and has no range", ctx.file, item.range.span
            )
            return None
        dim = si_dim(p.unit)
        written, _ = range_dimension(ctx, item.range)
        low = to_si(
            ctx, item.range.low, dim, f"the range of {what}", item.range.unit, item.range.unit_span
        )
        high = to_si(
            ctx, item.range.high, dim, f"the range of {what}", item.range.unit, item.range.unit_span
        )
        if low is None or high is None or (written != dim and written != DIMENSIONLESS):
            return None
        if not low < high:
            scope.bag.error("E501", f"the range of {what} is empty", ctx.file, item.range.span)
            return None
        if p.low is not None and p.high is not None and (low < p.low or high > p.high):
            # the skill's implementation is only specified inside its declared range
            scope.bag.error(
                "E706",
                f"the range freed for {what} is wider than its declared range "
                f"[{p.low:.12g}, {p.high:.12g}]{'' if p.unit == '1' else ' ' + p.unit}",
                ctx.file,
                item.range.span,
                "a free range may only narrow the declared one",
            )
            return None
    if p.type != "choice" and (low is None or high is None):
        scope.bag.error(
            "E505",
            f"{what} has no range: `free {skill}.{p.name} in [low, high] unit`",
            ctx.file,
            item.target.span,
        )
        return None
    default = p.default
    if isinstance(default, float) and low is not None and high is not None:
        default = min(max(default, low), high)
    return p.model_copy(update={"learnable": True, "low": low, "high": high, "default": default})
