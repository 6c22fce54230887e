"""Export a `TreeSpec` as BehaviorTree.CPP v4 XML.

Composites map to the built-in nodes (`Sequence`, `ReactiveSequence`, `Fallback`,
`ReactiveFallback`, `Parallel` with `success_count` / `failure_count`); leaves become custom
nodes: one ID per skill (`go_to_linear` -> `GoToLinear`) plus `CheckConditions` (a Condition)
and `ApplyEffects` (an Action). Ports are attributes: objects and fixed parameter values are
literals, learnable parameters `{skill.param}` blackboard references. BT.CPP rejects unknown IDs
and undeclared ports, so a `<TreeNodesModel>` declares every leaf ID with every port it uses.

Conditions and atoms are written as in the task language (`not at(arm, home)`), several
separated by `; `.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from skilang.bt.spec import (
    ApplyEffectsNode,
    CheckConditionsNode,
    ParallelNode,
    ParameterBinding,
    RunSkillNode,
    SelectorNode,
    SequenceNode,
    TreeSpec,
)

CHECK_ID = "CheckConditions"
EFFECTS_ID = "ApplyEffects"
LIST_SEPARATOR = "; "

# Built-in node IDs of BehaviorTree.CPP v4 a skill's ID must not shadow.
BUILTIN_IDS = frozenset(
    {
        "AlwaysFailure",
        "AlwaysSuccess",
        "Delay",
        "Fallback",
        "ForceFailure",
        "ForceSuccess",
        "IfThenElse",
        "Inverter",
        "KeepRunningUntilFailure",
        "LoopBool",
        "LoopDouble",
        "LoopInt",
        "LoopString",
        "Parallel",
        "ParallelAll",
        "Precondition",
        "ReactiveFallback",
        "ReactiveSequence",
        "Repeat",
        "RetryUntilSuccessful",
        "RunOnce",
        "Script",
        "ScriptCondition",
        "Sequence",
        "SequenceWithMemory",
        "SetBlackboard",
        "SkipUnlessUpdated",
        "Sleep",
        "SubTree",
        "Switch2",
        "Switch3",
        "Switch4",
        "Switch5",
        "Switch6",
        "Timeout",
        "UnsetBlackboard",
        "WaitValueUpdate",
        "WasEntryUpdated",
        "WhileDoElse",
    }
)
RESERVED_PORTS = frozenset({"ID", "name"})

_Ports = dict[str, str]  # port name -> description, in first-use order


class BtcppExportError(ValueError):
    """The tree cannot be expressed in BT.CPP (an ID or port name clash)."""


def skill_node_id(skill: str) -> str:
    """The BT.CPP node ID of a skill: its name in CamelCase (`go_to_linear` -> `GoToLinear`)."""
    return "".join(part[:1].upper() + part[1:] for part in skill.split("_") if part)


def to_btcpp_xml(spec: TreeSpec) -> str:
    """The tree as a pretty-printed BT.CPP v4 XML document (deterministic, ends in a newline)."""
    root = btcpp_element(spec)
    ET.indent(root, space="  ")
    body = ET.tostring(root, encoding="unicode")
    return f'<?xml version="1.0" encoding="UTF-8"?>\n{body}\n'


def btcpp_element(spec: TreeSpec) -> ET.Element:
    """The `<root>` element of the tree's BT.CPP v4 XML."""
    root = ET.Element("root", {"BTCPP_format": "4", "main_tree_to_execute": spec.name})
    tree = ET.SubElement(root, "BehaviorTree", {"ID": spec.name})
    models: dict[str, tuple[str, _Ports]] = {}
    skill_ids: dict[str, str] = {}
    _append(tree, spec.root, models, skill_ids)
    nodes_model = ET.SubElement(root, "TreeNodesModel")
    for node_id in sorted(models):
        category, ports = models[node_id]
        element = ET.SubElement(nodes_model, category, {"ID": node_id})
        for port, description in ports.items():
            ET.SubElement(element, "input_port", {"name": port}).text = description
    return root


_Composite = SequenceNode | SelectorNode | ParallelNode
_Leaf = CheckConditionsNode | RunSkillNode | ApplyEffectsNode


