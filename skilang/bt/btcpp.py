"""Export a `TreeSpec` as BehaviorTree.CPP v4 XML.

Composites map to the built-in nodes (`Sequence`, `ReactiveSequence`, `Fallback`,
`ReactiveFallback`, `Parallel` with `success_count` / `failure_count`); leaves become custom
nodes: one ID per skill (`go_to_linear` -> `GoToLinear`, or `Skill_<name>` where that is no
usable ID: see `skill_node_ids`) plus `CheckConditions` (a Condition) and `ApplyEffects` (an
Action). Ports are attributes: objects and fixed parameter values are
literals, learnable parameters `{skill.param}` blackboard references, or, when the tree is
exported with learned values (`skilang export --xml`), those values as literals (SI numbers).
BT.CPP rejects unknown IDs and undeclared ports, so a `<TreeNodesModel>` declares every leaf ID
with every port it uses and the port's C++ type as BT.CPP writes it (`double` for a real, `int`,
`std::string` for objects, choices and condition lists), so that a program registering nodes
from the model gets typed ports and BT.CPP checks the literals against them
(tests/test_btcpp.py).

Conditions and atoms are written as in the task language (`not at(arm, home)`, `x != y`),
several separated by `; `. The document is well-formed XML for every tree of a checked task:
the checker refuses the port names BT.CPP or XML cannot take (`port_name_problem`), and
characters XML cannot hold (in a task's name) are replaced.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from typing import assert_never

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

#: The node IDs BehaviorTree.CPP 4.10 registers (src/bt_factory.cpp), the element names its XML
#: format gives a meaning (src/xml_parsing.cpp), and this exporter's own leaves: a skill's ID
#: must be none of them.
TAKEN_IDS = frozenset(
    {
        "AlwaysFailure",
        "AlwaysSuccess",
        "AsyncFallback",
        "AsyncSequence",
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
        "SequenceStar",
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
        "TryCatch",
        "UnsetBlackboard",
        "WaitValueUpdate",
        "WasEntryUpdated",
        "WhileDoElse",
        # elements of the XML format
        "Action",
        "BehaviorTree",
        "Condition",
        "Control",
        "Decorator",
        "Root",
        "TreeNodesModel",
        "include",
        "root",
        # this exporter's leaves
        CHECK_ID,
        EFFECTS_ID,
    }
)

#: Attributes BehaviorTree.CPP 4.10 reserves on every node (`IsReservedAttribute` in
#: src/basic_types.cpp: `name`, `ID`, `_autoremap` and the pre/post-condition scripts of
#: include/behaviortree_cpp/tree_node.h).
RESERVED_PORTS = frozenset(
    {
        "ID",
        "name",
        "_autoremap",
        "_failureIf",
        "_successIf",
        "_skipIf",
        "_while",
        "_onHalted",
        "_onFailure",
        "_onSuccess",
        "_post",
    }
)

#: What BT.CPP's `IsAllowedPortName` accepts (a letter first, none of ` <>&"'/\\:*?|.` nor
#: blanks), narrowed to ASCII: a port is also an XML attribute name.
_PORT_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]*")
_SKILL_ID = re.compile(r"[A-Za-z][A-Za-z0-9]*")


def port_name_problem(name: str) -> str | None:
    """Why `name` cannot be a port of a skill node (a skill argument or parameter), or None.

    BT.CPP 4.10 accepts a port name that starts with a letter, has no forbidden character and
    is not a reserved attribute; XML reserves names that start with `xml` (in any case:
    `xmlns` would declare a namespace)."""
    if name in RESERVED_PORTS:
        return f"BehaviorTree.CPP reserves the node attribute '{name}'"
    if not _PORT_NAME.fullmatch(name):
        return "BehaviorTree.CPP port names start with a letter"
    if name[:3].lower() == "xml":
        return "XML reserves names that start with 'xml'"
    return None


_Ports = dict[str, tuple[str, str]]  # port name -> (C++ type, description), first-use order
#: Learned values by blackboard key (`skill.param`), SI units.
Values = Mapping[str, int | float | str]

#: Characters XML 1.0 does not allow in a document (control characters, surrogates, ...).
_NOT_XML = re.compile("[^\t\n\r\u0020-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


class BtcppExportError(ValueError):
    """The tree cannot be expressed in BT.CPP (a port name `skilang check` refuses)."""


def skill_node_id(skill: str) -> str:
    """A skill's name in CamelCase (`go_to_linear` -> `GoToLinear`): its preferred node ID."""
    return "".join(part[:1].upper() + part[1:] for part in skill.split("_") if part)


