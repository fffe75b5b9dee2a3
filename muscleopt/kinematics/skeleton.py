"""The skeleton as a Pinocchio model, and forward kinematics over arrays of poses.

Each moving axis of a joint's spatial transform becomes one 1-dof Pinocchio
joint (prismatic along, or revolute about, its axis); constant axes fold into
the placements. The Pinocchio configuration is therefore the vector of axis
values ``f_i(coordinates)``, and ``configurations`` maps OpenSim coordinate
values (couplers applied) onto it.

``placements`` evaluates forward kinematics for many poses at once with
numpy, walking the Pinocchio model's joints; ``pinocchio.forwardKinematics``
gives the same result one pose at a time (a test checks).

Units: metres, radians. Rotations (P, 3, 3) map body coordinates to world.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
import pinocchio as pin

from muscleopt.errors import UserError
from muscleopt.model.description import Model, Transform, TransformAxis
from muscleopt.model.functions import Function


@dataclass(frozen=True)
class AxisDriver:
    """Configuration entry ``q[index] = function(coordinate)``."""

    index: int
    coordinate: str
    function: Function


@dataclass(frozen=True)
class Skeleton:
    model: Model
    pin_model: pin.Model
    drivers: tuple[AxisDriver, ...]
    body_joint: Mapping[str, int]  # body -> Pinocchio joint it moves with
    body_offset: Mapping[str, Transform]  # body frame in that joint's frame
    coordinate_names: tuple[str, ...]  # column order of coordinate arrays
    # Joint table for the vectorized walk (index = Pinocchio joint id).
    parents: np.ndarray
    joint_rotation: np.ndarray  # (njoints, 3, 3) placement in parent joint frame
    joint_translation: np.ndarray  # (njoints, 3)
    joint_axis: np.ndarray  # (njoints, 3)
    joint_revolute: np.ndarray  # (njoints,) bool: revolute, else prismatic

    @property
    def nq(self) -> int:
        return self.pin_model.nq


def _axis_transform(axis: TransformAxis, value: float) -> Transform:
    if axis.kind == "translation":
        return Transform(np.eye(3), axis.axis * value)
    return Transform(_rotation(axis.axis[None, :], np.array([value]))[0], np.zeros(3))


def build_skeleton(model: Model) -> Skeleton:
    pin_model = pin.Model()
    pin_model.name = model.name
    body_joint = {model.ground: 0}
    body_offset = {model.ground: Transform()}
    drivers: list[AxisDriver] = []
    for joint in model.joints:
        parent_id = body_joint[joint.parent.body]
        placement = body_offset[joint.parent.body].compose(joint.parent.offset)
        # Translations act along axes of the parent frame F and commute: fold the
        # constant ones first, then the moving ones; rotations follow, body-fixed.
        constant = np.zeros(3)
        for axis in joint.translations:
            if axis.function.is_constant():
                constant += axis.axis * float(axis.function())
        placement = placement.compose(Transform(np.eye(3), constant))
        for axis in (*[a for a in joint.translations if not a.function.is_constant()],
                     *joint.rotations):
            if axis.function.is_constant():
                placement = placement.compose(_axis_transform(axis, float(axis.function())))
                continue
            if len(axis.coordinates) != 1:
                raise UserError(f"{joint.source}: axis {axis.name} must depend on one coordinate")
            joint_model = (pin.JointModelPrismaticUnaligned(axis.axis) if axis.kind == "translation"
                           else pin.JointModelRevoluteUnaligned(axis.axis))
            parent_id = pin_model.addJoint(parent_id, joint_model,
                                           pin.SE3(placement.rotation, placement.translation),
                                           f"{joint.name}/{axis.name}")
            drivers.append(AxisDriver(pin_model.idx_qs[parent_id], axis.coordinates[0],
                                      axis.function))
            placement = Transform()
        body_joint[joint.child.body] = parent_id
        body_offset[joint.child.body] = placement.compose(joint.child.offset.inverse())
        pin_model.addFrame(pin.Frame(joint.child.body, parent_id, parent_id,
                                     pin.SE3(body_offset[joint.child.body].rotation,
                                             body_offset[joint.child.body].translation),
                                     pin.FrameType.BODY))
    njoints = pin_model.njoints
    rotation = np.zeros((njoints, 3, 3))
    translation = np.zeros((njoints, 3))
    axes = np.zeros((njoints, 3))
    revolute = np.zeros(njoints, dtype=bool)
    rotation[0] = np.eye(3)
    for j in range(1, njoints):
        placement = pin_model.jointPlacements[j]
        rotation[j] = placement.rotation
        translation[j] = placement.translation
        joint_model = pin_model.joints[j].extract()
        axes[j] = joint_model.axis
        revolute[j] = "Revolute" in pin_model.joints[j].shortname()
    return Skeleton(model, pin_model, tuple(drivers), body_joint, body_offset,
                    tuple(model.coordinates), np.array(pin_model.parents), rotation, translation,
                    axes, revolute)


def coordinate_values(skeleton: Skeleton, given: Mapping[str, np.ndarray] | None = None,
                      count: int | None = None) -> np.ndarray:
    """Full (P, n_coordinates) coordinate values: ``given`` ones as passed,
    others at their default, dependent coordinates from their couplers. Locked
    coordinates keep their default value (OpenSim ignores values set on them)."""
    model = skeleton.model
    given = dict(given or {})
    if count is None:
        count = max((np.size(v) for v in given.values()), default=1)
    values = np.empty((count, len(skeleton.coordinate_names)))
    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    for name, coordinate in model.coordinates.items():
        column = given.get(name)
        if column is None or coordinate.locked:
            values[:, index[name]] = coordinate.default_value
        else:
            values[:, index[name]] = np.broadcast_to(np.asarray(column, dtype=float), (count,))
    for coupler in model.couplers:
        independent = values[:, index[coupler.independents[0]]]
        values[:, index[coupler.dependent]] = coupler.function(independent)
    return values


def configurations(skeleton: Skeleton, coordinates: np.ndarray) -> np.ndarray:
    """Pinocchio configurations (P, nq) for full coordinate values (P, n_coordinates)."""
    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    q = np.zeros((coordinates.shape[0], skeleton.nq))
    for driver in skeleton.drivers:
        q[:, driver.index] = driver.function(coordinates[:, index[driver.coordinate]])
    return q


def axis_slopes(skeleton: Skeleton, coordinates: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """df_i/dc (P, nq) of every axis function at the coordinate values
    (P, n_coordinates): central differences, ``step`` (errors ~1e-10
    relative for the splines of the shared models, exact for linear
    functions up to round-off)."""
    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    slope = np.zeros((coordinates.shape[0], skeleton.nq))
    for driver in skeleton.drivers:
        value = coordinates[:, index[driver.coordinate]]
        slope[:, driver.index] = (driver.function(value + step)
                                  - driver.function(value - step)) / (2 * step)
    return slope


def _rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations (P, 3, 3) by ``angle`` (P,) about unit ``axis`` (3,) or (P, 3)."""
    axis = np.broadcast_to(axis, angle.shape + (3,))
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    c, s = np.cos(angle), np.sin(angle)
    t = 1.0 - c
    return np.stack([
        np.stack([t * x * x + c, t * x * y - s * z, t * x * z + s * y], -1),
        np.stack([t * x * y + s * z, t * y * y + c, t * y * z - s * x], -1),
        np.stack([t * x * z - s * y, t * y * z + s * x, t * z * z + c], -1),
    ], -2)


