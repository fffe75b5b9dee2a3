"""Actuators other than muscles in static optimization, and the forces a
StaticOptimization sees, as OpenSim 4.6 builds them.

OpenSim (Analyses/StaticOptimization.cpp begin/record,
StaticOptimizationTarget.cpp, Tools/AnalyzeTool.cpp, Simulation/Model/
AbstractTool.cpp updateModelForces):

* The unknowns are the controls of every ScalarActuator of the model's force
  set, in its order (muscles and other actuators interleaved as in the
  file), the actuators of each ``force_set_files`` file appended after
  them (``replace_force_set`` true empties the model's force set first,
  muscles included; AnalyzeTool's default is false). Actuators that do not
  apply force (``appliesForce`` false, 3.x ``isDisabled`` true) are removed.
* Each actuator's force is control * optimal_force (overrideActuation), the
  control bounded by min_control..max_control (default -inf..inf), and it
  enters the objective sum |control|^p like a muscle's activation. The
  output columns are the actuators' names, the forces control *
  optimal_force.
* ``use_model_force_set`` false: instead of the model's actuators, one
  CoordinateActuator ``<coordinate>_actuator`` of optimal force 1 on every
  unconstrained coordinate (CreateForceSetOfCoordinateActuatorsForModel),
  then the model's actuators that are not muscles.
* Every other force of the model acts in the inverse dynamics too (its
  accelerations are the constraint): a CoordinateLimitForce's generalized
  force is taken off what the unknowns must produce
  (CoordinateLimitForce.cpp calcLimitForce: stiffnesses switched on past each
  limit by Simbody's quintic step over ``transition``, damping scaled by the
  same steps; limits, transition, stiffness and damping per degree for a
  rotational coordinate). Any other force that applies force is refused,
  named.

Actuator kinds: CoordinateActuator (a generalized force on its coordinate),
PointActuator (a force along ``direction`` at ``point`` of ``body``, each in
the body's frame or in ground), TorqueActuator (a torque about ``axis`` on
``bodyA`` and its opposite on ``bodyB``, the axis in ground or bodyA's
frame). Their generalized forces per unit actuation come from Pinocchio
(J^T of the unit wrench).

Units: N or N m per unit control (optimal_force), metres.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from muscleopt.errors import ModelError, UnsupportedError
from muscleopt.io.xml import (child_flag, child_number, child_numbers, child_value, display_tag,
                              document_element, parse_xml)
from muscleopt.mechanics.muscles import MUSCLE_TYPE_REGISTRY

ACTUATOR_TYPES = ("CoordinateActuator", "PointActuator", "TorqueActuator")
# Forces that apply nothing to the skeleton's bodies: none so far. Anything
# else that applies force is refused by name.
_MUSCLE_TAGS = frozenset(t.name for t in MUSCLE_TYPE_REGISTRY)


@dataclass(frozen=True)
class CoordinateActuator:
    name: str
    coordinate: str
    optimal_force: float
    min_control: float = -math.inf
    max_control: float = math.inf


@dataclass(frozen=True)
class PointActuator:
    name: str
    body: str
    point: tuple[float, float, float]
    point_is_global: bool
    direction: tuple[float, float, float]
    force_is_global: bool
    optimal_force: float
    min_control: float = -math.inf
    max_control: float = math.inf


@dataclass(frozen=True)
class TorqueActuator:
    name: str
    body_a: str
    body_b: str  # the model's ground when not given
    axis: tuple[float, float, float]
    torque_is_global: bool
    optimal_force: float
    min_control: float = -math.inf
    max_control: float = math.inf


Actuator = CoordinateActuator | PointActuator | TorqueActuator


def _step(x, y0, y1, x0, x1):
    """SimTK::Function::Step: y0 below x0, y1 above x1, between them
    Simbody's stepUp 10u^3 - 15u^4 + 6u^5 (x0 < x1)."""
    u = np.clip((x - x0) / (x1 - x0), 0.0, 1.0)
    return y0 + (y1 - y0) * u ** 3 * (10.0 + u * (6.0 * u - 15.0))


