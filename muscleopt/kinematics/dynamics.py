"""Inverse dynamics: the generalized force of every coordinate that produces
given coordinate values, speeds and accelerations under gravity.

The skeleton's Pinocchio model (one 1-dof joint per moving transform axis,
axis value q_i = f_i(coordinate)) gets each body's mass, center of mass and
inertia on the joint the body moves with; RNEA gives the axis torques
tau_i. A CustomJoint coordinate c drives its axes through f_i, so

    v_i = f_i'(c) c_dot,   a_i = f_i'(c) c_ddot + f_i''(c) c_dot^2,
    generalized force of c = sum over its axes of f_i'(c) tau_i

(virtual work). As OpenSim's InverseDynamicsTool (InverseDynamicsSolver:
calcResidualForceIgnoringConstraints) every coordinate, a coupled one
included, gets its own generalized force from its own values: constraints
are ignored, muscles excluded. Ball and Free joints are Simbody mobilizers
whose rotational speeds are the angular velocity in the parent frame: the
tool fills them with the coordinates' time derivatives, so here omega =
c_dot, the Euler-angle rates are E^-1 omega and the generalized forces
E^-T tau (E: Euler rates to angular velocity). f' and f'' are central differences of the
axis functions (steps 1e-6 and 1e-4: errors ~1e-10 relative for the
splines of the shared models, exact for linear functions up to round-off).

Units: SI (kg, m, s, rad); generalized forces in N m (rotational) or N
(translational).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from muscleopt.errors import UserError
from muscleopt.kinematics.skeleton import (Skeleton, _rotation, axis_slopes, body_placements,
                                           bodies_on_joints, configurations, joint_placements)

_SECOND_STEP = 1e-4


@dataclass(frozen=True)
class Dynamics:
    """The skeleton with inertias and gravity, ready for RNEA."""

    skeleton: Skeleton
    pin_model: pin.Model

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        return self.skeleton.coordinate_names


@dataclass(frozen=True)
class GeneralizedForces:
    """``values`` (..., P, n_coordinates), columns in ``coordinates`` order
    (N m or N); a leading axis holds several sets of forces at the same poses."""

    coordinates: tuple[str, ...]
    values: np.ndarray

    def of(self, coordinate: str) -> np.ndarray:
        return self.values[..., self.coordinates.index(coordinate)]


def inertia_matrix(vec6: np.ndarray) -> np.ndarray:
    """OpenSim's [Ixx Iyy Izz Ixy Ixz Iyz] as a symmetric 3x3 matrix."""
    xx, yy, zz, xy, xz, yz = (float(v) for v in vec6)
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


# Simbody's "significant" precision (eps^(7/8)).
_SIGNIFICANT = np.finfo(float).eps ** 0.875


def body_inertia(body) -> np.ndarray:
    """The inertia (3x3, about the center of mass) OpenSim's Body.getInertia
    uses: zero for a massless body, else the file's values as they are — even
    moments that break the triangle inequality (leg6dof9musc's toes_r): the
    release build of Simbody does not check them, so OpenSim's fallback to
    a sphere never runs (checked against OpenSim 4.6)."""
    vec6 = np.asarray(body.inertia, float)
    if abs(body.mass) <= _SIGNIFICANT and np.linalg.norm(vec6) > _SIGNIFICANT:
        return np.zeros((3, 3))
    return inertia_matrix(vec6)


# Simbody's Ball and Free mobilizers use the angular velocity of the child
# in the parent frame F as their rotational speeds (not the Euler angle
# rates): their generalized forces are torques about F's axes.
_ANGULAR_VELOCITY_JOINTS = ("BallJoint", "FreeJoint")


def build_dynamics(skeleton: Skeleton) -> Dynamics:
    """A copy of the skeleton's Pinocchio model with every body's inertia on
    the joint it moves with (placed by the body's frame in that joint's
    frame) and the model's gravity."""
    model = skeleton.model
    pin_model = pin.Model(skeleton.pin_model)
    for name, body in model.bodies.items():
        if name == model.ground or body.mass == 0.0 and not np.any(body.inertia):
            continue
        offset = skeleton.body_offset[name]
        inertia = pin.Inertia(float(body.mass), np.asarray(body.mass_center, float),
                              body_inertia(body))
        pin_model.appendBodyToJoint(skeleton.body_joint[name], inertia,
                                    pin.SE3(offset.rotation, offset.translation))
    pin_model.gravity = pin.Motion(np.asarray(model.gravity, float), np.zeros(3))
    return Dynamics(skeleton, pin_model)