def skill_node_ids(skills: Iterable[str]) -> dict[str, str]:
    """The BT.CPP node ID of each skill: its CamelCase name where that is a usable ID (a
    letter, then letters and digits; not taken by BT.CPP, its XML format or this exporter; not
    starting with `xml`; not the CamelCase name of another of `skills`), else `Skill_<name>`.

    The fallback holds an underscore, which no CamelCase name does, so the IDs are distinct
    and depend only on the set of skills."""
    names = sorted(set(skills))
    camel = {s: skill_node_id(s) for s in names}
    counts: dict[str, int] = {}
    for c in camel.values():
        counts[c] = counts.get(c, 0) + 1
    return {
        s: c
        if _SKILL_ID.fullmatch(c)
        and c not in TAKEN_IDS
        and c[:3].lower() != "xml"
        and counts[c] == 1
        else f"Skill_{s}"
        for s, c in camel.items()
    }


def to_btcpp_xml(spec: TreeSpec, values: Values | None = None) -> str:
    """The tree as a pretty-printed BT.CPP v4 XML document (deterministic, ends in a newline).

    `values` (blackboard key `skill.param` -> value, SI units): learned values written into the
    learnable ports as literals instead of blackboard references; a key no learnable parameter
    of the tree has raises BtcppExportError, a learnable parameter without a value keeps its
    blackboard reference. Without `values` the document is the untuned tree's."""
    root = btcpp_element(spec, values)
    ET.indent(root, space="  ")
    body = ET.tostring(root, encoding="unicode")
    return f'<?xml version="1.0" encoding="UTF-8"?>\n{body}\n'


def btcpp_element(spec: TreeSpec, values: Values | None = None) -> ET.Element:
    """The `<root>` element of the tree's BT.CPP v4 XML (`values`: as for `to_btcpp_xml`)."""
    if values is not None:
        learnable = {key for node in spec.run_nodes() for key in node.learnable.values()}
        unknown = sorted(set(values) - learnable)
        if unknown:
            raise BtcppExportError(
                f"no learnable parameter of the tree is named {', '.join(unknown)} (learnable: "
                f"{', '.join(sorted(learnable)) or 'none'})"
            )
    root = _element(None, "root", {"BTCPP_format": "4", "main_tree_to_execute": spec.name})
    tree = _element(root, "BehaviorTree", {"ID": spec.name})
    models: dict[str, tuple[str, _Ports]] = {}
    skill_ids = skill_node_ids(node.skill for node in spec.run_nodes())
    _append(tree, spec.root, models, skill_ids, values or {})
    nodes_model = _element(root, "TreeNodesModel", {})
    for node_id in sorted(models):
        category, ports = models[node_id]
        element = _element(nodes_model, category, {"ID": node_id})
        for port, (type_, description) in ports.items():
            port_element = _element(element, "input_port", {"name": port, "type": type_})
            port_element.text = _xml_text(description)
    return root


def _xml_text(value: str) -> str:
    """`value` with every character XML cannot hold replaced by U+FFFD (a task's name is its
    file's name, which may hold any character)."""
    return _NOT_XML.sub("\ufffd", value)


def _element(parent: ET.Element | None, tag: str, attributes: dict[str, str]) -> ET.Element:
    values = {k: _xml_text(v) for k, v in attributes.items()}
    if parent is None:
        return ET.Element(tag, values)
    return ET.SubElement(parent, tag, values)


