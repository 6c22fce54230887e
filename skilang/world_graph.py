"""The world model as a graph, queryable by the runtime and by the behaviour tree.

Objects are nodes (attributes: `type`, `properties`); each fact is a labelled edge. A binary
fact `p(a, b)` is an edge a -> b with key `p`; a unary fact `p(a)` is a self-loop; a fact of
higher arity becomes a node of its own (`kind='fact'`) with edges to its arguments, labelled
by position. The type hierarchy is a separate DAG (child -> parent).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import networkx as nx

if TYPE_CHECKING:
    from skilang.model import TaskModel


class WorldGraph:
    def __init__(self, graph: nx.MultiDiGraph[str], types: nx.DiGraph[str]) -> None:
        self.graph = graph
        self.types = types
        self._facts: set[tuple[str, ...]] = set()
        self._above: dict[str, set[str]] = {}

    @classmethod
    def from_task(cls, task: TaskModel) -> WorldGraph:
        types: nx.DiGraph[str] = nx.DiGraph()
        for t in task.types:
            types.add_node(t.name)
            if t.parent:
                types.add_edge(t.name, t.parent)
        g: nx.MultiDiGraph[str] = nx.MultiDiGraph()
        for obj in task.objects:
            g.add_node(obj.name, kind="object", type=obj.type, properties=dict(obj.properties))
        world = cls(g, types)
        for fact in task.facts:
            world.add_fact(fact.predicate, *fact.args)
        return world

    # ---- facts ------------------------------------------------------------------------
    def holds(self, predicate: str, *args: str) -> bool:
        return (predicate, *args) in self._facts

    def add_fact(self, predicate: str, *args: str) -> None:
        key = (predicate, *args)
        if key in self._facts:
            return
        self._facts.add(key)
        if len(args) == 2:
            self.graph.add_edge(args[0], args[1], key=predicate)
        elif len(args) == 1:
            self.graph.add_edge(args[0], args[0], key=predicate)
        else:
            node = _fact_node(predicate, args)
            self.graph.add_node(node, kind="fact", predicate=predicate)
            for i, a in enumerate(args):
                self.graph.add_edge(node, a, key=f"arg{i}")

    def remove_fact(self, predicate: str, *args: str) -> None:
        key = (predicate, *args)
        if key not in self._facts:
            return
        self._facts.discard(key)
        if len(args) == 2:
            self.graph.remove_edge(args[0], args[1], key=predicate)
        elif len(args) == 1:
            self.graph.remove_edge(args[0], args[0], key=predicate)
        else:
            self.graph.remove_node(_fact_node(predicate, args))

    def facts(self) -> list[tuple[str, ...]]:
        return sorted(self._facts)

    # ---- objects ----------------------------------------------------------------------
    def type_of(self, obj: str) -> str:
        return str(self.graph.nodes[obj]["type"])

    def _supertypes(self, type_name: str) -> set[str]:
        """The type and its ancestors, found once per type (the hierarchy never changes)."""
        found = self._above.get(type_name)
        if found is None:
            found = {type_name}
            if type_name in self.types:
                found |= nx.descendants(self.types, type_name)
            self._above[type_name] = found
        return found

    def is_a(self, obj: str, type_name: str) -> bool:
        return type_name in self._supertypes(self.type_of(obj))

    def objects_of_type(self, type_name: str) -> list[str]:
        return sorted(
            n
            for n, d in self.graph.nodes(data=True)
            if d.get("kind") == "object" and type_name in self._supertypes(str(d["type"]))
        )

    def properties(self, obj: str) -> dict[str, Any]:
        return dict(self.graph.nodes[obj]["properties"])

    def related(self, obj: str, predicate: str) -> list[str]:
        """Objects `o` with `predicate(obj, o)` holding (binary facts)."""
        return sorted(
            v for _, v, k in self.graph.out_edges(obj, keys=True) if k == predicate and v != obj
        )


def _fact_node(predicate: str, args: tuple[str, ...]) -> str:
    return f"{predicate}({','.join(args)})"
