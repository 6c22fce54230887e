"""Property declarations of types and property values of objects."""

from __future__ import annotations

from typing import TYPE_CHECKING

from skilang import ast
from skilang.check.quantities import to_si, vector_to_si
from skilang.model import (
    PoseValue,
    PropertySpec,
    PropertyValue,
    RefValue,
    ScalarValue,
    StringValue,
    VectorValue,
)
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
    elif kind in _SPECIAL or kind in scope.types:
        if size is not None:
            scope.bag.error("E306", f"'{kind}' properties cannot be vectors", file, prop.kind.span)
            return None
        if kind in ("string", "pose"):
            spec = PropertySpec(name=prop.name.text, kind=kind)
        else:
            spec = PropertySpec(
                name=prop.name.text, kind="ref", ref_type=None if kind == "any" else kind
            )
    else:
        kinds = ", ".join([*NAMED_DIMS, *_SPECIAL])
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


def describe_kind(spec: PropertySpec) -> str:
    if spec.kind == "ref":
        return f"a reference to a {spec.ref_type or 'object'}"
    if spec.dimension is not None:
        if spec.size is None:
            return f"a {spec.dimension}"
        n = "" if spec.size < 0 else f"{spec.size} "
        return f"a vector of {n}{spec.dimension} values"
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
            return None if v is None else ScalarValue(value=v, unit=si_unit(dim))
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
        vs = vector_to_si(ctx, value, dim, what)
        return None if vs is None else VectorValue(values=vs, unit=si_unit(dim))
    if spec.kind == "pose":
        return _pose(scope, value, file, what, mismatch)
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
