"""Checks types, predicates and skills, and turns them into task-model declarations."""

from __future__ import annotations

from skilang import ast
from skilang.bt.btcpp import port_name_problem
from skilang.check.properties import property_spec
from skilang.check.quantities import Ctx, to_si, unit_of
from skilang.check.scope import Decl, Scope
from skilang.model import (
    EQUALITY,
    CategoricalPrior,
    Condition,
    NormalPrior,
    Prior,
    SkillDef,
    SkillParameter,
    TypeDef,
    TypedVar,
    UniformPrior,
)
from skilang.units import DIMENSIONLESS, Dim, si_unit


def collect(scope: Scope, modules: list[ast.Module]) -> None:
    """Enters every declaration into the global namespaces (duplicates are E201)."""
    for module in modules:
        for t in module.types:
            scope.types.declare(t.name, t, module.path, scope.bag)
        for p in module.predicates:
            scope.predicates.declare(p.name, p, module.path, scope.bag)
        for s in module.skills:
            scope.skills.declare(s.name, s, module.path, scope.bag)
        for w in module.worlds:
            for o in w.objects:
                scope.objects.declare(o.name, o, module.path, scope.bag)


def check_type_name(scope: Scope, name: ast.Name, file: str, what: str) -> bool:
    if name.text in scope.types:
        return True
    known = ", ".join(sorted(scope.types.items)) or "none"
    scope.bag.error(
        "E202",
        f"unknown type '{name.text}' for {what}",
        file,
        name.span,
        f"declared types: {known}",
    )
    return False


def check_types(scope: Scope) -> list[TypeDef]:
    out: list[TypeDef] = []
    for name, decl in scope.types.items.items():
        node = decl.node
        if node.parent is not None:
            if not check_type_name(scope, node.parent, decl.file, f"the parent of '{name}'"):
                scope.broken_types.add(name)
            elif scope.inherits_from_itself(name):
                scope.broken_types.add(name)  # reported once per cycle, below
        seen: set[str] = set()
        specs = []
        for prop in node.properties:
            if prop.name.text in seen:
                scope.bag.error(
                    "E201",
                    f"property '{prop.name.text}' is already declared",
                    decl.file,
                    prop.name.span,
                )
                continue
            seen.add(prop.name.text)
            spec = property_spec(scope, prop, decl.file)
            if spec is not None:
                specs.append(spec)
                scope.specs.setdefault(name, {})[spec.name] = spec
        out.append(
            TypeDef(
                name=name,
                parent=node.parent.text if node.parent else None,
                properties=specs,
                source=decl.source(),
            )
        )
    for cycle in scope.type_cycles():
        _report_cycle(scope, cycle)
    # A cycle leaves every member broken, not only the one where it was detected.
    for name in list(scope.types.items):
        if scope.has_broken_ancestor(name):
            scope.broken_types.add(name)
    return sorted(out, key=lambda t: t.name)


#: The most names of a type cycle an E208 message lists (the first ones and the last).
CYCLE_NAMES_SHOWN = 8


def _report_cycle(scope: Scope, cycle: list[str]) -> None:
    """One E208 per cycle, at the parent reference of its first-declared member, listing the
    cycle (a long one shortened): a cycle of N types is one bounded diagnostic, not N that
    each list all N names."""
    head = cycle[0]
    decl = scope.types.get(head)
    assert decl is not None and decl.node.parent is not None
    names = [*cycle, head]
    if len(names) > CYCLE_NAMES_SHOWN + 1:
        shown = (
            " -> ".join(names[: CYCLE_NAMES_SHOWN - 2]) + " -> ... -> " + " -> ".join(names[-2:])
        )
    else:
        shown = " -> ".join(names)
    scope.bag.error(
        "E208",
        f"type '{head}' inherits from itself through {shown}"
        + (f" (a cycle of {len(cycle)} types)" if len(cycle) > CYCLE_NAMES_SHOWN else ""),
        decl.file,
        decl.node.parent.span,
        *(
            [
                f"one error for the whole cycle of {len(cycle)} types: give one of them "
                "another parent"
            ]
            if len(cycle) > 1
            else []
        ),
    )


