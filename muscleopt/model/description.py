"""The plain description of a musculoskeletal model.

Everything here is immutable data read from a model file: no computation, no
state. Algorithms (kinematics, path lengths, equilibrium, mapping) are
functions over these descriptions and arrays of poses.

Units: metres, radians, newtons, seconds. Rotations are 3x3 matrices,
translations 3-vectors; a ``Transform`` maps child-frame coordinates into the
parent frame: ``x_parent = rotation @ x_child + translation``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from graphlib import CycleError, TopologicalSorter
from typing import Any, Mapping

import numpy as np

from muscleopt.model.functions import Function

GROUND = "ground"


@dataclass(frozen=True)
class Source:
    """Where an element was read from, for messages."""

    file: str
    line: int | None = None
    element: str = ""

    def __str__(self) -> str:
        where = self.file
        if self.line is not None:
            where += f":{self.line}"
        return f"{where}: {self.element}" if self.element else where


@dataclass(frozen=True)
class Transform:
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def compose(self, other: "Transform") -> "Transform":
        """self * other (apply other first)."""
        return Transform(self.rotation @ other.rotation,
                         self.rotation @ other.translation + self.translation)

    def inverse(self) -> "Transform":
        rt = self.rotation.T
        return Transform(rt, -rt @ self.translation)


@dataclass(frozen=True)
class Frame:
    """A frame fixed on a body: ``offset`` maps frame coordinates into the body frame."""

    body: str
    offset: Transform = field(default_factory=Transform)


@dataclass(frozen=True)
class TransformAxis:
    """One axis of a spatial transform: a rotation about, or a translation
    along, ``axis`` by ``function(coordinates)``."""

    name: str
    kind: str  # "rotation" | "translation"
    axis: np.ndarray
    coordinates: tuple[str, ...]
    function: Function


@dataclass(frozen=True)
class Joint:
    """A joint between two frames. Every joint type is described as OpenSim's
    CustomJoint describes it (Simbody's FunctionBased mobilizer):
    ``X_FM = [R(r1) R(r2) R(r3), sum t_i axis_i]`` with body-fixed rotations
    about the three rotation axes and translations along axes of the parent
    frame F. The original type is kept in ``type``."""

    name: str
    type: str
    parent: Frame
    child: Frame
    coordinates: tuple[str, ...]
    rotations: tuple[TransformAxis, ...]
    translations: tuple[TransformAxis, ...]
    source: Source


@dataclass(frozen=True)
class Coordinate:
    name: str
    joint: str
    motion_type: str  # "rotational" | "translational" | "coupled"
    default_value: float
    range: tuple[float, float]
    locked: bool
    clamped: bool
    source: Source


@dataclass(frozen=True)
class CoordinateCoupler:
    """``dependent = function(*independents)``."""

    name: str
    dependent: str
    independents: tuple[str, ...]
    function: Function
    source: Source


def order_couplers(couplers, what: str = "couplers") -> tuple[CoordinateCoupler, ...]:
    """Couplers ordered so that each one's independent coordinates are set
    before it is applied; a cycle is a ``ModelError`` at the coupler."""
    from muscleopt.errors import ModelError

    dependents = {c.dependent: c for c in couplers}
    if len(dependents) != len(couplers):
        repeated = next(c for c in couplers if dependents[c.dependent] is not c)
        raise ModelError(f"coordinate {repeated.dependent!r} is the dependent of two {what}",
                         repeated.source.file, repeated.source.line, repeated.source.element)
    graph = {c.dependent: [i for i in c.independents if i in dependents] for c in couplers}
    try:
        order = list(TopologicalSorter(graph).static_order())
    except CycleError as cycle:
        coupler = dependents[cycle.args[1][0]]
        raise ModelError(f"{what} form a cycle through {coupler.dependent!r}",
                         coupler.source.file, coupler.source.line, coupler.source.element) from None
    return tuple(dependents[name] for name in order)


@dataclass(frozen=True)
class Body:
    """A rigid body: mass (kg), center of mass in the body frame (m), inertia
    about the center of mass in body axes as OpenSim's Vec6
    [Ixx Iyy Izz Ixy Ixz Iyz] (kg m^2)."""

    name: str
    source: Source
    mass: float = 0.0
    mass_center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros(6))


@dataclass(frozen=True)
class PathPoint:
    """A point of a muscle path on ``frame``.

    ``kind`` is "fixed", "conditional" (active while ``coordinate`` is within
    ``range``, inclusive) or "moving" (each of x, y, z is a function of one
    coordinate; a missing one keeps the fixed location's value)."""

    name: str
    kind: str
    frame: Frame
    location: np.ndarray
    source: Source
    coordinate: str | None = None
    range: tuple[float, float] | None = None
    location_functions: tuple[tuple[str, Function] | None, ...] | None = None


@dataclass(frozen=True)
class WrapObject:
    """A wrap surface fixed on a body. ``rotation``/``translation`` place the
    surface frame in the body frame (OpenSim's xyz_body_rotation, translation).
    ``dimensions`` holds the type's sizes, typed by its surface
    (muscleopt.paths.wrapping.surfaces): CylinderDimensions(radius, length),
    SphereDimensions(radius), EllipsoidDimensions(radii),
    TorusDimensions(inner_radius, outer_radius)."""

    name: str
    type: str  # a registered wrap surface: "WrapCylinder", "WrapSphere", ...
    body: str
    placement: Transform
    active: bool
    quadrant: str
    dimensions: Any
    source: Source


@dataclass(frozen=True)
class PathWrap:
    wrap_object: str
    method: str  # "hybrid" | "midpoint" | "axial"
    range: tuple[int, int]  # OpenSim's 1-based range; (-1, -1) is the whole path
    source: Source


@dataclass(frozen=True)
class Muscle:
    """A Hill-type muscle. The five classic parameters are fields; everything
    else the element carries (curve properties, curve functions, flags) is kept
    in ``properties``: tag -> float | bool | str | Function | nested mapping."""

    name: str
    type: str
    max_isometric_force: float
    optimal_fiber_length: float
    tendon_slack_length: float
    pennation_angle_at_optimal: float
    max_contraction_velocity: float
    path: tuple[PathPoint, ...]
    wraps: tuple[PathWrap, ...]
    properties: Mapping[str, Any]
    source: Source


@dataclass(frozen=True)
class Model:
    name: str
    file: str
    format: str  # "osim3" | "osim4" | "urdf" | "mjcf"
    version: int
    bodies: Mapping[str, Body]
    joints: tuple[Joint, ...]  # ordered from ground outwards
    coordinates: Mapping[str, Coordinate]
    couplers: tuple[CoordinateCoupler, ...]
    muscles: Mapping[str, Muscle]
    wrap_objects: Mapping[str, WrapObject]
    unsupported: tuple[str, ...] = ()  # messages about components read but not computed
    ground: str = GROUND
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, -9.80665, 0.0]))  # m/s^2
    # Formats whose lengths another engine defines (MJCF: MuJoCo) give an object with
    # ``lengths(coordinate_names, coordinates (P, n), muscles) -> {muscle: (P,)}``;
    # None: muscleopt's own path and wrapping code.
    length_engine: Any = None

    def joint_of_body(self, body: str) -> Joint | None:
        for joint in self.joints:
            if joint.child.body == body:
                return joint
        return None

    def coupler_of(self, coordinate: str) -> CoordinateCoupler | None:
        for coupler in self.couplers:
            if coupler.dependent == coordinate:
                return coupler
        return None
