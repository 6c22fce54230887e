"""Checks the randomize block: noise on object properties and the choice of start poses."""

from __future__ import annotations

import math

from skilang import ast
from skilang.check.geometry import MAX_UNCLIPPED_STD, PLAUSIBLE
from skilang.check.quantities import to_si
from skilang.check.scope import Scope
from skilang.model import (
    Distribution,
    Perturbation,
    PoseValue,
    PropertySpec,
    PropertyValue,
    Randomization,
    RefValue,
    ScalarValue,
    StartChoice,
    VectorValue,
    WorldObject,
)
from skilang.units import NAMED_DIMS, Dim, si_unit

POSE_COMPONENTS = ("x", "y", "z", "roll", "pitch", "yaw")
VECTOR_COMPONENTS = ("x", "y", "z")


def check_randomize(
    scope: Scope,
    blocks: list[tuple[ast.RandomizeBlock, str]],
    objects: list[WorldObject] | None = None,
) -> Randomization:
    """The randomisation of the task. With the checked world `objects`, values a perturbation
    can draw are checked against the property's bounds (E610) and the task's start
    configurations against each other (E613)."""
    perturbations: list[Perturbation] = []
    starts: list[StartChoice] = []
    targets: dict[str, ast.Span] = {}
    world = {o.name: o for o in objects or []}
    for block, file in blocks:
        for p in block.perturbations:
            result = _perturbation(scope, p, file)
            if result is None:
                continue
            dimension = perturbation_dimension(scope, result)
            if dimension is not None and not check_spread(scope, p, result, dimension, file):
                continue
            if world and not _within_bounds(scope, p, result, world, file):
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
    if world:
        check_start_lengths(scope, world, starts)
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
            _bad_target(
                scope,
                p.path,
                file,
                f"a pose is randomised per component: "
                f"{obj}.{prop}.{{{', '.join(POSE_COMPONENTS)}}}",
            )
            return None
        component = POSE_COMPONENTS.index(rest[0].text)
        dim = NAMED_DIMS["length" if component < 3 else "angle"]
    elif spec.dimension is not None and spec.size is not None:
        if len(rest) != 1 or rest[0].text not in VECTOR_COMPONENTS:
            _bad_target(
                scope,
                p.path,
                file,
                f"a vector is randomised per component: {obj}.{prop}.{{x, y, z}}",
            )
            return None
        component = VECTOR_COMPONENTS.index(rest[0].text)
        if 0 <= (spec.size or 0) <= component and spec.size != -1:
            _bad_target(scope, p.path, file, f"'{prop}' has only {spec.size} components")
            return None
        dim = NAMED_DIMS[spec.dimension]
    elif spec.dimension is not None:
        if rest:
            _bad_target(scope, p.path, file, f"'{prop}' is a scalar: write {obj}.{prop}")
            return None
        dim = NAMED_DIMS[spec.dimension]
    else:
        _bad_target(
            scope, p.path, file, f"'{prop}' is {spec.kind}; only quantities can be randomised"
        )
        return None
    if p.additive and not _has_value(scope, obj, t, prop):
        _bad_target(
            scope,
            p.path,
            file,
            f"'{obj}' has no '{prop}' to add noise to: set it in the world block",
        )
        return None
    if component is not None and not _has_value(scope, obj, t, prop):
        # the other components would be undefined
        _bad_target(
            scope,
            p.path,
            file,
            f"'{obj}' has no '{prop}' to set one component of: set it in the world block",
        )
        return None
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
        _bad_target(
            scope,
            s.path,
            file,
            "a start is chosen for a property that refers "
            "to a pose, e.g. `arm.start from known { ... }`",
        )
        return None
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


def nominal_component(value: PropertyValue | None, component: int | None) -> float | None:
    """The nominal value of a scalar, or of one component of a vector or pose."""
    if isinstance(value, ScalarValue):
        return value.value
    if isinstance(value, VectorValue) and component is not None:
        return value.values[component] if component < len(value.values) else None
    if isinstance(value, PoseValue) and component is not None:
        return [*value.position, *value.rpy][component]
    return None