_Composite = SequenceNode | SelectorNode | ParallelNode
_Leaf = CheckConditionsNode | RunSkillNode | ApplyEffectsNode


def _append(
    parent: ET.Element,
    node: _Composite | _Leaf,
    models: dict[str, tuple[str, _Ports]],
    skill_ids: dict[str, str],
    values: Values,
) -> None:
    if isinstance(node, _Composite):
        element = _element(parent, _composite_tag(node), _composite_attributes(node))
        for child in node.children:
            _append(element, child, models, skill_ids, values)
        return
    node_id, category, ports = _leaf_model(node, skill_ids, values)
    attributes = {"name": node.name}
    for port, (value, _description) in ports.items():
        if value is not None:
            attributes[port] = value
    _element(parent, node_id, attributes)
    known = models.setdefault(node_id, (category, {}))[1]
    for port, (_value, description) in ports.items():
        known.setdefault(port, (_port_type(node, port), description))


#: The C++ type of a skill parameter's port, by parameter type (objects are names: strings).
_PORT_TYPES = {"real": "double", "int": "int", "choice": "std::string"}


def _port_type(node: _Leaf, port: str) -> str:
    if isinstance(node, RunSkillNode):
        for p in node.parameters:
            if p.name == port:
                return _PORT_TYPES[p.type]
    return "std::string"


def _composite_tag(node: _Composite) -> str:
    match node:
        case SequenceNode():
            return "Sequence" if node.memory else "ReactiveSequence"
        case SelectorNode():
            return "Fallback" if node.memory else "ReactiveFallback"
        case ParallelNode():
            return "Parallel"
        case _:
            assert_never(node)


def _composite_attributes(node: _Composite) -> dict[str, str]:
    attributes = {"name": node.name}
    if isinstance(node, ParallelNode):
        success = len(node.children) if node.policy == "success_on_all" else 1
        attributes["success_count"] = str(success)
        attributes["failure_count"] = "1"
    return attributes


def _leaf_model(
    node: _Leaf, skill_ids: dict[str, str], values: Values
) -> tuple[str, str, dict[str, tuple[str | None, str]]]:
    """The leaf's node ID, its category (Action/Condition) and its ports (value, description)."""
    match node:
        case CheckConditionsNode():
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
        case ApplyEffectsNode():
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
        case RunSkillNode():
            return skill_ids[node.skill], "Action", _skill_ports(node, values)
        case _:
            assert_never(node)


def _skill_ports(node: RunSkillNode, values: Values) -> dict[str, tuple[str | None, str]]:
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
        ports[name] = (_parameter_value(p, values), _parameter_description(p, values))
    return ports


def _port_name(node: RunSkillNode, name: str) -> str:
    # `skilang check` refuses these names (E209, E201); a spec built by hand may still hold one.
    why = port_name_problem(name)
    if why is not None:
        raise BtcppExportError(f"skill '{node.skill}': '{name}' cannot be a port: {why}")
    return name


def _parameter_value(p: ParameterBinding, values: Values) -> str | None:
    if p.learnable and p.key is not None and p.key in values:
        return format_value(values[p.key], p.type)
    if p.learnable:
        return f"{{{p.key}}}"
    return None if p.value is None else format_value(p.value, p.type)


def _parameter_description(p: ParameterBinding, values: Values) -> str:
    unit = "" if p.unit == "1" or p.type == "choice" else f" [{p.unit}]"
    if not p.learnable:
        return f"{p.type}{unit}"
    default = "" if p.value is None else f", default {format_value(p.value, p.type)}"
    if p.key in values:
        return f"learnable {p.type}{unit}: the learned value of {p.key}{default}"
    return f"learnable {p.type}{unit}: blackboard entry {p.key}{default}"


def format_value(value: int | float | str, type_: str) -> str:
    """A parameter value as a BT.CPP literal: ints without a fraction, reals round-trip."""
    if isinstance(value, str):
        return value
    if type_ == "int":
        return str(round(value))
    return repr(float(value))