def ancestor_joints(skeleton: Skeleton, joints) -> list[int]:
    """``joints`` and all their ancestors (not the universe), parents first."""
    needed = set()
    for j in joints:
        while j > 0 and j not in needed:
            needed.add(j)
            j = int(skeleton.parents[j])
    return sorted(needed)  # Pinocchio numbers parents before children


def joint_placements(skeleton: Skeleton, q: np.ndarray, joints=None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """World placement of the Pinocchio joint frames: rotations (njoints, P, 3, 3)
    and translations (njoints, P, 3). With ``joints``, only those and their
    ancestors are computed (the others are left undefined)."""
    count = q.shape[0]
    njoints = skeleton.parents.size
    rotation = np.empty((njoints, count, 3, 3))
    translation = np.empty((njoints, count, 3))
    rotation[0] = np.eye(3)
    translation[0] = 0.0
    idx_q = skeleton.pin_model.idx_qs
    order = range(1, njoints) if joints is None else ancestor_joints(skeleton, joints)
    for j in order:
        parent = skeleton.parents[j]
        parent_rotation = rotation[parent]
        base_rotation = parent_rotation @ skeleton.joint_rotation[j]
        base_translation = translation[parent] + parent_rotation @ skeleton.joint_translation[j]
        value = q[:, idx_q[j]]
        if skeleton.joint_revolute[j]:
            rotation[j] = base_rotation @ _rotation(skeleton.joint_axis[j], value)
            translation[j] = base_translation
        else:
            rotation[j] = base_rotation
            translation[j] = base_translation + (base_rotation @ skeleton.joint_axis[j]) * value[:, None]
    return rotation, translation


def body_placements(skeleton: Skeleton, q: np.ndarray, bodies=None
                    ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World placement (rotation (P,3,3), translation (P,3)) of each body."""
    bodies = list(bodies if bodies is not None else skeleton.body_joint)
    return bodies_on_joints(skeleton, joint_placements(
        skeleton, q, [skeleton.body_joint[b] for b in bodies]), bodies)


def bodies_on_joints(skeleton: Skeleton, placements, bodies
                     ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World placement of ``bodies`` from their joints' ``placements``
    (joint_placements' rotations and translations)."""
    rotation, translation = placements
    result = {}
    for body in bodies:
        j = skeleton.body_joint[body]
        offset = skeleton.body_offset[body]
        result[body] = (rotation[j] @ offset.rotation,
                        translation[j] + rotation[j] @ offset.translation)
    return result
