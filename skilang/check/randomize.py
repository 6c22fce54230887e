"""Checks the randomize block: noise on object properties and the choice of start poses."""

from __future__ import annotations

from skilang import ast
from skilang.check.quantities import to_si
from skilang.check.scope import Scope
from skilang.model import Distribution, Perturbation, Randomization, StartChoice
from skilang.units import NAMED_DIMS, Dim, si_unit

POSE_COMPONENTS = ("x", "y", "z", "roll", "pitch", "yaw")
VECTOR_COMPONENTS = ("x", "y", "z")


def check_randomize(scope: Scope, blocks: list[tuple[ast.RandomizeBlock, str]]) -> Randomization:
    perturbations: list[Perturbation] = []
    starts: list[StartChoice] = []
    targets: dict[str, ast.Span] = {}
    for block, file in blocks:
        for p in block.perturbations:
            result = _perturbation(scope, p, file)
            if result is None:
                continue
            if _duplicate(scope, targets, result.target, p.path.span, file):
                continue
            perturbations.append(result)
        for s in block.starts:
            start = _start_choice(scope, s, file)
            if start is None:
                continue
            if _duplicate(scope, targets, start.target, s.path.span, file):
                continue
            starts.append(start)
    return Randomization(perturbations=perturbations, starts=starts)


def _duplicate(
    scope: Scope, targets: dict[str, ast.Span], target: str, span: ast.Span, file: str
) -> bool:
    if target in targets:
        first = targets[target]
        scope.bag.error(
            "E605",
            f"'{target}' is randomised twice",
            file,
            span,
            f"first randomised at line {first.line}",
        )
        return True
    targets[target] = span
    return False


def _object_property(scope: Scope, path: ast.Path, file: str) -> tuple[str, str, str] | None:
    """(object, object type, property) of `obj.prop...`, or None after an error."""
    obj, prop = path.parts[0], path.parts[1]
    t = scope.object_type(obj.text)
    if t is None:
        scope.bag.error(
            "E204", f"unknown object '{obj.text}' in the randomize block", file, obj.span
        )
        return None
    if t not in scope.types:
        return None  # the object's unknown type is reported at its declaration
    if scope.property_spec(t, prop.text) is None:
        known = ", ".join(scope.property_names(t)) or "none"
        scope.bag.error(
            "E303",
            f"type '{t}' has no property '{prop.text}'",
            file,
            prop.span,
            f"properties of {t}: {known}",
        )
        return None
    return obj.text, t, prop.text


def _perturbation(scope: Scope, p: ast.Perturbation, file: str) -> Perturbation | None:
    found = _object_property(scope, p.path, file)
    if found is None:
        return None
    obj, t, prop = found
    spec = scope.property_spec(t, prop)
    assert spec is not None
    rest = p.path.parts[2:]
    component: int | None = None
    dim: Dim
    if spec.kind == "pose":
        if len(rest) != 1 or rest[0].text not in POSE_COMPONENTS:
            return _bad_target(
                scope,
                p.path,
                file,
                f"a pose is randomised per component: "
                f"{obj}.{prop}.{{{', '.join(POSE_COMPONENTS)}}}",
            )
        component = POSE_COMPONENTS.index(rest[0].text)
        dim = NAMED_DIMS["length" if component < 3 else "angle"]
    elif spec.dimension is not None and spec.size is not None:
        if len(rest) != 1 or rest[0].text not in VECTOR_COMPONENTS:
            return _bad_target(
                scope,
                p.path,
                file,
                f"a vector is randomised per component: {obj}.{prop}.{{x, y, z}}",
            )
        component = VECTOR_COMPONENTS.index(rest[0].text)
        if 0 <= (spec.size or 0) <= component and spec.size != -1:
            return _bad_target(scope, p.path, file, f"'{prop}' has only {spec.size} components")
        dim = NAMED_DIMS[spec.dimension]
    elif spec.dimension is not None:
        if rest:
            return _bad_target(scope, p.path, file, f"'{prop}' is a scalar: write {obj}.{prop}")
        dim = NAMED_DIMS[spec.dimension]
    else:
        return _bad_target(
            scope, p.path, file, f"'{prop}' is {spec.kind}; only quantities can be randomised"
        )
    if p.additive and not _has_value(scope, obj, t, prop):
        return _bad_target(
            scope,
            p.path,
            file,
            f"'{obj}' has no '{prop}' to add noise to: set it in the world block",
        )
    what = f"the noise on {'.'.join(n.text for n in p.path.parts)}"
    dist = _distribution(scope, p.distribution, dim, file, what)
    if dist is None:
        return None
    clip_low = clip_high = None
    if p.clip is not None:
        clip = _clip(scope, p.clip, dim, file, what, p.additive)
        if clip is None:
            return None
        clip_low, clip_high = clip
    return Perturbation(
        target=".".join(n.text for n in p.path.parts),
        object=obj,
        property=prop,
        component=component,
        mode="add" if p.additive else "set",
        distribution=dist,
        clip_low=clip_low,
        clip_high=clip_high,
        unit=si_unit(dim),
    )