def axis_motion(skeleton: Skeleton, coordinates: np.ndarray, speeds: np.ndarray,
                accelerations: np.ndarray):
    """Pinocchio q, v, a (P, nq) and df_i/dc (P, nq) for coordinate values,
    speeds and accelerations (P, n_coordinates)."""
    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    count = coordinates.shape[0]
    slope = axis_slopes(skeleton, coordinates)
    q, v, a = (np.zeros((count, skeleton.nq)) for _ in range(3))
    for driver in skeleton.drivers:
        c = index[driver.coordinate]
        value = coordinates[:, c]
        f = driver.function
        h2 = _SECOND_STEP
        first = slope[:, driver.index]
        second = (f(value + h2) - 2 * f(value) + f(value - h2)) / (h2 * h2)
        q[:, driver.index] = f(value)
        v[:, driver.index] = first * speeds[:, c]
        a[:, driver.index] = first * accelerations[:, c] + second * speeds[:, c] ** 2
    return q, v, a, slope


def body_placement(skeleton: Skeleton, q: np.ndarray, body: str, placements=None):
    """(rotation (P, 3, 3), origin (P, 3)) of a body in ground at Pinocchio
    configurations q (P, nq); ``placements``: joint_placements(skeleton, q)
    when the caller has them."""
    model = skeleton.model
    count = q.shape[0]
    if body == model.ground:
        return np.broadcast_to(np.eye(3), (count, 3, 3)), np.zeros((count, 3))
    if body not in skeleton.body_joint:
        raise UserError(f"body {body!r} is not in {model.file}")
    if placements is not None:
        return bodies_on_joints(skeleton, placements, [body])[body]
    return body_placements(skeleton, q, [body])[body]


def joint_wrenches(skeleton: Skeleton, q: np.ndarray, loads, placements=None) -> np.ndarray:
    """Pinocchio joint wrenches (P, njoints, 6: force then moment about the
    joint origin, in the joint frame) of ``loads``: (body, point, force,
    torque), each (P, 3) in ground, the force acting at the point;
    ``placements``: joint_placements(skeleton, q) when the caller has them."""
    count = q.shape[0]
    rotation, translation = placements if placements is not None else joint_placements(skeleton, q)
    wrenches = np.zeros((count, skeleton.parents.size, 6))
    for body, point, force, torque in loads:
        joint = skeleton.body_joint[body] if body != skeleton.model.ground else 0
        if joint == 0:
            continue  # on the ground: no effect on the skeleton
        to_local = np.swapaxes(rotation[joint], 1, 2)
        moment = np.cross(point - translation[joint], force) + torque
        wrenches[:, joint, :3] += np.einsum("pij,pj->pi", to_local, force)
        wrenches[:, joint, 3:] += np.einsum("pij,pj->pi", to_local, moment)
    return wrenches


def wrench_generalized_forces(dynamics: Dynamics, coordinates: np.ndarray,
                              wrenches: np.ndarray, placements=None) -> GeneralizedForces:
    """The generalized forces (..., P, n_coordinates) that joint wrenches
    (..., P, njoints, 6) apply, J^T w, at coordinate values (P, n_coordinates)
    (a leading axis: several sets of wrenches at the same poses, e.g. one per
    actuator, mapped with one evaluation of the axis functions), by
    virtual work: a wrench on joint j acts on every axis k from j to the
    root, u_k . (m + (o_j - o_k) x f) for a revolute axis u_k through o_k,
    u_k . f for a prismatic one (f, m in ground, m about o_j); then through
    the axis functions to the coordinates as RNEA's torques are (what
    Pinocchio's RNEA subtracts for external forces, without a call a
    frame). ``placements``: joint_placements of the configurations, when
    the caller has them."""
    skeleton = dynamics.skeleton
    coordinates = np.atleast_2d(np.asarray(coordinates, float))
    q = configurations(skeleton, coordinates)
    rotation, translation = placements if placements is not None else joint_placements(skeleton, q)
    idx_q = skeleton.idx_qs
    wrenches = np.asarray(wrenches, float)
    axis_forces = np.zeros(wrenches.shape[:-2] + (skeleton.nq,))
    loaded = np.any(wrenches != 0.0, axis=tuple(range(wrenches.ndim - 2)) + (-1,))
    for j in np.flatnonzero(loaded):
        force = np.einsum("pij,...pj->...pi", rotation[j], wrenches[..., j, :3])
        moment = np.einsum("pij,...pj->...pi", rotation[j], wrenches[..., j, 3:])
        k = int(j)
        while k > 0:
            axis = rotation[k] @ skeleton.joint_axis[k]
            if skeleton.joint_revolute[k]:
                about = moment + np.cross(translation[j] - translation[k], force)
                axis_forces[..., idx_q[k]] += np.einsum("pi,...pi->...p", axis, about)
            else:
                axis_forces[..., idx_q[k]] += np.einsum("pi,...pi->...p", axis, force)
            k = int(skeleton.parents[k])
    return GeneralizedForces(skeleton.coordinate_names, _coordinate_forces(
        skeleton, axis_slopes(skeleton, coordinates), _euler_rate_maps(skeleton, coordinates),
        axis_forces))


