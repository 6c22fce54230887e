"""Property declarations of types and property values of objects."""

from __future__ import annotations

from typing import TYPE_CHECKING

from skilang import ast
from skilang.check.geometry import PLAUSIBLE
from skilang.check.quantities import to_si, vector_to_si
from skilang.model import (
    Bounds,
    PoseValue,
    PropertySpec,
    PropertyValue,
    RefValue,
    ScalarValue,
    StringValue,
    VectorValue,
)
from skilang.schema import PLUGIN_FAMILIES, plugin_names
from skilang.units import NAMED_DIMS, si_unit

if TYPE_CHECKING:
    from skilang.check.scope import Scope

_SPECIAL = ("string", "pose", "any")


def property_spec(scope: Scope, prop: ast.PropertyDecl, file: str) -> PropertySpec | None:
    kind = prop.kind.name.text
    size: int | None = None
    if prop.kind.is_vector:
        size = prop.kind.size
        if size == -2:
            scope.bag.error(
                "E306", "a vector size must be a non-negative integer", file, prop.kind.span
            )
            return None
    if kind in NAMED_DIMS:
        spec = PropertySpec(name=prop.name.text, kind=kind, dimension=kind, size=size)
        if prop.bounds:
            bounds = _bounds(scope, prop, file)
            if bounds is None:
                return None
            spec = spec.model_copy(update={"bounds": bounds})
    elif kind in _SPECIAL or kind in PLUGIN_FAMILIES or kind in scope.types:
        if size is not None:
            scope.bag.error("E306", f"'{kind}' properties cannot be vectors", file, prop.kind.span)
            return None
        if prop.bounds:
            scope.bag.error(
                "E311",
                f"only quantities have bounds; '{prop.name.text}' is {kind}",
                file,
                prop.bounds[0].span,
            )
            return None
        if kind in ("string", "pose") or kind in PLUGIN_FAMILIES:
            spec = PropertySpec(name=prop.name.text, kind=kind)
        else:
            spec = PropertySpec(
                name=prop.name.text, kind="ref", ref_type=None if kind == "any" else kind
            )
    else:
        kinds = ", ".join([*NAMED_DIMS, *_SPECIAL, *PLUGIN_FAMILIES])
        scope.bag.error(
            "E305",
            f"unknown property kind '{kind}'",
            file,
            prop.kind.name.span,
            f"a property kind is a quantity ({kinds}) or a declared type",
        )
        return None
    if prop.default is not None:
        default = property_value(scope, spec, prop.default, file, f"the default of '{spec.name}'")
        if default is None:
            return None
        spec = spec.model_copy(update={"default": default})
    return spec


def _bounds(scope: Scope, prop: ast.PropertyDecl, file: str) -> Bounds | None:
    """The checked bounds of a quantity property (SI), or None after an error (E311)."""
    ctx = scope.ctx(file)
    dim = NAMED_DIMS[prop.kind.name.text]
    what = f"the bound of '{prop.name.text}'"
    low: tuple[float, bool] | None = None
    high: tuple[float, bool] | None = None
    for b in prop.bounds:
        # zero needs no unit: `radius: length > 0`
        v = to_si(ctx, b.value, dim, what, b.unit, b.unit_span, bare_ok=b.value.value == 0)
        if v is None:
            return None
        lower = b.op in (">", ">=")
        if (low if lower else high) is not None:
            scope.bag.error(
                "E311",
                f"'{prop.name.text}' has two {'lower' if lower else 'upper'} bounds",
                file,
                b.span,
                "write at most one lower and one upper bound: `> 0 <= 5 mm`",
            )
            return None
        if lower:
            low = (v, b.op == ">")
        else:
            high = (v, b.op == "<")
    bounds = Bounds(
        low=low[0] if low else None,
        high=high[0] if high else None,
        low_open=bool(low and low[1]),
        high_open=bool(high and high[1]),
    )
    if low and high and (low[0] > high[0] or (low[0] == high[0] and (low[1] or high[1]))):
        scope.bag.error(
            "E311",
            f"the bounds of '{prop.name.text}' admit no value",
            file,
            prop.bounds[0].span,
        )
        return None
    return bounds


def check_ranges(
    scope: Scope,
    spec: PropertySpec,
    values: list[float],
    spans: list[ast.Span],
    file: str,
    what: str,
) -> bool:
    """Reports the first value outside the property's declared bounds (E310), else the first
    outside the plausible bounds of its dimension (E614: a mass in (0, 1000] kg,
    `skilang.check.geometry.PLAUSIBLE`, whatever the type declares); True when all are in."""
    if spec.dimension is None:
        return True
    unit = si_unit(NAMED_DIMS[spec.dimension])
    declared = spec.bounds
    if declared is not None and (out := _first_outside(spec, declared, values)) is not None:
        i, v, where = out
        got = f"{v:.12g}" + ("" if unit == "1" else f" {unit}")
        scope.bag.error(
            "E310",
            f"{what}{where} must be {declared.text(unit)}, got {got}",
            file,
            spans[i],
            f"its type declares `{spec.name}: ... {declared.text(unit)}`",
        )
        return False
    plausible = PLAUSIBLE.get(spec.dimension)
    if plausible is not None and (out := _first_outside(spec, plausible, values)) is not None:
        i, v, where = out
        scope.bag.error(
            "E614",
            f"{what}{where} is {v:.6g} {unit}: a {spec.dimension} must be {plausible.text(unit)}",
            file,
            spans[i],
            f"the plausible values of a {spec.dimension} (docs/language.md, physical checks)",
        )
        return False
    return True


