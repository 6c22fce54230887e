"""Checks the world block (objects, their properties, facts) and the goal."""

from __future__ import annotations

from skilang import ast
from skilang.check.declarations import (
    check_atom_against_predicate,
    check_ground_comparison,
    check_type_name,
    condition_of,
)
from skilang.check.properties import property_value
from skilang.check.scope import Scope
from skilang.model import (
    EQUALITY,
    Atom,
    Condition,
    PropertySpec,
    PropertyValue,
    RefValue,
    WorldObject,
)

#: How the runtime places an object (runtime/world.py): its own `pose`, else its `position`,
#: else its `offset` in the frame of the object it is `relative_to`.
POSITION_PROPERTIES = ("pose", "position")
RELATIVE_TO = "relative_to"


def check_objects(scope: Scope) -> list[WorldObject]:
    out: list[WorldObject] = []
    #: (type, property) -> its declaration and checked spec, looked up once per type
    declared: dict[tuple[str, str], tuple[ast.PropertyDecl | None, PropertySpec | None]] = {}
    #: (type, property, number as written, its unit) -> its checked value
    numbers: dict[tuple[str, str, str, str | None], PropertyValue] = {}
    for name, decl in scope.objects.items.items():
        node = decl.node
        type_name = node.type.text
        if type_name not in scope.types and not check_type_name(
            scope,
            node.type,
            decl.file,
            f"object '{name}'",  # the message only when needed
        ):
            continue
        props: dict[str, PropertyValue] = {}
        for assign in node.properties:
            pname = assign.name.text
            if pname in props:
                scope.bag.error(
                    "E201",
                    f"property '{pname}' of '{name}' is set twice",
                    decl.file,
                    assign.name.span,
                )
                scope.broken_objects.add(name)
                continue
            found = declared.get((type_name, pname))
            if found is None:
                pdecl = scope.property_decl(type_name, pname)
                spec = scope.property_spec(type_name, pname) if pdecl is not None else None
                found = declared[(type_name, pname)] = (pdecl, spec)
            pdecl, spec = found
            if pdecl is None:
                known = ", ".join(scope.property_names(type_name)) or "none"
                scope.bag.error(
                    "E303",
                    f"type '{type_name}' has no property '{pname}'",
                    decl.file,
                    assign.name.span,
                    f"properties of {type_name}: {known}",
                )
                scope.broken_objects.add(name)
                continue
            if spec is None:
                scope.broken_objects.add(name)
                continue  # its declaration is broken and was reported there
            written = assign.value
            key = None
            if isinstance(written, ast.Number):
                # The same number for the same property is the same value: checked once
                # (a value with an error is never kept, so each occurrence reports its own).
                key = (type_name, pname, written.text, written.unit)
                value = numbers.get(key)
                if value is not None:
                    props[pname] = value
                    continue
            value = property_value(
                scope, spec, written, decl.file, f"property '{pname}' of '{name}'"
            )
            if value is None:
                scope.broken_objects.add(name)
            else:
                props[pname] = value
                if key is not None:
                    numbers[key] = value  # immutable (frozen, no list): shared by the objects
        # checked values: built without validating them again (`ast.trusted`)
        out.append(
            ast.trusted(
                WorldObject,
                {
                    "name": name,
                    "type": type_name,
                    "properties": dict(sorted(props.items())) if len(props) > 1 else props,
                    "source": decl.source(),
                },
            )
        )
    out.sort(key=lambda o: o.name)
    check_positions(scope, out)
    return out


def _default(scope: Scope, type_name: str, prop: str) -> PropertyValue | None:
    """The type's default value of `prop` (None: none, or no such property)."""
    spec = scope.property_spec(type_name, prop)
    return spec.default if spec is not None else None


def _reference_span(scope: Scope, name: str) -> tuple[str, ast.Span]:
    decl = scope.objects.get(name)
    assert decl is not None
    for a in decl.node.properties:
        if a.name.text == RELATIVE_TO:
            return decl.file, a.value.span
    return decl.file, decl.node.span  # the reference is its type's default


