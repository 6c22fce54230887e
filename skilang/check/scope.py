"""The global namespaces of a program (all loaded modules share one), with duplicate checks."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Generic, TypeVar

from skilang import ast
from skilang.check.quantities import Ctx
from skilang.diagnostics import DiagnosticBag
from skilang.model import PropertySpec, SourceRef

N = TypeVar("N", bound=ast.Node)

#: Property kinds that are not types: dimensions (see `skilang.units.NAMED_DIMS`) and these.
SPECIAL_KINDS = {"string", "pose", "any"}


@dataclass
class Decl(Generic[N]):
    node: N
    file: str

    def source(self) -> SourceRef:
        return SourceRef(file=self.file, line=self.node.span.line, column=self.node.span.column)


@dataclass
class Table(Generic[N]):
    kind: str
    items: dict[str, Decl[N]] = field(default_factory=dict)

    def declare(self, name: ast.Name, node: N, file: str, bag: DiagnosticBag) -> bool:
        first = self.items.get(name.text)
        if first is not None:
            s = first.node.span
            bag.error(
                "E201",
                f"{self.kind} '{name.text}' is already declared",
                file,
                name.span,
                f"first declared at {first.file}:{s.line}:{s.column}",
            )
            return False
        self.items[name.text] = Decl(node, file)
        return True

    def get(self, name: str) -> Decl[N] | None:
        return self.items.get(name)

    def __contains__(self, name: str) -> bool:
        return name in self.items


@dataclass
class Scope:
    bag: DiagnosticBag
    types: Table[ast.TypeDecl] = field(default_factory=lambda: Table("type"))
    predicates: Table[ast.PredicateDecl] = field(default_factory=lambda: Table("predicate"))
    skills: Table[ast.SkillDecl] = field(default_factory=lambda: Table("skill"))
    objects: Table[ast.ObjectDecl] = field(default_factory=lambda: Table("object"))
    #: Types whose parent chain is broken or cyclic; subtype checks involving them are skipped
    #: so that one bad declaration does not cascade into many errors.
    broken_types: set[str] = field(default_factory=set)
    #: Checked property specifications by type and property name (filled by `check_types`).
    specs: dict[str, dict[str, PropertySpec]] = field(default_factory=dict)

    def ctx(self, file: str) -> Ctx:
        return Ctx(self.bag, file)

    def ancestors(self, type_name: str) -> list[str]:
        chain: list[str] = []
        current: str | None = type_name
        while current is not None and current not in chain:
            chain.append(current)
            decl = self.types.get(current)
            current = decl.node.parent.text if decl and decl.node.parent else None
        return chain

    def is_subtype(self, sub: str, sup: str) -> bool:
        if sub in self.broken_types or sup in self.broken_types:
            return True
        return sup in self.ancestors(sub)

    def object_type(self, name: str) -> str | None:
        decl = self.objects.get(name)
        return decl.node.type.text if decl else None

    def property_decl(self, type_name: str, prop: str) -> ast.PropertyDecl | None:
        for t in self.ancestors(type_name):
            decl = self.types.get(t)
            if decl is None:
                continue
            for p in decl.node.properties:
                if p.name.text == prop:
                    return p
        return None

    def property_spec(self, type_name: str, prop: str) -> PropertySpec | None:
        """The checked spec of a property, inherited along the type chain."""
        for t in self.ancestors(type_name):
            spec = self.specs.get(t, {}).get(prop)
            if spec is not None:
                return spec
        return None

    def property_names(self, type_name: str) -> list[str]:
        names: list[str] = []
        for t in self.ancestors(type_name):
            decl = self.types.get(t)
            if decl is not None:
                names.extend(p.name.text for p in decl.node.properties)
        return sorted(set(names))