@dataclass(frozen=True)
class CoordinateLimitForce:
    """OpenSim's CoordinateLimitForce, in the file's units (degrees and per
    degree for a rotational coordinate, metres otherwise)."""

    name: str
    coordinate: str
    upper_stiffness: float
    upper_limit: float
    lower_stiffness: float
    lower_limit: float
    damping: float
    transition: float

    def _si(self, rotational: bool):
        w = math.pi / 180.0 if rotational else 1.0
        return (w, w * self.upper_limit, w * self.lower_limit, self.upper_stiffness / w,
                self.lower_stiffness / w, self.damping / w, w * self.transition)

    def generalized_force(self, q, qdot, rotational: bool) -> np.ndarray:
        """N m (or N) at coordinate values q and speeds qdot (SI)."""
        w, q_up, q_low, k_up, k_low, damping, transition = self._si(rotational)
        stiff_up = _step(q, 0.0, k_up, q_up, q_up + transition)
        stiff_low = _step(q, k_low, 0.0, q_low - transition, q_low)
        return (-stiff_up * (q - q_up) + stiff_low * (q_low - q)
                - damping * (stiff_up / k_up + stiff_low / k_low) * qdot)

    def potential_energy(self, q, rotational: bool) -> np.ndarray:
        """J: the integral of the stepped stiffness (computePotentialEnergy)."""
        w, q_up, q_low, k_up, k_low, _, transition = self._si(rotational)
        q = np.asarray(q, float)
        k = np.where(q > q_up, k_up, np.where(q < q_low, k_low, 0.0))
        delta = np.where(q > q_up, q - q_up, np.where(q < q_low, q_low - q, 0.0))
        x = delta / transition
        beyond = k * ((-2.0 / 14.0) * transition ** 2 + 0.5 * delta ** 2)
        within = k * x ** 3 * (2.0 - 2.5 * x + (6.0 / 7.0) * x * x) * delta ** 2
        return np.where(delta >= transition, beyond, within)


OTHER_FORCE_TYPES = ("CoordinateLimitForce",)


@dataclass(frozen=True)
class MuscleSlot:
    """A muscle's place in the force set's order."""

    name: str


@dataclass(frozen=True)
class ForceSetEntries:
    """A force set's actuators in order: MuscleSlot or an Actuator each."""

    file: str
    entries: tuple

    @property
    def actuators(self) -> tuple:
        return tuple(e for e in self.entries if is_actuator(e))


def is_actuator(entry) -> bool:
    return isinstance(entry, (CoordinateActuator, PointActuator, TorqueActuator))


def _text(node, tag):
    return child_value(node, tag)


def _last_name(path: str | None) -> str | None:
    """A 4.x socket path (/bodyset/pelvis, ../pelvis) or a 3.x name -> the name."""
    if not path:
        return None
    return path.strip().rstrip("/").split("/")[-1]


def _values(node, file):
    """The typed child readers (muscleopt.io.xml) of one element of ``file``,
    naming the element in their errors."""
    owner = node.get("name")
    return SimpleNamespace(
        number=lambda tag, default: child_number(node, tag, default, file, owner),
        flag=lambda tag, default: child_flag(node, tag, default, file, owner),
        vector=lambda tag, default: child_numbers(node, tag, 3, default, file, owner,
                                                  finite=True))


def _applies_force(node, file) -> bool:
    value = _values(node, file)
    return value.flag("appliesForce", True) and not value.flag("isDisabled", False)