def check_positions(scope: Scope, objects: list[WorldObject]) -> None:
    """Every object placed `relative_to` another must end, through the chain of references,
    at an object with a position: a cycle is E611, a chain ending at an object without a
    position (and without a reference) is E612. Linear: each object is walked once."""
    parent: dict[str, str] = {}  # the object it is relative to, for those without a position
    #: settled: whether it resolves to a position (an object with one of its own is not here)
    placed: dict[str, bool] = {}
    names: set[str] | None = None  # the objects, once a reference needs them
    #: type -> (whether its defaults give a position, its default reference)
    defaults: dict[str, tuple[bool, PropertyValue | None]] = {}
    for o in objects:
        d = defaults.get(o.type)
        if d is None:
            d = defaults[o.type] = (
                any(_default(scope, o.type, p) is not None for p in POSITION_PROPERTIES),
                _default(scope, o.type, RELATIVE_TO),
            )
        props = o.properties  # its own values (never None), else the type's defaults
        if d[0] or not props.keys().isdisjoint(POSITION_PROPERTIES):
            continue
        ref = props[RELATIVE_TO] if RELATIVE_TO in props else d[1]
        if isinstance(ref, RefValue):
            if names is None:
                names = {other.name for other in objects}
            if ref.object in names:
                parent[o.name] = ref.object
                continue
        placed[o.name] = False
    for start in parent:
        if start in placed:
            continue
        chain: list[str] = []
        on_chain: set[str] = set()
        current = start
        while current in parent and current not in placed and current not in on_chain:
            chain.append(current)
            on_chain.add(current)
            current = parent[current]
        if current in on_chain:
            cycle = chain[chain.index(current) :]
            file, span = _reference_span(scope, current)
            scope.bag.error(
                "E611",
                f"'{current}' is relative to itself: "
                + " -> ".join([*cycle, current])
                + f" (`{RELATIVE_TO}` references form a cycle)",
                file,
                span,
                "give one of them a pose or a position",
            )
            result = False
        else:
            result = placed.get(current, True)
            # only where the chain ends at an unplaced object, not at an already broken chain
            if not result and current not in parent:
                last = chain[-1]
                file, span = _reference_span(scope, last)
                scope.bag.error(
                    "E612",
                    f"'{last}' is relative to '{current}', which has no position",
                    file,
                    span,
                    f"give '{current}' a pose or a position, or place '{last}' relative to "
                    "an object that has one",
                )
        for name in chain:
            placed[name] = result


def _ground_atom(scope: Scope, atom: ast.Atom, file: str, where: str) -> bool:
    types: list[str | None] = []
    ok = True
    for arg in atom.args:
        t = scope.object_type(arg.text)
        if t is None:
            scope.bag.error("E204", f"unknown object '{arg.text}' in {where}", file, arg.span)
            ok = False
        types.append(t)
    return check_atom_against_predicate(scope, atom, file, types, where) and ok


def _signature(scope: Scope, predicate: str) -> list[str] | None:
    """The parameter types of a declared predicate when every one is a declared type (the
    facts of such a predicate can be checked by `check_facts`'s fast path), else None."""
    pdecl = scope.predicates.get(predicate)
    if pdecl is None:
        return None
    types = [p.type.text for p in pdecl.node.params]
    return types if all(t in scope.types for t in types) else None


def check_facts(scope: Scope, world: list[tuple[ast.WorldBlock, str]]) -> list[Atom]:
    facts: set[tuple[str, ...]] = set()
    objects = scope.objects.items
    is_subtype = scope.is_subtype
    signatures: dict[str, list[str] | None] = {}
    for block, file in world:
        for atom in block.facts:
            predicate = atom.predicate.text
            if predicate in signatures:
                signature = signatures[predicate]
            else:
                signature = signatures[predicate] = _signature(scope, predicate)
            names = [a.text for a in atom.args]
            # The usual fact (a declared predicate, every argument an object of its type)
            # passes every check of `_ground_atom`, which finds no error in it; any other goes
            # through `_ground_atom` and gets its diagnostics.
            if signature is not None and len(signature) == len(names):
                for name, param_type in zip(names, signature, strict=True):
                    obj = objects.get(name)
                    if obj is None:
                        break
                    t = obj.node.type.text
                    if t != param_type and not is_subtype(t, param_type):
                        break
                else:
                    facts.add((predicate, *names))
                    continue
            if _ground_atom(scope, atom, file, "a world fact"):
                facts.add((predicate, *names))
    # Sorted as the tuples would be (NUL is below every character of a name), but comparing
    # one string per fact; checked names: built without validating them again (`ast.trusted`).
    return [
        ast.trusted(Atom, {"predicate": f[0], "args": list(f[1:])})
        for f in sorted(facts, key="\0".join)
    ]


def check_goal(scope: Scope, goals: list[tuple[ast.GoalDecl, str]]) -> list[Condition]:
    out: list[Condition] = []
    for goal, file in goals:
        for lit in goal.literals:
            if lit.atom.predicate.text == EQUALITY:
                check_ground_comparison(scope, lit, file, "the goal")
            elif _ground_atom(scope, lit.atom, file, "the goal"):
                out.append(condition_of(lit))
    return out
