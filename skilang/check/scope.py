"""The global namespaces of a program (all loaded modules share one), with duplicate checks."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from skilang import ast
from skilang.check.quantities import Ctx
from skilang.diagnostics import DiagnosticBag
from skilang.model import PropertySpec, SourceRef

N = TypeVar("N", bound=ast.Node)

#: Property kinds that are not types: dimensions (see `skilang.units.NAMED_DIMS`) and these.
SPECIAL_KINDS = {"string", "pose", "any"}


@dataclass(slots=True)  # one per declaration: a world of 100k objects has 100k of them
class Decl(Generic[N]):
    node: N
    file: str

    def source(self) -> SourceRef:
        span = self.node.span  # a parsed position: built without validating it (`trusted`)
        return ast.trusted(SourceRef, {"file": self.file, "line": span.line, "column": span.column})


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


_UNKNOWN = object()  # not memoised yet (a memoised None: no type declares the property)


@dataclass
class _Walk:
    """A walk up a type chain: the types passed, the type where a memo took over (or None),
    and the index in `path` where a cycle starts (or -1)."""

    path: list[str]
    stop: str | None
    cycle: int


@dataclass
class _Hierarchy:
    """The type hierarchy, indexed once (after `collect`) for constant-time queries.

    The types whose parent chain ends (at a root, or at an undeclared parent name) form a
    forest; each of its nodes gets a pre-order interval, so that `a` is a subtype of `b` iff
    `b`'s interval contains `a`'s. Types on or behind a cycle stay outside (`cyclic`)."""

    size: int
    parent: dict[str, str | None]
    interval: dict[str, tuple[int, int]]
    cyclic: set[str]
    #: the members of each cycle of the hierarchy (the types that inherit from themselves)
    on_cycle: set[str]
    #: each cycle once, its members in parent order from the one declared first (which the
    #: one diagnostic of the cycle names)
    cycles: list[list[str]] = field(default_factory=list)

    @classmethod
    def build(cls, types: Table[ast.TypeDecl]) -> _Hierarchy:
        parent = {
            name: d.node.parent.text if d.node.parent else None for name, d in types.items.items()
        }
        children: dict[str, list[str]] = {}
        roots: list[str] = []
        for name, p in parent.items():
            if p is None:
                roots.append(name)
            else:
                children.setdefault(p, []).append(name)
        roots.extend(p for p in children if p not in parent)  # undeclared parents
        interval: dict[str, tuple[int, int]] = {}
        clock = 0
        for root in roots:
            # iterative pre-order walk: a 10k-deep hierarchy must not hit the recursion limit
            stack: list[tuple[str, bool]] = [(root, False)]
            start: dict[str, int] = {}
            while stack:
                node, done = stack.pop()
                if done:
                    interval[node] = (start[node], clock)
                    continue
                start[node] = clock
                clock += 1
                stack.append((node, True))
                stack.extend((c, False) for c in children.get(node, ()))
        cyclic = {name for name in parent if name not in interval}
        on_cycle: set[str] = set()
        cycles: list[list[str]] = []
        settled: set[str] = set()
        order = {name: i for i, name in enumerate(parent)}  # declaration order
        for name in sorted(cyclic, key=order.__getitem__):
            # each walk stops at a settled type: linear over all of them, and each cycle is
            # found once, by the walk that enters it first
            path: list[str] = []
            index: dict[str, int] = {}
            current: str | None = name
            while current is not None and current not in settled and current not in index:
                index[current] = len(path)
                path.append(current)
                current = parent.get(current)
            if current is not None and current in index:
                cycle = path[index[current] :]
                first = min(range(len(cycle)), key=lambda i: order[cycle[i]])
                cycles.append(cycle[first:] + cycle[:first])
                on_cycle.update(cycle)
            settled.update(path)
        return cls(len(types.items), parent, interval, cyclic, on_cycle, cycles)

    def walk(self, type_name: str) -> list[str]:
        """The type, its parent, grandparent, ... (each once; an undeclared name ends it)."""
        chain: list[str] = []
        seen: set[str] = set()
        current: str | None = type_name
        while current is not None and current not in seen:
            chain.append(current)
            seen.add(current)
            current = self.parent.get(current)
        return chain

    def is_subtype(self, sub: str, sup: str) -> bool:
        if sub == sup:
            return True
        pos = self.interval.get(sub)
        if pos is None:
            return sub in self.cyclic and sup in self.walk(sub)
        other = self.interval.get(sup)
        return other is not None and other[0] <= pos[0] and pos[1] <= other[1]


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
    #: Objects with a property value in error (filled by `check_objects`): the physical checks
    #: skip them, so that one bad value is one diagnostic, not a cascade about its geometry.
    broken_objects: set[str] = field(default_factory=set)
    #: Checked property specifications by type and property name (filled by `check_types`).
    specs: dict[str, dict[str, PropertySpec]] = field(default_factory=dict)
    # Indexes of the declarations (which are complete after `collect`), built on first use;
    # every query below is then O(1) amortised instead of a walk up the type chain.
    _hierarchy: _Hierarchy | None = field(default=None, repr=False)
    #: (type, property) -> the nearest type along the chain that declares it
    _declaring: dict[tuple[str, str], str | None] = field(default_factory=dict, repr=False)
    _own: dict[str, dict[str, ast.PropertyDecl]] = field(default_factory=dict, repr=False)
    _broken_above: dict[str, bool] = field(default_factory=dict, repr=False)
    _ctxs: dict[str, Ctx] = field(default_factory=dict, repr=False)  # one per file

    def ctx(self, file: str) -> Ctx:
        ctx = self._ctxs.get(file)
        if ctx is None:
            ctx = self._ctxs[file] = Ctx(self.bag, file)
        return ctx

    def hierarchy(self) -> _Hierarchy:
        h = self._hierarchy
        if h is None or h.size != len(self.types.items):
            h = _Hierarchy.build(self.types)
            self._hierarchy = h
            self._declaring.clear()
            self._own.clear()
            self._broken_above.clear()
        return h

    def ancestors(self, type_name: str) -> list[str]:
        """The type, its parent, grandparent, ... (O(depth): for messages, not for queries)."""
        return self.hierarchy().walk(type_name)

    def inherits_from_itself(self, type_name: str) -> bool:
        """True when the type's parent chain leads back to it (a cycle)."""
        return type_name in self.hierarchy().on_cycle

    def type_cycles(self) -> list[list[str]]:
        """Each cycle of the type hierarchy once: its members in parent order, starting at the
        one declared first."""
        return self.hierarchy().cycles

    def _upward(self, type_name: str, known: dict[Any, Any], prop: str | None) -> _Walk:
        """The walk up from `type_name` until a type already in `known` (keyed by the type,
        or by (type, `prop`)), the end of the chain, or a type seen before (a cycle)."""
        parent = self.hierarchy().parent
        path: list[str] = []
        index: dict[str, int] = {}
        current: str | None = type_name
        while current is not None:
            if (current if prop is None else (current, prop)) in known:
                return _Walk(path, current, -1)
            if current in index:
                return _Walk(path, None, index[current])
            index[current] = len(path)
            path.append(current)
            current = parent.get(current)
        return _Walk(path, None, -1)

    def has_broken_ancestor(self, type_name: str) -> bool:
        """True when the type or one of its ancestors is in `broken_types`. Memoised along the
        chain: call it once `broken_types` holds every type broken by itself (adding a type
        this returned True for keeps the memo valid)."""
        memo = self._broken_above
        walk = self._upward(type_name, memo, None)
        path = walk.path
        found = memo[walk.stop] if walk.stop is not None else False
        if walk.cycle >= 0:  # every member of a cycle has the same ancestors: the cycle
            cycle = path[walk.cycle :]
            found = any(t in self.broken_types for t in cycle)
            memo.update(dict.fromkeys(cycle, found))
            path = path[: walk.cycle]
        for t in reversed(path):
            found = found or t in self.broken_types
            memo[t] = found
        return memo[type_name]

    def is_subtype(self, sub: str, sup: str) -> bool:
        if sub == sup:  # the usual case (what either branch below answers for it)
            return True
        if sub in self.broken_types or sup in self.broken_types:
            return True
        return self.hierarchy().is_subtype(sub, sup)

    def object_type(self, name: str) -> str | None:
        decl = self.objects.get(name)
        return decl.node.type.text if decl else None

    def _own_properties(self, type_name: str) -> dict[str, ast.PropertyDecl]:
        own = self._own.get(type_name)
        if own is None:
            decl = self.types.get(type_name)
            own = {}
            for p in decl.node.properties if decl is not None else []:
                own.setdefault(p.name.text, p)  # the first, as a scan would find it
            self._own[type_name] = own
        return own

    def _nearest(self, type_name: str, prop: str) -> str | None:
        """The nearest type along `type_name`'s chain (itself included) that declares `prop`;
        memoised for every type of the walk, so that all the objects of a deep hierarchy cost
        O(depth) once per property, not once per object."""
        self.hierarchy()  # clears the memo when the declarations changed
        memo = self._declaring
        known = memo.get((type_name, prop), _UNKNOWN)
        if known is not _UNKNOWN:  # every object after the first of its type
            return known  # type: ignore[return-value]
        walk = self._upward(type_name, memo, prop)
        path = walk.path
        found = memo[(walk.stop, prop)] if walk.stop is not None else None
        if walk.cycle >= 0:  # on a cycle the nearest depends on where the walk starts
            cycle = path[walk.cycle :]
            for i, t in enumerate(cycle):
                memo[(t, prop)] = next(
                    (c for c in (*cycle[i:], *cycle[:i]) if prop in self._own_properties(c)),
                    None,
                )
            found = memo[(cycle[0], prop)]
            path = path[: walk.cycle]
        for t in reversed(path):
            if prop in self._own_properties(t):
                found = t
            memo[(t, prop)] = found
        return memo[(type_name, prop)]

    def _declaring_types(self, type_name: str, prop: str) -> Iterator[str]:
        """The types along the chain that declare `prop`, nearest first."""
        parent = self.hierarchy().parent
        seen: set[str] = set()
        current = self._nearest(type_name, prop)
        while current is not None and current not in seen:
            yield current
            seen.add(current)
            above = parent.get(current)
            current = self._nearest(above, prop) if above is not None else None

    def property_decl(self, type_name: str, prop: str) -> ast.PropertyDecl | None:
        nearest = self._nearest(type_name, prop)  # the first of `_declaring_types`
        return self._own_properties(nearest)[prop] if nearest is not None else None

    def property_spec(self, type_name: str, prop: str) -> PropertySpec | None:
        """The checked spec of a property, inherited along the type chain (specs exist only
        for declared properties, so only the declaring types need looking at)."""
        nearest = self._nearest(type_name, prop)
        if nearest is None:
            return None
        spec = self.specs.get(nearest, {}).get(prop)
        if spec is not None:  # the usual case, without walking further
            return spec
        for t in self._declaring_types(type_name, prop):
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