def _actuator(node, file, ground: str):
    name = node.get("name")
    if not name:
        raise ModelError(f"{display_tag(node.tag)} without a name", file, node.sourceline)
    where = dict(file=file, line=node.sourceline, element=f"{node.tag} {name!r}")
    value = _values(node, file)
    force = value.number("optimal_force", 1.0)
    low = value.number("min_control", -math.inf)
    high = value.number("max_control", math.inf)
    if not math.isfinite(force) or force == 0.0:
        raise ModelError(f"optimal_force {force:g} must be finite and non-zero", **where)
    if low > high:
        raise ModelError(f"min_control {low:g} is above max_control {high:g}", **where)
    if node.tag == "CoordinateActuator":
        coordinate = _last_name(_text(node, "coordinate") or _text(node, "socket_coordinate"))
        if coordinate is None:
            raise ModelError("no <coordinate>", **where)
        return CoordinateActuator(name, coordinate, force, low, high)
    if node.tag == "PointActuator":
        body = _last_name(_text(node, "body"))
        if body is None:
            raise ModelError("no <body>", **where)
        direction = value.vector("direction", (1.0, 0.0, 0.0))
        if not any(direction):
            raise ModelError("<direction> is zero", **where)
        return PointActuator(name, body, value.vector("point", (0.0, 0.0, 0.0)),
                             value.flag("point_is_global", False), direction,
                             value.flag("force_is_global", False), force, low, high)
    body_a = _last_name(_text(node, "bodyA") or _text(node, "socket_bodyA"))
    if body_a is None:
        raise ModelError("no <bodyA>", **where)
    axis = value.vector("axis", (0.0, 0.0, 1.0))
    if not any(axis):
        raise ModelError("<axis> is zero", **where)
    body_b = _last_name(_text(node, "bodyB") or _text(node, "socket_bodyB")) or ground
    return TorqueActuator(name, body_a, body_b, axis, value.flag("torque_is_global", True),
                          force, low, high)


def _limit_force(node, file) -> CoordinateLimitForce:
    name = node.get("name")
    where = dict(file=file, line=node.sourceline, element=f"CoordinateLimitForce {name!r}")
    coordinate = _last_name(_text(node, "coordinate"))
    if coordinate is None:
        raise ModelError("no <coordinate>", **where)
    value = _values(node, file)
    force = CoordinateLimitForce(
        name, coordinate, value.number("upper_stiffness", 1.0), value.number("upper_limit", 0.0),
        value.number("lower_stiffness", 1.0), value.number("lower_limit", 0.0),
        value.number("damping", 0.001), value.number("transition", 0.1))
    if not force.transition > 0:
        raise ModelError(f"transition {force.transition:g} must be positive", **where)
    if force.upper_stiffness == 0 or force.lower_stiffness == 0:
        # calcLimitForce divides the damping's steps by both stiffnesses.
        raise ModelError("a stiffness of 0 makes OpenSim's damping term 0/0", **where)
    values = (force.upper_stiffness, force.upper_limit, force.lower_stiffness,
              force.lower_limit, force.damping)
    if not all(math.isfinite(v) for v in values):
        raise ModelError("its stiffnesses, limits and damping must be finite", **where)
    return force


def _entries(objects, file, ground: str, allow_muscles: bool) -> tuple:
    entries = []
    for node in objects:
        if not isinstance(node.tag, str):
            continue
        if node.tag in _MUSCLE_TAGS:
            if not allow_muscles:
                raise UnsupportedError("muscles in a force set file are not supported (only "
                                       f"{', '.join(ACTUATOR_TYPES)})", file, node.sourceline,
                                       f"{node.tag} {node.get('name')!r}")
            if _applies_force(node, file):
                entries.append(MuscleSlot(node.get("name")))
            continue
        if not _applies_force(node, file):
            continue  # removed by StaticOptimization (actuators) or never acting (forces)
        if node.tag in ACTUATOR_TYPES:
            entries.append(_actuator(node, file, ground))
            continue
        if node.tag == "CoordinateLimitForce":
            entries.append(_limit_force(node, file))
            continue
        raise UnsupportedError(
            f"{display_tag(node.tag)} {node.get('name')!r} acts in OpenSim's static "
            "optimization but muscleopt does not compute it (supported besides muscles: "
            f"{', '.join(ACTUATOR_TYPES + OTHER_FORCE_TYPES)}); disable it (appliesForce "
            "false) to run without it", file, node.sourceline)
    return tuple(entries)