def check_typed_params(scope: Scope, params: list[ast.TypedParam], file: str, owner: str) -> None:
    seen: set[str] = set()
    for p in params:
        if p.name.text in seen:
            scope.bag.error(
                "E201",
                f"parameter '{p.name.text}' of {owner} is already declared",
                file,
                p.name.span,
            )
        seen.add(p.name.text)
        check_type_name(scope, p.type, file, f"parameter '{p.name.text}' of {owner}")


def check_predicates(scope: Scope) -> None:
    for name, decl in scope.predicates.items.items():
        check_typed_params(scope, decl.node.params, decl.file, f"predicate '{name}'")


def check_atom_against_predicate(
    scope: Scope, atom: ast.Atom, file: str, arg_types: list[str | None], where: str
) -> bool:
    """Arity and argument types of an atom whose argument types are already known."""
    pdecl = scope.predicates.get(atom.predicate.text)
    if pdecl is None:
        known = ", ".join(sorted(scope.predicates.items)) or "none"
        scope.bag.error(
            "E203",
            f"unknown predicate '{atom.predicate.text}' in {where}",
            file,
            atom.predicate.span,
            f"declared predicates: {known}",
        )
        return False
    params = pdecl.node.params
    if len(params) != len(atom.args):
        sig = ", ".join(f"{p.name.text}: {p.type.text}" for p in params)
        scope.bag.error(
            "E302",
            f"predicate '{atom.predicate.text}' takes {len(params)} argument"
            f"{'s' if len(params) != 1 else ''} ({sig}), {len(atom.args)} given",
            file,
            atom.span,
        )
        return False
    ok = True
    for arg, t, param in zip(atom.args, arg_types, params, strict=True):
        if t is None or t not in scope.types or param.type.text not in scope.types:
            continue
        if not scope.is_subtype(t, param.type.text):
            scope.bag.error(
                "E301",
                f"'{arg.text}' is a {t}, but parameter '{param.name.text}' of predicate "
                f"'{atom.predicate.text}' takes a {param.type.text}",
                file,
                arg.span,
            )
            ok = False
    return ok


def check_skills(scope: Scope) -> list[SkillDef]:
    out: list[SkillDef] = []
    for name, decl in scope.skills.items.items():
        node = decl.node
        file = decl.file
        check_typed_params(scope, node.params, file, f"skill '{name}'")
        for p in node.params:
            check_port_name(scope, p.name, file, f"an argument of skill '{name}'")
        var_types = {p.name.text: p.type.text for p in node.params}
        pre = _conditions(scope, node.pre, var_types, file, f"the precondition of '{name}'")
        post = _conditions(scope, node.post, var_types, file, f"the postcondition of '{name}'")
        for lit in node.post:
            if lit.atom.predicate.text == EQUALITY:
                scope.bag.error(
                    "E210",
                    f"the postcondition of '{name}' compares names "
                    f"('{condition_of(lit).text()}'): an effect adds or deletes atoms only",
                    file,
                    lit.span,
                    "comparisons belong in `pre`",
                )
        params = _skill_parameters(scope, decl)
        out.append(
            SkillDef(
                name=name,
                params=[TypedVar(name=p.name.text, type=p.type.text) for p in node.params],
                pre=pre,
                post=post,
                parameters=params,
                source=decl.source(),
            )
        )
    return out


def check_port_name(scope: Scope, name: ast.Name, file: str, what: str) -> bool:
    """E209 for a skill argument or parameter name that cannot be a behaviour-tree port."""
    why = port_name_problem(name.text)
    if why is None:
        return True
    scope.bag.error(
        "E209",
        f"'{name.text}' cannot name {what}: {why}",
        file,
        name.span,
        "the behaviour tree's skill nodes (BehaviorTree.CPP ports) are named after the skill's "
        "arguments and parameters; rename it",
    )
    return False