@dataclass(frozen=True)
class AppliedForce:
    """One ExternalForce of an ExternalLoads at every frame, in ground:
    ``point``, ``force``, ``torque`` (P, 3) (the point is the applied body's
    origin without point columns, the force or torque 0 without theirs),
    and the applied body's ``body_rotation`` (P, 3, 3) and ``body_origin``
    (P, 3)."""

    external: object  # the ExternalForce description (muscleopt.io.external_loads)
    point: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    body_rotation: np.ndarray
    body_origin: np.ndarray


def applied_external_loads(skeleton: Skeleton, loads, time: np.ndarray,
                           coordinates: np.ndarray, placements=None) -> tuple[AppliedForce, ...]:
    """The ExternalLoads (muscleopt.io.external_loads) at ``time`` (P,) and
    coordinate values (P, n_coordinates), as OpenSim's
    ExternalForce.computeForce applies them: the data interpolated, each
    vector taken to ground from the body it is expressed in.
    ``placements``: joint_placements of the configurations, when the caller
    has them."""
    from muscleopt.model.external_loads import interpolate

    q = configurations(skeleton, coordinates)
    count = q.shape[0]
    if placements is None:
        placements = joint_placements(skeleton, q)

    def placement(body):
        try:
            return body_placement(skeleton, q, body, placements)
        except UserError as error:
            raise UserError(f"{loads.file}: {error}") from None

    applied = []
    for force in loads.forces:
        applied_rotation, applied_origin = placement(force.applied_to_body)
        expressed, _ = placement(force.force_expressed_in_body)
        world_force = np.zeros((count, 3))
        world_torque = np.zeros((count, 3))
        point = applied_origin
        if force.force_columns:
            world_force = np.einsum("pij,pj->pi", expressed,
                                    interpolate(loads.data, force.force_columns, time))
            if force.point_columns:
                point_rotation, point_origin = placement(force.point_expressed_in_body)
                point = np.einsum("pij,pj->pi", point_rotation,
                                  interpolate(loads.data, force.point_columns, time)) + point_origin
        if force.torque_columns:
            world_torque = np.einsum("pij,pj->pi", expressed,
                                     interpolate(loads.data, force.torque_columns, time))
        applied.append(AppliedForce(force, point, world_force, world_torque, applied_rotation,
                                    applied_origin))
    return tuple(applied)


def external_wrenches(dynamics: Dynamics, loads, time: np.ndarray,
                      coordinates: np.ndarray, placements=None, applied=None) -> np.ndarray:
    """The ExternalLoads at ``time`` (P,) and coordinate values (P,
    n_coordinates) as Pinocchio joint wrenches (P, njoints, 6: force then
    moment about the joint origin, in the joint frame). ``placements``: as
    for :func:`applied_external_loads`; ``applied``: its result, when the
    caller has it."""
    skeleton = dynamics.skeleton
    q = configurations(skeleton, coordinates)
    if placements is None:
        placements = joint_placements(skeleton, q)
    if applied is None:
        applied = applied_external_loads(skeleton, loads, time, coordinates, placements)
    return joint_wrenches(skeleton, q, [(a.external.applied_to_body, a.point, a.force, a.torque)
                                        for a in applied], placements)


