"""One randomised world: the task's objects with the randomize block applied, poses resolved.

Units and frames: SI; every position is in the world frame (the robot base frame, z up). A
`Pose` object may be `relative_to` another object, with an `offset` in that object's frame; it
is resolved here to a world position and orientation. Sampling is reproducible: world `i` of a
run with seed `s` always draws the same values.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from skilang.model import (
    Perturbation,
    PoseValue,
    PropertyValue,
    RefValue,
    ScalarValue,
    StartChoice,
    StringValue,
    TaskModel,
    VectorValue,
)

StartSet = Literal["known", "unknown", "all"]


class WorldError(ValueError):
    """A world the runtime cannot build or start from: an unresolvable pose, a missing arm, a
    start configuration the robot cannot take. The message names the objects involved."""


def task_arm(task: TaskModel) -> str:
    """The name of the task's arm: its one object of type `Arm` (the runtime drives one)."""
    arms = [o.name for o in task.objects_of_type("Arm")]
    if len(arms) == 1:
        return arms[0]
    if not arms:
        raise WorldError(
            "the task has no object of type Arm; the runtime drives one arm "
            "(e.g. `arm: Arm { robot iiwa, start home }`)"
        )
    raise WorldError(
        f"the task has {len(arms)} objects of type Arm ({', '.join(arms)}); "
        "the runtime drives exactly one"
    )


def start_pool(choice: StartChoice, starts: StartSet) -> list[str]:
    """The start configurations of `choice` that the set `starts` draws from."""
    return {"known": choice.known, "unknown": choice.unknown, "all": choice.known + choice.unknown}[
        starts
    ]


def start_names(task: TaskModel, starts: StartSet) -> list[str]:
    """The start configurations of `starts` (known / unknown / all), in declaration order; for
    a task that draws none, its arm's one start is the known one."""
    if not task.randomization.starts:
        arm_start = nominal_world(task).ref(task_arm(task), "start") or "start"
        return [arm_start] if starts == "known" else []
    names: list[str] = []
    for choice in task.randomization.starts:
        names.extend(n for n in start_pool(choice, starts) if n not in names)
    return names


def check_start_set(task: TaskModel, starts: StartSet) -> None:
    """Refuses a start set the task does not declare: `unknown` needs unknown start
    configurations in every `from known { ... } unknown { ... }` of the randomize block."""
    if starts == "known":
        return
    choices = task.randomization.starts
    if not choices:
        raise WorldError(
            f"--starts {starts}: the task draws no start configurations (randomize "
            "{ arm.start from known { ... } unknown { ... } })"
        )
    missing = [s.target for s in choices if not s.unknown]
    if starts == "unknown" and missing:
        raise WorldError(
            f"--starts unknown: {', '.join(missing)} declares no unknown start configurations "
            "(add `unknown { ... }` to its randomize line)"
        )


def rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """Rotation matrix of roll-pitch-yaw angles (rad; extrinsic x, then y, then z)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


@dataclass
class WorldObjectState:
    """An object of one world: type, raw property values (SI) and, when it has one, its
    world position (m) and rotation (3x3)."""

    name: str
    type: str
    props: dict[str, object]
    position: np.ndarray | None = None
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))


@dataclass
class WorldInstance:
    index: int
    seed: int
    objects: dict[str, WorldObjectState]
    #: `object.property` -> the chosen start configuration object (e.g. `arm.start` -> `u3`).
    starts: dict[str, str]
    #: The sampled noise per randomised target, for the record (SI).
    samples: dict[str, float]

    def obj(self, name: str) -> WorldObjectState:
        return self.objects[name]

    def scalar(self, name: str, prop: str, default: float | None = None) -> float:
        value = self.objects[name].props.get(prop, default)
        if value is None:
            raise KeyError(f"object '{name}' has no '{prop}'")
        return float(value)  # type: ignore[arg-type]

    def vector(self, name: str, prop: str, default: np.ndarray | None = None) -> np.ndarray:
        value = self.objects[name].props.get(prop)
        if value is None:
            if default is None:
                raise KeyError(f"object '{name}' has no '{prop}'")
            return default.copy()
        return np.asarray(value, dtype=float)

    def ref(self, name: str, prop: str) -> str | None:
        value = self.objects[name].props.get(prop)
        return value if isinstance(value, str) else None

    def joints(self, name: str) -> np.ndarray:
        return self.vector(name, "joints")


def _raw(value: PropertyValue) -> object:
    if isinstance(value, ScalarValue):
        return value.value
    if isinstance(value, VectorValue):
        return np.array(value.values)
    if isinstance(value, PoseValue):
        return np.array([*value.position, *value.rpy])
    if isinstance(value, RefValue):
        return value.object
    assert isinstance(value, StringValue)
    return value.value


def _draw(p: Perturbation, rng: np.random.Generator) -> float:
    d = p.distribution
    x = rng.normal(d.a, d.b) if d.kind == "normal" else rng.uniform(d.a, d.b)
    return float(x)


def _apply(props: dict[str, object], p: Perturbation, x: float) -> float:
    """Applies one perturbation; returns the value used (the noise for `add`)."""
    current = props.get(p.property, 0.0)
    nominal = float(np.asarray(current, dtype=float).reshape(-1)[p.component or 0])
    if p.clip_low is not None and p.clip_high is not None:
        x = float(np.clip(x, p.clip_low, p.clip_high))
    value = nominal + x if p.mode == "add" else x
    if p.component is None:
        props[p.property] = value
    else:
        arr = np.array(current, dtype=float)
        arr[p.component] = value
        props[p.property] = arr
    return x


def world_seed(seed: int, index: int) -> int:
    """The seed of world `index` of a run seeded `seed` (independent streams per world)."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def nominal_world(task: TaskModel, like: WorldInstance | None = None) -> WorldInstance:
    """The world as the world model states it (no noise): what the robot believes. With
    `like`, it has the same start configurations as that sampled world."""
    world = _build(task, like.seed if like else 0, like.index if like else 0, None, "known")
    if like is not None:
        for target, pick in like.starts.items():
            obj, prop = target.split(".", 1)
            world.objects[obj].props[prop] = pick
        world.starts = dict(like.starts)
    return world


def sample_world(
    task: TaskModel,
    seed: int,
    index: int,
    starts: StartSet = "known",
    start: str | None = None,
) -> WorldInstance:
    """World `index` of the run seeded `seed`: the randomize block applied to the task's world.

    The start configuration is drawn uniformly from the `starts` set (known: for learning;
    unknown: held out for evaluation; all: both), or, with `start`, is that configuration
    (wherever it is one of the choices; the rest of the world is drawn as usual).
    """
    rng = np.random.default_rng(world_seed(seed, index))
    return _build(task, seed, index, rng, starts, start)


def _build(
    task: TaskModel,
    seed: int,
    index: int,
    rng: np.random.Generator | None,
    starts: StartSet,
    start: str | None = None,
) -> WorldInstance:
    objects: dict[str, WorldObjectState] = {}
    for o in task.objects:
        props: dict[str, object] = {}
        for ancestor in reversed(task.ancestors(o.type)):
            td = task.type(ancestor)
            for spec in td.properties if td else []:
                if spec.default is not None:
                    props[spec.name] = _raw(spec.default)
        props.update({k: _raw(v) for k, v in o.properties.items()})
        objects[o.name] = WorldObjectState(name=o.name, type=o.type, props=props)
    samples: dict[str, float] = {}
    chosen: dict[str, str] = {}
    if rng is None:  # the nominal world
        return _resolved(WorldInstance(index, seed, objects, chosen, samples), task)
    for p in task.randomization.perturbations:
        samples[p.target] = _apply(objects[p.object].props, p, _draw(p, rng))
    for s in task.randomization.starts:
        pool = start_pool(s, starts)
        if not pool:
            check_start_set(task, starts)  # raises, naming the target without that set
        pick = pool[int(rng.integers(len(pool)))]
        if start is not None and start in s.known + s.unknown:
            pick = start
        chosen[s.target] = pick
        objects[s.object].props[s.property] = pick
    return _resolved(WorldInstance(index, seed, objects, chosen, samples), task)


