"""Checks the world block (objects, their properties, facts) and the goal."""

from __future__ import annotations

from skilang import ast
from skilang.check.declarations import check_atom_against_predicate, check_type_name, condition_of
from skilang.check.properties import property_value
from skilang.check.scope import Scope
from skilang.model import Atom, Condition, PropertyValue, WorldObject


def check_objects(scope: Scope) -> list[WorldObject]:
    out: list[WorldObject] = []
    for name, decl in scope.objects.items.items():
        node = decl.node
        if not check_type_name(scope, node.type, decl.file, f"object '{name}'"):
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
                continue
            pdecl = scope.property_decl(node.type.text, pname)
            if pdecl is None:
                known = ", ".join(scope.property_names(node.type.text)) or "none"
                scope.bag.error(
                    "E303",
                    f"type '{node.type.text}' has no property '{pname}'",
                    decl.file,
                    assign.name.span,
                    f"properties of {node.type.text}: {known}",
                )
                continue
            spec = scope.property_spec(node.type.text, pname)
            if spec is None:
                continue  # its declaration is broken and was reported there
            value = property_value(
                scope, spec, assign.value, decl.file, f"property '{pname}' of '{name}'"
            )
            if value is not None:
                props[pname] = value
        out.append(
            WorldObject(
                name=name,
                type=node.type.text,
                properties=dict(sorted(props.items())),
                source=decl.source(),
            )
        )
    return sorted(out, key=lambda o: o.name)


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


def check_facts(scope: Scope, world: list[tuple[ast.WorldBlock, str]]) -> list[Atom]:
    facts: set[tuple[str, ...]] = set()
    for block, file in world:
        for atom in block.facts:
            if _ground_atom(scope, atom, file, "a world fact"):
                facts.add((atom.predicate.text, *(a.text for a in atom.args)))
    return [Atom(predicate=f[0], args=list(f[1:])) for f in sorted(facts)]


def check_goal(scope: Scope, goals: list[tuple[ast.GoalDecl, str]]) -> list[Condition]:
    out: list[Condition] = []
    for goal, file in goals:
        for lit in goal.literals:
            if _ground_atom(scope, lit.atom, file, "the goal"):
                out.append(condition_of(lit))
    return out