def _conditions(
    scope: Scope, lits: list[ast.LiteralNode], var_types: dict[str, str], file: str, where: str
) -> list[Condition]:
    """The checked literals of a skill: each argument is a parameter of the skill or, when no
    parameter has that name, an object of the world (a constant)."""
    out: list[Condition] = []
    for lit in lits:
        types: list[str | None] = []
        for arg in lit.atom.args:
            arg_type = var_types.get(arg.text) or scope.object_type(arg.text)
            if arg_type is None:
                scope.bag.error(
                    "E207",
                    f"'{arg.text}' in {where} is neither a parameter of the skill nor an object "
                    "of the world",
                    file,
                    arg.span,
                    f"parameters: {', '.join(var_types) or 'none'}",
                )
            types.append(arg_type)
        if lit.atom.predicate.text == EQUALITY:
            constant = [a.text not in var_types for a in lit.atom.args]
            check_comparison(scope, lit, file, types, where, all(constant))
        else:
            check_atom_against_predicate(scope, lit.atom, file, types, where)
        out.append(condition_of(lit))
    return out


def check_comparison(
    scope: Scope,
    lit: ast.LiteralNode,
    file: str,
    types: list[str | None],
    where: str,
    constant: bool,
) -> bool:
    """E211 for a comparison whose value does not depend on the plan: a name compared with
    itself, two objects, or arguments of types that no object has both of."""
    left, right = lit.atom.args
    value: bool | None = None
    reason = ""
    if left.text == right.text:
        value, reason = True, f"'{left.text}' is compared with itself"
    elif constant:
        value, reason = False, f"'{left.text}' and '{right.text}' are two different objects"
    else:
        a, b = types
        if (
            a is not None
            and b is not None
            and a in scope.types
            and b in scope.types
            and not scope.is_subtype(a, b)
            and not scope.is_subtype(b, a)
        ):
            value, reason = False, f"no object is both a {a} and a {b}"
    if value is None:
        return True
    holds = value != lit.negated
    scope.bag.error(
        "E211",
        f"'{condition_of(lit).text()}' in {where} is always {'true' if holds else 'false'}: "
        f"{reason}",
        file,
        lit.span,
    )
    return False


def check_ground_comparison(scope: Scope, lit: ast.LiteralNode, file: str, where: str) -> None:
    """A comparison of two objects (in the goal): E204 for a name that is no object, else
    E211, since its value is known before planning."""
    known = True
    for arg in lit.atom.args:
        if scope.object_type(arg.text) is None:
            scope.bag.error("E204", f"unknown object '{arg.text}' in {where}", file, arg.span)
            known = False
    if known:
        check_comparison(scope, lit, file, [None, None], where, constant=True)


def condition_of(lit: ast.LiteralNode) -> Condition:
    return Condition(
        predicate=lit.atom.predicate.text, args=[a.text for a in lit.atom.args], negated=lit.negated
    )


def _skill_parameters(scope: Scope, decl: Decl[ast.SkillDecl]) -> list[SkillParameter]:
    out: list[SkillParameter] = []
    seen: set[str] = set()
    ctx = scope.ctx(decl.file)
    args = {a.name.text for a in decl.node.params}
    for p in decl.node.parameters:
        if not check_port_name(scope, p.name, decl.file, "a skill parameter"):
            continue
        if p.name.text in args:
            scope.bag.error(
                "E201",
                f"skill parameter '{p.name.text}' has the name of one of the skill's arguments",
                decl.file,
                p.name.span,
            )
            continue
        if p.name.text in seen:
            scope.bag.error(
                "E201",
                f"skill parameter '{p.name.text}' is already declared",
                decl.file,
                p.name.span,
            )
            continue
        seen.add(p.name.text)
        param = skill_parameter(ctx, p, decl.node.name.text)
        if param is not None:
            out.append(param)
    return out