def _append(
    parent: ET.Element,
    node: _Composite | _Leaf,
    models: dict[str, tuple[str, _Ports]],
    skill_ids: dict[str, str],
) -> None:
    if isinstance(node, _Composite):
        element = ET.SubElement(parent, _composite_tag(node), _composite_attributes(node))
        for child in node.children:
            _append(element, child, models, skill_ids)
        return
    node_id, category, ports = _leaf_model(node, skill_ids)
    attributes = {"name": node.name}
    for port, (value, _description) in ports.items():
        if value is not None:
            attributes[port] = value
    ET.SubElement(parent, node_id, attributes)
    known = models.setdefault(node_id, (category, {}))[1]
    for port, (_value, description) in ports.items():
        known.setdefault(port, description)


def _composite_tag(node: _Composite) -> str:
    if isinstance(node, SequenceNode):
        return "Sequence" if node.memory else "ReactiveSequence"
    if isinstance(node, SelectorNode):
        return "Fallback" if node.memory else "ReactiveFallback"
    return "Parallel"


def _composite_attributes(node: _Composite) -> dict[str, str]:
    attributes = {"name": node.name}
    if isinstance(node, ParallelNode):
        success = len(node.children) if node.policy == "success_on_all" else 1
        attributes["success_count"] = str(success)
        attributes["failure_count"] = "1"
    return attributes


def _leaf_model(
    node: _Leaf, skill_ids: dict[str, str]
) -> tuple[str, str, dict[str, tuple[str | None, str]]]:
    """The leaf's node ID, its category (Action/Condition) and its ports (value, description)."""
    if isinstance(node, CheckConditionsNode):
        ports: dict[str, tuple[str | None, str]] = {
            "role": (node.role, "pre: check the world model; post: ask the observer"),
            "conditions": (
                LIST_SEPARATOR.join(c.text() for c in node.conditions),
                "ground conditions, separated by '; '",
            ),
        }
        if node.observer is not None:
            ports["observer"] = (node.observer, "name of the skill node that observes")
        return CHECK_ID, "Condition", ports
    if isinstance(node, ApplyEffectsNode):
        return (
            EFFECTS_ID,
            "Action",
            {
                "add": (
                    LIST_SEPARATOR.join(a.text() for a in node.add),
                    "atoms to add to the world model, separated by '; '",
                ),
                "delete": (
                    LIST_SEPARATOR.join(a.text() for a in node.delete),
                    "atoms to delete from the world model, separated by '; '",
                ),
            },
        )
    return _skill_id(node.skill, skill_ids), "Action", _skill_ports(node)


def _skill_id(skill: str, skill_ids: dict[str, str]) -> str:
    node_id = skill_node_id(skill)
    if node_id in BUILTIN_IDS or node_id in (CHECK_ID, EFFECTS_ID):
        raise BtcppExportError(
            f"skill '{skill}' would get the BT.CPP node ID '{node_id}', which is taken by a "
            "built-in node"
        )
    other = skill_ids.setdefault(node_id, skill)
    if other != skill:
        raise BtcppExportError(
            f"skills '{other}' and '{skill}' would both get the BT.CPP node ID '{node_id}'"
        )
    return node_id


def _skill_ports(node: RunSkillNode) -> dict[str, tuple[str | None, str]]:
    ports: dict[str, tuple[str | None, str]] = {}
    for arg, obj in node.args.items():
        ports[_port_name(node, arg)] = (obj, "world object")
    for p in node.parameters:
        name = _port_name(node, p.name)
        if name in ports:
            raise BtcppExportError(
                f"skill '{node.skill}' has a typed parameter and a skill parameter both named "
                f"'{name}'; BT.CPP ports must be unique"
            )
        ports[name] = (_parameter_value(p), _parameter_description(p))
    return ports


def _port_name(node: RunSkillNode, name: str) -> str:
    if name in RESERVED_PORTS or name.startswith("_"):
        raise BtcppExportError(
            f"skill '{node.skill}' has a parameter named '{name}', a reserved BT.CPP port name"
        )
    return name


def _parameter_value(p: ParameterBinding) -> str | None:
    if p.learnable:
        return f"{{{p.key}}}"
    return None if p.value is None else format_value(p.value, p.type)


def _parameter_description(p: ParameterBinding) -> str:
    unit = "" if p.unit == "1" or p.type == "choice" else f" [{p.unit}]"
    if not p.learnable:
        return f"{p.type}{unit}"
    default = "" if p.value is None else f", default {format_value(p.value, p.type)}"
    return f"learnable {p.type}{unit}: blackboard entry {p.key}{default}"


def format_value(value: int | float | str, type_: str) -> str:
    """A parameter value as a BT.CPP literal: ints without a fraction, reals round-trip."""
    if isinstance(value, str):
        return value
    if type_ == "int":
        return str(round(value))
    return repr(float(value))