def _within_bounds(
    scope: Scope,
    node: ast.Perturbation,
    p: Perturbation,
    world: dict[str, WorldObject],
    file: str,
) -> bool:
    """Whether the perturbation fits the world's value (a component it has, else E603) and
    every value it can draw lies in the property's bounds (else E610).

    The values are decided here, not clamped at run time: a bound the noise could cross is an
    error in the task, so a world never silently holds a value other than the one drawn. The
    reachable values: the distribution's support (a normal's is unbounded), clipped, added to
    the nominal value for `+=`."""
    o = world.get(p.object)
    spec: PropertySpec | None = scope.property_spec(o.type, p.property) if o else None
    if o is None or spec is None:
        return True
    value = o.properties.get(p.property) or spec.default
    if (
        isinstance(value, VectorValue)
        and p.component is not None
        and p.component >= len(value.values)
    ):
        # a vector of any length (`angle[]`): its length is the object's value's
        _bad_target(
            scope,
            node.path,
            file,
            f"'{p.object}.{p.property}' has only {len(value.values)} components",
        )
        return False
    plausible = PLAUSIBLE.get(spec.dimension) if spec.dimension is not None else None
    if spec.bounds is None and plausible is None:
        return True
    d = p.distribution
    lo, hi = (d.a, d.b) if d.kind == "uniform" else (-math.inf, math.inf)
    if p.clip_low is not None and p.clip_high is not None:
        lo = min(max(lo, p.clip_low), p.clip_high)
        hi = min(max(hi, p.clip_low), p.clip_high)
    if p.mode == "add":
        nominal = nominal_component(value, p.component)
        if nominal is None:
            return True  # the nominal value is broken and was reported there
        lo, hi = nominal + lo, nominal + hi
    unit = p.unit
    u = "" if unit == "1" else f" {unit}"
    # the type's own bounds first (E610), then the plausible ones of the dimension (E614)
    for code, bounds, why in (
        ("E610", spec.bounds, ""),
        ("E614", plausible, f" (plausible values of a {spec.dimension})"),
    ):
        if bounds is None:
            continue
        bad = next((v for v in (lo, hi) if not bounds.contains(v)), None)
        if bad is None:
            continue
        reach = "is unbounded" if math.isinf(bad) else f"can reach {bad:.12g}{u}"
        scope.bag.error(
            code,
            f"{p.target} must stay {bounds.text(unit)}{why}, but its randomisation {reach}",
            file,
            node.distribution.span,
            "narrow the distribution or clip it (`clip 2 mm`, `clip [low, high] unit`) so that "
            "every drawn value is allowed",
        )
        return False
    return True


def check_spread(
    scope: Scope, node: ast.Perturbation, p: Perturbation, dimension: str, file: str
) -> bool:
    """E615 for a normal without a clip whose standard deviation exceeds the bound on
    unclipped noise of its dimension (MAX_UNCLIPPED_STD): its draws are unbounded, and so
    wide a spread draws other worlds, not perturbations of this one. True when it is fine."""
    bound = MAX_UNCLIPPED_STD.get(dimension)
    d = p.distribution
    if bound is None or d.kind != "normal" or p.clip_low is not None or d.b <= bound:
        return True
    u = "" if p.unit == "1" else f" {p.unit}"
    scope.bag.error(
        "E615",
        f"the noise on {p.target} is a normal without a clip whose standard deviation, "
        f"{d.b:.6g}{u}, is above the {bound:.6g}{u} an unclipped {dimension} noise may have",
        file,
        node.distribution.b.span,
        f"clip it (`clip {2 * bound:.3g}{u}` for `+=`, `clip [low, high] unit` for `=`), or "
        "narrow it: its draws are unbounded",
    )
    return False


def perturbation_dimension(scope: Scope, p: Perturbation) -> str | None:
    """The dimension name of what a checked perturbation draws (a pose's x y z are lengths,
    its roll pitch yaw angles)."""
    t = scope.object_type(p.object)
    spec = scope.property_spec(t, p.property) if t is not None else None
    if spec is None:
        return None
    if spec.kind == "pose":
        return "length" if (p.component or 0) < 3 else "angle"
    return spec.dimension


def check_start_lengths(
    scope: Scope, world: dict[str, WorldObject], starts: list[StartChoice]
) -> None:
    """The task has one robot: every start configuration (an object with `joints` that an
    object refers to, or that a start choice lists) has as many joint values as the first
    (E613, at the offending `joints`). The robot's own joint count is the runtime's check."""
    configs: list[str] = []
    for o in world.values():
        for v in o.properties.values():
            if isinstance(v, RefValue):
                configs.append(v.object)
    for s in starts:
        configs.extend([*s.known, *s.unknown])
    first: tuple[str, int] | None = None
    seen: set[str] = set()
    for name in configs:
        config = world.get(name)
        joints = config.properties.get("joints") if config is not None else None
        if name in seen or not isinstance(joints, VectorValue):
            continue
        seen.add(name)
        n = len(joints.values)
        if first is None:
            first = (name, n)
        elif n != first[1]:
            decl = scope.objects.get(name)
            assert decl is not None
            span = next(a.value.span for a in decl.node.properties if a.name.text == "joints")
            scope.bag.error(
                "E613",
                f"start configuration '{name}' has {n} joint values, but '{first[0]}' has "
                f"{first[1]}",
                decl.file,
                span,
                "every start configuration of a task is one of the same robot",
            )