def range_dimension(ctx: Ctx, rng: ast.ParamRange) -> tuple[Dim, str | None]:
    """The dimension a range is written in: from its trailing unit, else its bounds' units."""
    for text, span in (
        (rng.unit, rng.unit_span),
        (rng.low.unit, rng.low.unit_span),
        (rng.high.unit, rng.high.unit_span),
    ):
        if text is not None:
            got = unit_of(ctx, text, span, None, "the range")
            if got is not None:
                return got[1], text
            return DIMENSIONLESS, None
    return DIMENSIONLESS, None


def skill_parameter(
    ctx: Ctx, p: ast.ParamDecl, skill: str, dim: Dim | None = None
) -> SkillParameter | None:
    what = f"parameter '{skill}.{p.name.text}'"
    if p.kind == "choice":
        return _choice_parameter(ctx, p, what)
    low = high = None
    unit_text = None
    if p.range is not None:
        if dim is None:
            dim, unit_text = range_dimension(ctx, p.range)
        low = to_si(ctx, p.range.low, dim, f"the range of {what}", p.range.unit, p.range.unit_span)
        high = to_si(
            ctx, p.range.high, dim, f"the range of {what}", p.range.unit, p.range.unit_span
        )
        if low is not None and high is not None and not low < high:
            ctx.bag.error(
                "E501",
                f"the range of {what} is empty: {p.range.low.text} is not below "
                f"{p.range.high.text}",
                ctx.file,
                p.range.span,
            )
            return None
    elif isinstance(p.default, ast.Number) and p.default.unit is not None and dim is None:
        got = unit_of(ctx, p.default.unit, p.default.unit_span, None, what)
        dim = got[1] if got else DIMENSIONLESS
    if p.range is None and p.learnable:
        ctx.bag.error(
            "E505", f"learnable {what} needs a range (`in [low, high] unit`)", ctx.file, p.name.span
        )
    dim = dim or DIMENSIONLESS
    unit_text = unit_text or (p.range.unit if p.range else None)
    default = _number_value(ctx, p.default, dim, unit_text, what, p.kind)
    if default is None and low is not None and high is not None and p.default is None:
        default = min(max(0.0, low), high)
    outside = low is not None and high is not None and not low <= (default or 0.0) <= high
    if isinstance(default, float) and outside and p.default is not None and p.range is not None:
        unit = f" {p.range.unit}" if p.range.unit else ""
        ctx.bag.error(
            "E502",
            f"the default of {what} is outside its range "
            f"[{p.range.low.text}, {p.range.high.text}]{unit}",
            ctx.file,
            p.default.span,
        )
    if default is None and p.default is None and p.kind != "choice":
        ctx.bag.error(
            "E507",
            f"{what} needs a value: give it a default (`= value`) or a range",
            ctx.file,
            p.name.span,
        )
        return None
    prior = _prior(ctx, p, dim, unit_text, low, high, what)
    if p.kind == "int" and default is not None:
        default = round(default)
    # the unit values are shown in (mm in, mm out): the range's, else the value's
    written = unit_text or (p.default.unit if isinstance(p.default, ast.Number) else None)
    return SkillParameter(
        name=p.name.text,
        type=p.kind,
        learnable=p.learnable,
        declared_learnable=p.learnable,
        low=low,
        high=high,
        unit=si_unit(dim),
        declared_unit=written if dim != DIMENSIONLESS else None,
        default=default,
        prior=prior,
    )