def _first_outside(
    spec: PropertySpec, bounds: Bounds, values: list[float]
) -> tuple[int, float, str] | None:
    """The first value outside `bounds`: (index, value, " (component N)" for a vector, else
    ""); None when all are in."""
    for i, v in enumerate(values):
        if not bounds.contains(v):
            return i, v, f" (component {i + 1})" if spec.size is not None else ""
    return None


def describe_kind(spec: PropertySpec) -> str:
    if spec.kind == "ref":
        return f"a reference to a {spec.ref_type or 'object'}"
    if spec.dimension is not None:
        if spec.size is None:
            return f"a {spec.dimension}"
        n = "" if spec.size < 0 else f"{spec.size} "
        return f"a vector of {n}{spec.dimension} values"
    family = PLUGIN_FAMILIES.get(spec.kind)
    if family is not None:
        return f"the name of an installed {family.what} (a string or a name)"
    return {"string": "a string", "pose": "a pose: (x, y, z) m [rpy (r, p, y) deg]"}[spec.kind]


def property_value(
    scope: Scope, spec: PropertySpec, value: ast.Value, file: str, what: str
) -> PropertyValue | None:
    ctx = scope.ctx(file)

    def mismatch() -> None:
        scope.bag.error("E304", f"{what} is {describe_kind(spec)}", file, value.span)

    if spec.dimension is not None:
        dim = NAMED_DIMS[spec.dimension]
        if spec.size is None:
            if not isinstance(value, ast.Number):
                mismatch()
                return None
            v = to_si(ctx, value, dim, what)
            if v is None or not check_ranges(scope, spec, [v], [value.span], file, what):
                return None
            # a checked number: built without validating it again (`ast.trusted`)
            return ast.trusted(
                ScalarValue, {"kind": "scalar", "value": float(v), "unit": si_unit(dim)}
            )
        if not isinstance(value, ast.Vector):
            mismatch()
            return None
        if spec.size >= 0 and len(value.items) != spec.size:
            scope.bag.error(
                "E304",
                f"{what} takes {spec.size} values, {len(value.items)} given",
                file,
                value.span,
            )
            return None
        if spec.size < 0 and len(value.items) == 1:
            # one value where any length is declared reads like a scalar to broadcast
            scope.bag.error(
                "E304",
                f"{what} is a vector: (" + value.items[0].text + ") is one value; write every "
                "component",
                file,
                value.span,
                f"a property of exactly one value is declared `{spec.name}: {spec.dimension}[1]`",
            )
            return None
        vs = vector_to_si(ctx, value, dim, what)
        spans = [i.span for i in value.items]
        if vs is None or not check_ranges(scope, spec, vs, spans, file, what):
            return None
        return VectorValue(values=vs, unit=si_unit(dim))
    if spec.kind == "pose":
        return _pose(scope, value, file, what, mismatch)
    family = PLUGIN_FAMILIES.get(spec.kind)
    if family is not None:
        if isinstance(value, ast.StringValue):
            name = value.text
        elif isinstance(value, ast.NameValue):
            name = value.name.text
        else:
            mismatch()
            return None
        known = plugin_names(family.group)
        if name not in known:
            shown = name if len(name) <= 60 else name[:57] + "..."
            scope.bag.error(
                "E312",
                f"{what} names no installed {family.what}: {shown!r}",
                file,
                value.span,
                f"installed {family.what}s (entry-point group '{family.group}'): "
                + ", ".join(known)
                if known
                else f"no {family.what} is installed (entry-point group '{family.group}' is "
                "empty: is skilang installed, `pip install -e .`?)",
            )
            return None
        return StringValue(value=name)
    if spec.kind == "string":
        if not isinstance(value, ast.StringValue):
            mismatch()
            return None
        return StringValue(value=value.text)
    # a reference
    if not isinstance(value, ast.NameValue):
        mismatch()
        return None
    target = value.name.text
    t = scope.object_type(target)
    if t is None:
        scope.bag.error("E204", f"unknown object '{target}' in {what}", file, value.span)
        return None
    if spec.ref_type is not None and not scope.is_subtype(t, spec.ref_type):
        scope.bag.error(
            "E301", f"'{target}' is a {t}, but {what} takes a {spec.ref_type}", file, value.span
        )
        return None
    return RefValue(object=target)


def _pose(
    scope: Scope, value: ast.Value, file: str, what: str, mismatch: object
) -> PoseValue | None:
    ctx = scope.ctx(file)
    if isinstance(value, ast.Vector):
        position, rpy = value, None
    elif isinstance(value, ast.PoseValue):
        position, rpy = value.position, value.rpy
    else:
        mismatch()  # type: ignore[operator]
        return None
    ok = True
    if len(position.items) != 3:
        scope.bag.error(
            "E304", f"the position of {what} takes 3 values (x, y, z)", file, position.span
        )
        ok = False
    if rpy is not None and len(rpy.items) != 3:
        scope.bag.error(
            "E304", f"the orientation of {what} takes 3 angles (roll, pitch, yaw)", file, rpy.span
        )
        ok = False
    if not ok:
        return None
    p = vector_to_si(ctx, position, NAMED_DIMS["length"], f"the position of {what}")
    r = (
        [0.0, 0.0, 0.0]
        if rpy is None
        else vector_to_si(ctx, rpy, NAMED_DIMS["angle"], f"the orientation of {what}")
    )
    if p is None or r is None:
        return None
    return PoseValue(position=(p[0], p[1], p[2]), rpy=(r[0], r[1], r[2]))