def read_force_set_file(path, ground: str = "ground") -> ForceSetEntries:
    """An OpenSim ForceSet XML file of actuators (force_set_files,
    --actuators)."""
    path = Path(path)
    root = parse_xml(path).getroot()
    holder = document_element(root, "ForceSet", str(path),
                              "an actuators file is an OpenSim ForceSet")
    objects = holder.find("objects")
    return ForceSetEntries(str(path), _entries(objects if objects is not None else [], str(path),
                                               ground, allow_muscles=False))


def model_force_set(model) -> ForceSetEntries:
    """The model file's ForceSet in order (its muscles as MuscleSlot)."""
    root = parse_xml(model.file).getroot()
    holder = root.find("Model") if root.tag != "Model" else root
    force_set = holder.find("ForceSet") if holder is not None else None
    objects = force_set.find("objects") if force_set is not None else None
    entries = _entries(objects if objects is not None else [], model.file, model.ground,
                       allow_muscles=True)
    entries = tuple(e for e in entries if not isinstance(e, MuscleSlot) or e.name in model.muscles)
    return ForceSetEntries(model.file, entries)


def reserve_actuators(coordinates, optimal_force: float, suffix: str = "_reserve") -> tuple:
    """One CoordinateActuator per coordinate, controls unbounded."""
    return tuple(CoordinateActuator(c + suffix, c, float(optimal_force)) for c in coordinates)


def check_actuators(model, actuators, where: str = "") -> None:
    """Every actuator names a coordinate or body of the model."""
    for actuator in actuators:
        if isinstance(actuator, CoordinateActuator):
            names, what = [actuator.coordinate], "coordinate"
            known = model.coordinates
        elif isinstance(actuator, PointActuator):
            names, what, known = [actuator.body], "body", model.bodies
        else:
            names, what, known = [actuator.body_a, actuator.body_b], "body", model.bodies
        for name in names:
            if name not in known and name != model.ground:
                raise ModelError(f"{type(actuator).__name__} {actuator.name!r}: {what} {name!r} "
                                 f"is not in {model.file}", where or None)