def _resolved(world: WorldInstance, task: TaskModel | None = None) -> WorldInstance:
    """`world` with every pose resolved: `relative_to` offsets, then (given the task) the
    location facts."""
    for name in world.objects:
        _resolve_pose(world, name)
    if task is not None:
        _locate(task, world)
    return world


def _locate(task: TaskModel, world: WorldInstance) -> None:
    """Puts an object without a pose of its own where its location fact says it is: an initial
    fact `p(obj, place)` of a fluent predicate (one the skills change, as they move things)
    whose second argument has a position (`object_at(peg1, slot1)` puts `peg1` at `slot1`,
    with the slot's orientation). Chains (a peg on a block in a slot) resolve in turn.

    Raises:
        WorldError: facts put the object at two places with different positions.
    """
    fluent = {p.name for p in task.predicates if p.fluent}
    places: dict[str, list[str]] = {}
    for fact in task.facts:
        if fact.predicate in fluent and len(fact.args) == 2 and fact.args[1] in world.objects:
            places.setdefault(fact.args[0], []).append(fact.args[1])
    pending = {
        name: where
        for name, where in places.items()
        if name in world.objects
        and world.objects[name].position is None
        and "relative_to" not in world.objects[name].props
    }
    while pending:
        placed = False
        for name, where in list(pending.items()):
            located = [w for w in where if world.objects[w].position is not None]
            if not located or any(w in pending for w in where):
                continue
            o, first = world.objects[name], world.objects[located[0]]
            for other in located[1:]:
                if not np.allclose(world.objects[other].position, first.position):  # type: ignore[arg-type]
                    raise WorldError(
                        f"the world facts put '{name}' at both '{located[0]}' and '{other}'"
                    )
            assert first.position is not None
            o.position, o.rotation = first.position.copy(), first.rotation.copy()
            del pending[name]
            placed = True
        if not placed:
            break


def _resolve_pose(world: WorldInstance, name: str) -> None:
    """World position and rotation of an object: its own `pose` or `position`, or its
    `offset` in the frame of the object it is `relative_to` (chains of any length, walked
    without recursion).

    Raises:
        WorldError: a `relative_to` cycle, or a reference to an object without a position.
    """
    chain: list[str] = []  # objects waiting on the next one's pose, outermost first
    current = name
    while True:
        o = world.objects[current]
        if o.position is not None or not _place(o):
            break
        target = str(o.props["relative_to"])
        if target not in world.objects:
            raise WorldError(f"'{current}' is relative_to '{target}', which is not a world object")
        if target in chain or target == current:
            loop = chain[chain.index(target) :] if target in chain else []
            cycle = " -> ".join([*loop, current, target])
            raise WorldError(f"the poses are relative to each other in a cycle: {cycle}")
        chain.append(current)
        current = target
    for waiting in reversed(chain):
        o, ref = world.objects[waiting], world.objects[current]
        if ref.position is None:
            raise WorldError(
                f"'{waiting}' is relative_to '{current}', which has no position (give "
                f"'{current}' a pose or a position)"
            )
        offset = np.asarray(o.props.get("offset", np.zeros(3)), dtype=float)
        o.position = ref.position + ref.rotation @ offset
        o.rotation = ref.rotation.copy()
        if "orientation" in o.props:
            o.rotation = ref.rotation @ rpy_matrix(np.asarray(o.props["orientation"]))
        current = waiting


def _place(o: WorldObjectState) -> bool:
    """Sets the pose of an object that has its own; True when it is `relative_to` another."""
    props = o.props
    if "pose" in props:
        pose = np.asarray(props["pose"], dtype=float)
        o.position, o.rotation = pose[:3].copy(), rpy_matrix(pose[3:])
    elif "position" in props:
        o.position = np.asarray(props["position"], dtype=float).copy()
        if "orientation" in props:
            o.rotation = rpy_matrix(np.asarray(props["orientation"], dtype=float))
    return o.position is None and isinstance(props.get("relative_to"), str)
