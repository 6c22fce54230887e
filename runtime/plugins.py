"""The runtime's tools and robot models: two plug-in families of skilang/plugins.py (one
source each: the entry points of the installed distributions, skilang's own in
pyproject.toml; other packages may add theirs).

- `skilang.tools`: tool name -> a `runtime.tools.ToolBuilder` (`Arm { tool "NAME" }`);
- `skilang.robots`: robot model name -> a `runtime.robot.RobotDescription`
  (`Robot { model "NAME" }`).

The compiler validates a task's names against the same families without importing them; the
runtime imports an entry point when a scene first needs it. Here the families get the runtime's
own types as their interface.
"""

from __future__ import annotations

from skilang.plugins import ROBOT_PLUGINS, TOOL_PLUGINS, PluginError, PluginFamily
from skilang.runtime.robot import RobotDescription
from skilang.runtime.tools import ToolBuilder
from skilang.runtime.world import WorldError
from skilang.schema import plugin_names as names


def _is_robot(name: str, obj: object) -> str | None:
    return None if isinstance(obj, RobotDescription) else f"got {obj!r}"


#: The tools: callables (the family's own check is the whole interface).
TOOLS: PluginFamily[ToolBuilder] = TOOL_PLUGINS
#: The robot models, checked to be RobotDescriptions.
ROBOTS: PluginFamily[RobotDescription] = ROBOT_PLUGINS.narrowed(
    "a skilang.runtime.robot.RobotDescription", _is_robot
)

TOOLS_GROUP = TOOLS.group
ROBOTS_GROUP = ROBOTS.group
assert ROBOT_PLUGINS.default is not None
#: The robot model of a task that names none (declared with its family).
DEFAULT_ROBOT = ROBOT_PLUGINS.default

__all__ = [
    "DEFAULT_ROBOT",
    "ROBOTS",
    "ROBOTS_GROUP",
    "TOOLS",
    "TOOLS_GROUP",
    "names",
    "robot",
    "tool",
]


def tool(name: str) -> ToolBuilder:
    """The builder of tool `name`. Raises WorldError when no such tool is installed (or it is
    not one)."""
    try:
        return TOOLS.load(name)
    except PluginError as exc:
        raise WorldError(str(exc)) from exc


def robot(name: str) -> RobotDescription:
    """The description of robot model `name`. Raises WorldError when none is installed (or it
    is not one)."""
    try:
        return ROBOTS.load(name)
    except PluginError as exc:
        raise WorldError(str(exc)) from exc