def _number_value(
    ctx: Ctx, value: ast.Value | None, dim: Dim, unit_text: str | None, what: str, kind: str
) -> float | None:
    if value is None:
        return None
    if not isinstance(value, ast.Number):
        ctx.bag.error("E507", f"{what} takes a number", ctx.file, value.span)
        return None
    v = to_si(ctx, value, dim, what, unit_text, None, bare_ok=False)
    if v is not None and kind == "int" and not float(value.value).is_integer():
        ctx.bag.error(
            "E506", f"{what} is an integer, but {value.text} is not", ctx.file, value.span
        )
        return None
    return v


def _choice_parameter(ctx: Ctx, p: ast.ParamDecl, what: str) -> SkillParameter | None:
    choices = [c.text for c in p.choices]
    if len(set(choices)) != len(choices):
        ctx.bag.error("E201", f"{what} lists a choice twice", ctx.file, p.span)
    default: str | None = choices[0] if choices else None
    if p.default is not None:
        if isinstance(p.default, ast.NameValue) and p.default.name.text in choices:
            default = p.default.name.text
        else:
            ctx.bag.error(
                "E504",
                f"the default of {what} is not one of {{{', '.join(choices)}}}",
                ctx.file,
                p.default.span,
            )
    prior: Prior | None = None
    if isinstance(p.prior, ast.CategoricalPrior):
        weights: dict[str, float] = {}
        for name, w in p.prior.weights:
            if name.text not in choices:
                ctx.bag.error(
                    "E504",
                    f"prior of {what} names '{name.text}', which is not a choice",
                    ctx.file,
                    name.span,
                )
            elif w.value < 0 or w.unit is not None:
                ctx.bag.error(
                    "E503",
                    f"prior weights of {what} must be plain non-negative numbers",
                    ctx.file,
                    w.span,
                )
            else:
                weights[name.text] = w.value
        total = sum(weights.values())
        if total <= 0:
            ctx.bag.error("E503", f"prior of {what} has no positive weight", ctx.file, p.prior.span)
        else:
            prior = CategoricalPrior(weights={k: v / total for k, v in sorted(weights.items())})
    elif p.prior is not None:
        ctx.bag.error(
            "E503",
            f"{what} is a choice: its prior is `prior {{name: weight, ...}}`",
            ctx.file,
            p.prior.span,
        )
    return SkillParameter(
        name=p.name.text,
        type="choice",
        learnable=p.learnable,
        declared_learnable=p.learnable,
        choices=choices,
        default=default,
        prior=prior,
    )


def _prior(
    ctx: Ctx,
    p: ast.ParamDecl,
    dim: Dim,
    unit_text: str | None,
    low: float | None,
    high: float | None,
    what: str,
) -> Prior | None:
    if p.prior is None:
        return None
    if isinstance(p.prior, ast.CategoricalPrior):
        ctx.bag.error(
            "E503",
            f"{what} is a number: its prior is normal(...) or uniform(...)",
            ctx.file,
            p.prior.span,
        )
        return None
    d = p.prior
    unit = d.unit or unit_text
    a = to_si(ctx, d.a, dim, f"the prior of {what}", unit, d.unit_span)
    b = to_si(ctx, d.b, dim, f"the prior of {what}", unit, d.unit_span)
    if a is None or b is None:
        return None
    inside = low is None or high is None or low <= a <= high
    if d.kind == "normal":
        if b <= 0:
            ctx.bag.error(
                "E503",
                f"the prior of {what} needs a positive standard deviation",
                ctx.file,
                d.b.span,
            )
            return None
        if not inside:
            ctx.bag.error(
                "E503", f"the prior mean of {what} is outside its range", ctx.file, d.a.span
            )
            return None
        return NormalPrior(mean=a, std=b)
    if not a < b:
        ctx.bag.error("E503", f"the uniform prior of {what} is empty", ctx.file, d.span)
        return None
    if not inside or (low is not None and high is not None and not low <= b <= high):
        ctx.bag.error("E503", f"the prior of {what} reaches outside its range", ctx.file, d.span)
        return None
    return UniformPrior(low=a, high=b)