def actuator_moment_arms(dynamics, actuators, coordinates: np.ndarray, about,
                         placements=None) -> np.ndarray:
    """(P, A, C): the generalized force on each coordinate of ``about`` per
    unit actuation of each actuator, at coordinate values (P,
    n_coordinates) in the skeleton's order. CoordinateActuators are the unit
    column of their coordinate; point and torque actuators J^T of their unit
    wrench (N m or N per N, or per N m). ``placements``: joint_placements of
    the configurations, when the caller has them."""
    from muscleopt.forces.sharing import unconstrained_moments
    from muscleopt.kinematics.dynamics import (body_placement, joint_wrenches,
                                               wrench_generalized_forces)
    from muscleopt.kinematics.skeleton import configurations, joint_placements

    skeleton = dynamics.skeleton
    count = coordinates.shape[0]
    arms = np.zeros((count, len(actuators), len(about)))
    column = {c: i for i, c in enumerate(about)}
    loaded, wrenches = [], []  # point and torque actuators: their unit wrenches
    q = None
    for a, actuator in enumerate(actuators):
        if isinstance(actuator, CoordinateActuator):
            if actuator.coordinate not in column:
                raise ModelError(f"CoordinateActuator {actuator.name!r}: coordinate "
                                 f"{actuator.coordinate!r} is locked or constrained; static "
                                 "optimization takes actuators on unconstrained coordinates")
            arms[:, a, column[actuator.coordinate]] = 1.0
            continue
        if q is None:
            q = configurations(skeleton, coordinates)
            if placements is None:
                placements = joint_placements(skeleton, q)  # once for all actuators
        zero = np.zeros((count, 3))
        if isinstance(actuator, PointActuator):
            rotation, origin = body_placement(skeleton, q, actuator.body, placements)
            direction = np.asarray(actuator.direction, float)
            direction = direction / np.linalg.norm(direction)
            force = (np.broadcast_to(direction, (count, 3)) if actuator.force_is_global
                     else rotation @ direction)
            point = np.asarray(actuator.point, float)
            # A global point is a ground station: where it is now, on the body.
            point = (np.broadcast_to(point, (count, 3)) if actuator.point_is_global
                     else rotation @ point + origin)
            loads = [(actuator.body, point, force, zero)]
        else:
            rotation, origin = body_placement(skeleton, q, actuator.body_a, placements)
            axis = np.asarray(actuator.axis, float)
            axis = axis / np.linalg.norm(axis)
            torque = (np.broadcast_to(axis, (count, 3)) if actuator.torque_is_global
                      else rotation @ axis)
            _, origin_b = body_placement(skeleton, q, actuator.body_b, placements)
            loads = [(actuator.body_a, origin, zero, torque),
                     (actuator.body_b, origin_b, zero, -torque)]
        loaded.append(a)
        wrenches.append(joint_wrenches(skeleton, q, loads, placements))
    if loaded:
        # All actuators' J^T w in one mapping, then through the couplers, as
        # the muscles' moment arms and the moments.
        forces = wrench_generalized_forces(dynamics, coordinates, np.stack(wrenches), placements)
        arms[:, loaded, :] = np.moveaxis(
            unconstrained_moments(skeleton, coordinates, forces.values, about), 0, 1)
    return arms


def with_actuators(capacities, actuators, arms: np.ndarray, order=None,
                   force_per_control: np.ndarray | None = None,
                   known_force: np.ndarray | None = None):
    """``capacities`` (a MuscleCapacities) with ``actuators`` as extra
    unknowns: moment arms ``arms`` (F, A, C) per unit actuation, force per
    control their optimal force (or ``force_per_control`` (F, A)), bounds
    their control limits, the known force (the passive force's place) 0 or
    ``known_force`` (F, A), every other per-actuator quantity (lengthening
    speed) 0. ``order``: the names of all columns in OpenSim's order
    (default: muscles, then actuators)."""
    from dataclasses import fields, replace

    frames = capacities.time.shape[0]
    count = len(actuators)
    names = tuple(capacities.muscles) + tuple(a.name for a in actuators)
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise ModelError(f"actuator names used twice: {', '.join(twice)}")
    order = names if order is None else tuple(order)
    index = np.array([names.index(n) for n in order], dtype=int)
    known = {
        "moment_arms": arms,
        "force_per_activation": (np.broadcast_to(
            np.array([a.optimal_force for a in actuators], float), (frames, count))
            if force_per_control is None else force_per_control),
        "minimum_activation": np.array([a.min_control for a in actuators], float),
        "maximum_activation": np.array([a.max_control for a in actuators], float),
    }
    if known_force is not None:
        known["passive_force"] = known_force
    muscles = len(capacities.muscles)
    changes = {"muscles": tuple(names[i] for i in index)}
    for field in fields(capacities):
        value = getattr(capacities, field.name)
        if field.name in ("time", "muscles") or not isinstance(value, np.ndarray):
            continue
        if value.ndim >= 2 and value.shape[:2] == (frames, muscles):
            extra = known.get(field.name, np.zeros((frames, count) + value.shape[2:]))
            changes[field.name] = np.concatenate([value, extra], axis=1)[:, index]
        elif value.ndim == 1 and value.shape[0] == muscles:
            extra = known.get(field.name, np.zeros(count))
            changes[field.name] = np.concatenate([value, extra])[index]
    return replace(capacities, **changes)
