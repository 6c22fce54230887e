"""The py_trees blackboard layout of an executing tree (no py_trees import here).

Under a namespace (default `/skilang`):

- `<ns>/world`: the world model, a `skilang.world_graph.WorldGraph` (read by the condition
  checks and the skills, written by `ApplyEffects`);
- `<ns>/backend`: the execution backend the skill implementations drive (a simulator or robot
  interface; absent in symbolic mode unless the caller puts one there);
- `<ns>/params/<skill>/<param>`: the value of the learnable parameter `skill.param` (SI number or
  choice string). py_trees reads `.` as attribute access, so the qualified name's dot becomes a
  `/` here.
"""

from __future__ import annotations

DEFAULT_NAMESPACE = "/skilang"


def _ns(namespace: str) -> str:
    ns = "/" + namespace.strip("/")
    return "" if ns == "/" else ns


def world_key(namespace: str = DEFAULT_NAMESPACE) -> str:
    """The blackboard key of the world model."""
    return f"{_ns(namespace)}/world"


def backend_key(namespace: str = DEFAULT_NAMESPACE) -> str:
    """The blackboard key of the execution backend."""
    return f"{_ns(namespace)}/backend"


def parameter_blackboard_key(qualified: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """The blackboard key of a learnable parameter given by its qualified name `skill.param`."""
    skill, _, param = qualified.partition(".")
    if not skill or not param:
        raise ValueError(f"'{qualified}' is not a qualified parameter name (skill.param)")
    return f"{_ns(namespace)}/params/{skill}/{param}"