def _has_value(scope: Scope, obj: str, t: str, prop: str) -> bool:
    decl = scope.objects.get(obj)
    assert decl is not None
    if any(a.name.text == prop for a in decl.node.properties):
        return True
    spec = scope.property_spec(t, prop)
    return spec is not None and spec.default is not None


def _bad_target(scope: Scope, path: ast.Path, file: str, why: str) -> None:
    scope.bag.error(
        "E603", f"cannot randomise '{'.'.join(n.text for n in path.parts)}': {why}", file, path.span
    )
    return None


def _distribution(
    scope: Scope, d: ast.Distribution, dim: Dim, file: str, what: str
) -> Distribution | None:
    ctx = scope.ctx(file)
    a = to_si(ctx, d.a, dim, what, d.unit, d.unit_span)
    b = to_si(ctx, d.b, dim, what, d.unit, d.unit_span)
    if a is None or b is None:
        return None
    if d.kind == "normal" and b <= 0:
        scope.bag.error(
            "E604",
            f"{what}: a normal distribution needs a positive standard deviation",
            file,
            d.b.span,
        )
        return None
    if d.kind == "uniform" and not a < b:
        scope.bag.error("E604", f"{what}: uniform(low, high) needs low < high", file, d.span)
        return None
    return Distribution(kind=d.kind, a=a, b=b)


def _clip(
    scope: Scope, c: ast.Clip, dim: Dim, file: str, what: str, additive: bool
) -> tuple[float, float] | None:
    ctx = scope.ctx(file)
    if c.symmetric is not None:
        if not additive:
            scope.bag.error(
                "E604",
                f"{what}: an absolute value is clipped to a range, `clip [low, high] unit`",
                file,
                c.span,
            )
            return None
        v = to_si(ctx, c.symmetric, dim, f"the clip of {what}")
        if v is None:
            return None
        if v <= 0:
            scope.bag.error("E604", f"{what}: the clip must be positive", file, c.span)
            return None
        return -v, v
    assert c.low is not None and c.high is not None
    lo = to_si(ctx, c.low, dim, f"the clip of {what}", c.unit, c.unit_span)
    hi = to_si(ctx, c.high, dim, f"the clip of {what}", c.unit, c.unit_span)
    if lo is None or hi is None:
        return None
    if not lo < hi:
        scope.bag.error("E604", f"{what}: the clip range is empty", file, c.span)
        return None
    return lo, hi


def _start_choice(scope: Scope, s: ast.StartChoice, file: str) -> StartChoice | None:
    found = _object_property(scope, s.path, file)
    if found is None:
        return None
    obj, t, prop = found
    spec = scope.property_spec(t, prop)
    assert spec is not None
    if len(s.path.parts) != 2 or spec.kind != "ref":
        return _bad_target(
            scope,
            s.path,
            file,
            "a start is chosen for a property that refers "
            "to a pose, e.g. `arm.start from known { ... }`",
        )
    seen: set[str] = set()
    ok = True
    for name in [*s.known, *s.unknown]:
        if name.text in seen:
            scope.bag.error(
                "E605", f"start configuration '{name.text}' is listed twice", file, name.span
            )
            ok = False
            continue
        seen.add(name.text)
        nt = scope.object_type(name.text)
        if nt is None:
            scope.bag.error(
                "E204",
                f"unknown object '{name.text}' among the start configurations",
                file,
                name.span,
            )
            ok = False
            continue
        if spec.ref_type is not None and not scope.is_subtype(nt, spec.ref_type):
            scope.bag.error(
                "E301",
                f"'{name.text}' is a {nt}, but '{obj}.{prop}' takes a {spec.ref_type}",
                file,
                name.span,
            )
            ok = False
            continue
        if not _is_joint_configuration(scope, name.text, nt):
            scope.bag.error(
                "E602",
                f"'{name.text}' has no joint configuration: give it `joints (q1, ..., qn) rad`",
                file,
                name.span,
            )
            ok = False
    if not ok:
        return None
    return StartChoice(
        target=f"{obj}.{prop}",
        object=obj,
        property=prop,
        known=[n.text for n in s.known],
        unknown=[n.text for n in s.unknown],
    )


def _is_joint_configuration(scope: Scope, obj: str, t: str) -> bool:
    spec = scope.property_spec(t, "joints")
    if spec is None or spec.dimension != "angle" or spec.size is None:
        return False
    decl = scope.objects.get(obj)
    return decl is not None and any(a.name.text == "joints" for a in decl.node.properties)