def inverse_dynamics(dynamics: Dynamics, coordinates: np.ndarray, speeds: np.ndarray,
                     accelerations: np.ndarray, external: np.ndarray | None = None
                     ) -> GeneralizedForces:
    """Generalized forces (P, n_coordinates) at coordinate values, speeds and
    accelerations (P, n_coordinates), as OpenSim's InverseDynamicsSolver with
    the model's forces excluded (gravity kept); ``external``: joint wrenches
    (P, njoints, 6) from :func:`external_wrenches` (RNEA is linear in them:
    their J^T w is subtracted, :func:`wrench_generalized_forces`)."""
    skeleton = dynamics.skeleton
    coordinates, speeds, accelerations = (np.atleast_2d(np.asarray(x, float))
                                          for x in (coordinates, speeds, accelerations))
    q, v, a, slope = axis_motion(skeleton, coordinates, speeds, accelerations)
    spherical = _angular_velocity_joints(skeleton, coordinates, speeds, accelerations, v, a)
    data = dynamics.pin_model.createData()
    torque = np.empty_like(q)
    for frame in range(q.shape[0]):  # one C++ call a frame
        torque[frame] = pin.rnea(dynamics.pin_model, data, q[frame], v[frame], a[frame])
    forces = _coordinate_forces(skeleton, slope, spherical, torque)
    if external is not None:
        forces -= wrench_generalized_forces(dynamics, coordinates, external).values
    return GeneralizedForces(skeleton.coordinate_names, forces)


def _coordinate_forces(skeleton: Skeleton, slope: np.ndarray, spherical,
                       axis_forces: np.ndarray) -> np.ndarray:
    """Generalized forces (..., P, n_coordinates) from forces on the
    Pinocchio axes (..., P, nq): sum of f_i'(c) tau_i over a coordinate's
    axes, and E^-T tau for Ball and Free joints (``spherical``:
    _euler_rate_maps)."""
    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    forces = np.zeros(axis_forces.shape[:-1] + (len(skeleton.coordinate_names),))
    for driver in skeleton.drivers:
        forces[..., index[driver.coordinate]] += (slope[:, driver.index]
                                                  * axis_forces[..., driver.index])
    for columns, indices, matrix in spherical:
        # Power: tau_pin . e_dot = tau_u . omega, omega = E e_dot.
        forces[..., columns] = np.linalg.solve(np.swapaxes(matrix, 1, 2),
                                               axis_forces[..., indices][..., None])[..., 0]
    return forces


def _angular_velocity_joints(skeleton, coordinates, speeds, accelerations, v, a):
    """Ball and Free joints: the speeds are the angular velocity in F, as
    OpenSim's InverseDynamicsTool fills them with the coordinates' time
    derivatives. Sets the Euler-rate velocities and accelerations of their
    rotation axes in ``v``, ``a`` (in place) and returns, per joint, the
    coordinate columns, Pinocchio indices and the map E (P, 3, 3) from Euler
    rates to angular velocity: omega = E e_dot, columns a0, R0 a1, R0 R1 a2."""
    maps = _euler_rate_maps(skeleton, coordinates)
    for columns, indices, matrix in maps:
        c0, c1, c2 = (matrix[..., i] for i in range(3))
        rate = np.linalg.solve(matrix, speeds[:, columns][..., None])[..., 0]
        # d/dt(E) e_dot, from dc1/dt = e0' a0 x c1, dc2/dt = e0' a0 x c2 + e1' c1 x c2.
        drift = (rate[:, :1] * rate[:, 1:2] * np.cross(c0, c1)
                 + rate[:, 2:3] * (rate[:, :1] * np.cross(c0, c2) + rate[:, 1:2] * np.cross(c1, c2)))
        second = np.linalg.solve(matrix, (accelerations[:, columns] - drift)[..., None])[..., 0]
        v[:, indices] = rate
        a[:, indices] = second
    return maps


def _euler_rate_maps(skeleton: Skeleton, coordinates: np.ndarray) -> list:
    """Per Ball or Free joint: its coordinate columns, Pinocchio indices and
    E (P, 3, 3), omega = E e_dot (columns a0, R0 a1, R0 R1 a2)."""
    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    by_axis = {(d.coordinate, id(d.function)): d.index for d in skeleton.drivers}
    result = []
    for joint in skeleton.model.joints:
        if joint.type not in _ANGULAR_VELOCITY_JOINTS:
            continue
        axes = [axis.axis / np.linalg.norm(axis.axis) for axis in joint.rotations]
        columns = [index[axis.coordinates[0]] for axis in joint.rotations]
        indices = [by_axis[(axis.coordinates[0], id(axis.function))] for axis in joint.rotations]
        angle = coordinates[:, columns]
        first = _rotation(axes[0], angle[:, 0])
        c0 = np.broadcast_to(axes[0], angle.shape)
        c1 = first @ axes[1]
        c2 = np.einsum("pij,pj->pi", first, _rotation(axes[1], angle[:, 1]) @ axes[2])
        result.append((columns, indices, np.stack([c0, c1, c2], axis=-1)))
    return result
