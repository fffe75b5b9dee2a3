"""Muscle moment arms r_ij = -d l_mt,i / d q_j over arrays of poses.

As OpenSim's Muscle.computeMomentArm (MomentArmSolver): the derivative is
taken along the constraints, so a coordinate that drives others through
CoordinateCouplerConstraints moves them too (OpenSim's coupling vector
C = u / u_j after projecting u_j = 1 onto the velocity constraints; for a
coupler dependent = f(independent) that is the total derivative through f).
Moment arms are reported for the independent coordinates, locked ones
included (OpenSim unlocks the coordinate to compute it); a coordinate that
does not move any body, path point or wrap object of the muscle relative to
the others has a moment arm of exactly 0.

OpenSim does not differentiate the length: it applies a unit tension along
the path's straight segments (GeometryPath.produceForces: a point force at
each end of every segment whose two points are on different bodies, wrap
tangent points being points of the wrap object's body; MovingPathPoints add
their dP/dq) and maps it to generalized forces by J^T. That equals -dl/dq
only where the wrap solvers' tangent points are exact; OpenSim's are not
(up to 1e-3 m apart on Rajagopal2016's hip muscles), so this module
reproduces the virtual-work sum itself: r_j = sum of u . (dp_a/dq_j -
dp_b/dq_j) over those segments, u the unit vector from a to b.

Point velocities dp/dq_j are those of the points held fixed in their bodies:
each body's twist per unit coordinate speed, summed along its chain of
joint axes (revolute u x (p - o), prismatic u) times the axis function's
slope f'(c) and the coupling dc/dq_j; only the 1-D functions (axis
functions, couplers, moving points) take central differences (axis
functions at 1e-6, the others at ``step`` = 1e-5). Against OpenSim 4.6 over
the shared models (tests/test_moment_arms_opensim.py) the largest error is
9e-9 m (ToyLandingModel), 5e-11 m elsewhere; central differences of the
whole kinematics, before, gave 1.6e-8 and 8e-11 at twice the time
(benchmarks/moment_arm_step.py measured the step: 1.6e-7 m at 1e-3, 1.9e-9
at 1e-4, 8e-11 at 1e-5, 1e-9 at 1e-6).

Units: metres, radians; moment arms in m (m/m for a translational coordinate).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

from muscleopt.kinematics.skeleton import (Skeleton, ancestor_joints, axis_slopes,
                                           bodies_on_joints, configurations, joint_placements)
from muscleopt.paths.coordinates import path_coordinates
from muscleopt.constants import CHUNK
from muscleopt.paths.length import path_points, straight_path_length, wrap_frame
from muscleopt.paths.wrapping.path import compute_wrapped_path

STEP = 1e-5


@dataclass(frozen=True)
class MomentArms:
    """Moment arms of ``muscles`` about ``coordinates``: ``values`` (P, M, C);
    ``lengths`` (P, M) the musculotendon lengths at the same poses (the path
    is computed there anyway)."""

    muscles: tuple[str, ...]
    coordinates: tuple[str, ...]
    values: np.ndarray
    lengths: np.ndarray

    def of(self, muscle: str) -> dict[str, np.ndarray]:
        """{coordinate: (P,)} of one muscle."""
        m = self.muscles.index(muscle)
        return {name: self.values[:, m, c] for c, name in enumerate(self.coordinates)}


def independent_coordinates(skeleton: Skeleton) -> tuple[str, ...]:
    """Coordinates that are no coupler's dependent, in the model's order."""
    dependents = {c.dependent for c in skeleton.model.couplers}
    return tuple(n for n in skeleton.coordinate_names if n not in dependents)


def _independent_of(model, name: str) -> set[str]:
    """The independent coordinates that move coordinate ``name`` (itself if independent)."""
    coupler = model.coupler_of(name)
    if coupler is None:
        return {name}
    found: set[str] = set()
    for independent in coupler.independents:
        found |= _independent_of(model, independent)
    return found


def structural_coordinates(skeleton: Skeleton, muscle_name: str) -> set[str]:
    """Independent coordinates whose change can change the muscle's length:
    the joints between the bodies it touches (through their lowest common
    ancestor) and the coordinates of its moving and conditional points,
    resolved through couplers; locked coordinates are kept."""
    model = skeleton.model
    spanned: set[str] = set()
    for name in path_coordinates(model, model.muscles[muscle_name]):
        spanned |= _independent_of(model, name)
    return spanned


def apply_couplers(skeleton: Skeleton, values: np.ndarray) -> np.ndarray:
    """``values`` (P, n_coordinates) with every dependent coordinate set from
    its coupler (in place on a copy)."""
    values = values.copy()
    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    for coupler in skeleton.model.couplers:
        independent = values[:, index[coupler.independents[0]]]
        values[:, index[coupler.dependent]] = coupler.function(independent)
    return values


def moment_arms(skeleton: Skeleton, coordinates: np.ndarray,
                muscles: Iterable[str] | None = None,
                about: Iterable[str] | None = None, step: float = STEP,
                spanned_only: bool = True) -> MomentArms:
    """Moment arms (P, M, C) of ``muscles`` (default all) about the independent
    coordinates ``about`` (default all independent ones) at full coordinate
    values (P, n_coordinates), couplers satisfied (coordinate_values).

    ``spanned_only``: 0 about a coordinate the muscle does not span. False
    gives OpenSim's computeMomentArm there too: not 0 where a wrap point's
    stale ground location tilts a segment between two bodies that move
    together (Rajagopal's gastrocnemii about the hip, up to 8e-4 m)."""
    model = skeleton.model
    names = tuple(model.muscles if muscles is None else muscles)
    about = tuple(independent_coordinates(skeleton) if about is None else about)
    dependents = {c.dependent for c in model.couplers}
    for name in about:
        if name in dependents:
            raise ValueError(f"{name} is a dependent coordinate: moment arms are about independent ones")
    coordinates = np.asarray(coordinates, dtype=float)
    if model.length_engine is not None:  # lengths from another engine (MJCF: MuJoCo)
        from muscleopt.paths.length import musculotendon_lengths

        lengths = musculotendon_lengths(skeleton, coordinates, names)
        return MomentArms(names, about, _engine_moment_arms(skeleton, coordinates, names, about,
                                                            step),
                          np.column_stack([lengths[m] for m in names]).reshape(-1, len(names)))
    spans = {m: structural_coordinates(skeleton, m) if spanned_only else set(about)
             for m in names}
    used = [c for c in about if any(c in spans[m] for m in names)]
    # Chunks of poses bound the (2 x coordinates x poses) kinematics arrays.
    chunk = max(1, CHUNK // max(1, 2 * len(used)))
    blocks = [_block(skeleton, coordinates[start:start + chunk], names, about, used, spans, step)
              for start in range(0, coordinates.shape[0], chunk)]
    if not blocks:
        return MomentArms(names, about, np.zeros((0, len(names), len(about))),
                          np.zeros((0, len(names))))
    return MomentArms(names, about, np.concatenate([b[0] for b in blocks]),
                      np.concatenate([b[1] for b in blocks]))


def _engine_moment_arms(skeleton: Skeleton, coordinates: np.ndarray, names, about,
                        step: float) -> np.ndarray:
    """-dl/dq (P, M, C) by central differences of the engine's lengths, the
    couplers applied to each perturbed pose (so the derivative is the total
    one, as OpenSim's along its constraints)."""
    from muscleopt.paths.length import musculotendon_lengths

    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    count = coordinates.shape[0]
    values = np.zeros((count, len(names), len(about)))
    for c, name in enumerate(about):
        plus, minus = coordinates.copy(), coordinates.copy()
        plus[:, index[name]] += step
        minus[:, index[name]] -= step
        lengths = musculotendon_lengths(skeleton, apply_couplers(skeleton, np.concatenate([plus, minus])),
                                        names)
        for m, muscle in enumerate(names):
            values[:, m, c] = -(lengths[muscle][:count] - lengths[muscle][count:]) / (2 * step)
    return values


def _muscle_path(skeleton: Skeleton, muscle, coordinates, placements):
    """The muscle's final path at each pose: element sequence (P, E), final
    world positions (P, E, 3), OpenSim's ground locations (P, E, 3), the
    body of each element (E,) and the path's length (P,); E = path points +
    2 per active wrap. The length is musculotendon_lengths' (same calls)."""
    model = skeleton.model
    points, active = path_points(skeleton, muscle, coordinates, placements)
    bodies = [p.frame.body for p in muscle.path]
    wraps = [(model.wrap_objects[w.wrap_object], w) for w in muscle.wraps]
    wraps = [(wrap, path_wrap) for wrap, path_wrap in wraps if wrap.active]
    if not wraps:
        order = np.argsort(~active, axis=1, kind="stable")
        sequence = np.where(np.take_along_axis(active, order, axis=1), order, -1)
        return sequence, points, points, bodies, straight_path_length(points, active)
    frames = [wrap_frame(wrap, placements) for wrap, _ in wraps]
    path = compute_wrapped_path(points, active, wraps, frames)
    for wrap, _ in wraps:
        bodies += [wrap.body, wrap.body]
    return path.sequence, path.positions, path.ground_positions, bodies, path.length


def _block(skeleton, coordinates, names, about, used, spans, step) -> np.ndarray:
    """OpenSim's MomentArmSolver: a unit tension along the path's straight
    segments between points on different bodies (GeometryPath.produceForces),
    mapped onto the coordinate: r_j = sum over segments of
    u . (dp_from/dq_j - dp_to/dq_j), u the unit vector from point to point.
    The point velocities dp/dq_j are those of the points held fixed in
    their bodies (tangent points in the wrap object's body; moving path
    points move with their coordinate too), from each body's twist per unit
    coordinate speed; the directions use OpenSim's ground locations.
    Returns (moment arms (P, M, C), lengths (P, M))."""
    model = skeleton.model
    count = coordinates.shape[0]
    values = np.zeros((count, len(names), len(about)))
    lengths = np.empty((count, len(names)))
    bodies = set()
    for m in names:
        bodies |= _bodies_of(model, model.muscles[m])
    joints = joint_placements(skeleton, configurations(skeleton, coordinates),
                              [skeleton.body_joint[b] for b in bodies])
    here = bodies_on_joints(skeleton, joints, bodies)
    coupling = coordinate_coupling(skeleton, coordinates, used, step)
    twists = _body_twists(skeleton, coordinates, joints, bodies, coupling)
    body_id = {body: i for i, body in enumerate(sorted(bodies))}
    for m, muscle_name in enumerate(names):
        muscle = model.muscles[muscle_name]
        sequence, positions, ground, element_body, lengths[:, m] = _muscle_path(
            skeleton, muscle, coordinates, here)
        mine = [k for k, c in enumerate(used) if c in spans[muscle_name]]
        if not mine:
            continue
        # Every point held fixed in its body (tangent points in the wrap
        # object's body) and moved with it: v = v_0 + omega x p.
        velocity = np.empty((len(mine), count, positions.shape[1], 3))
        for e, body in enumerate(element_body):
            angular, linear = twists[body]
            velocity[:, :, e] = linear[mine] + np.cross(angular[mine], positions[:, e])
        for k, point in enumerate(muscle.path):
            if point.kind == "moving":
                velocity[:, :, k] += _moving_point_velocity(skeleton, point, coordinates,
                                                            coupling[mine], here, step)
        element_id = np.array([body_id[b] for b in element_body])
        first, second = sequence[:, :-1], sequence[:, 1:]
        present = (first >= 0) & (second >= 0)
        i1, i2 = np.maximum(first, 0), np.maximum(second, 0)
        counted = present & (element_id[i1] != element_id[i2])
        pose = np.arange(count)[:, None]
        direction = ground[pose, i2] - ground[pose, i1]
        with np.errstate(invalid="ignore", divide="ignore"):
            # OpenSim: NaN for coincident points.
            direction = direction / np.linalg.norm(direction, axis=-1, keepdims=True)
        direction = np.where(counted[..., None], direction, 0.0)
        relative = velocity[:, pose, i1] - velocity[:, pose, i2]  # (n, P, segments, 3)
        relative = np.where(counted[None, ..., None], relative, 0.0)
        arm = np.einsum("psi,npsi->np", direction, relative)
        for j, k in enumerate(mine):
            values[:, m, about.index(used[k])] = arm[j]
    return values, lengths


def coordinate_coupling(skeleton: Skeleton, coordinates: np.ndarray, about,
                        step: float = 1e-6) -> np.ndarray:
    """(A, P, n_coordinates): d q_c / d q_j for each independent coordinate
    j of ``about`` at coordinate values (P, n_coordinates), couplers
    satisfied: 1 on j itself, 0 on the other independent coordinates, the
    couplers' total derivative (central differences, ``step``) on the
    dependent ones."""
    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    count, n = coordinates.shape
    coupling = np.zeros((len(about), count, n))
    dependent = [index[c.dependent] for c in skeleton.model.couplers]
    for a, name in enumerate(about):
        j = index[name]
        if dependent:
            shift = np.zeros(n)
            shift[j] = step
            change = (apply_couplers(skeleton, coordinates + shift)
                      - apply_couplers(skeleton, coordinates - shift)) / (2.0 * step)
            coupling[a][:, dependent] = change[:, dependent]
        coupling[a][:, j] = 1.0
    return coupling


def _body_twists(skeleton: Skeleton, coordinates: np.ndarray, joints, bodies,
                 coupling: np.ndarray) -> dict:
    """{body: (angular (A, P, 3), linear (A, P, 3))}: the world velocity of a
    point p fixed in the body per unit speed of each coordinate of
    ``coupling`` (coordinate_coupling) is linear + angular x p. Each
    Pinocchio axis k adds f_k'(c) (dc/dq_j) times its own twist: (u_k,
    o_k x u_k) revolving about u_k through o_k, (0, u_k) sliding along it."""
    rotation, translation = joints
    slope = axis_slopes(skeleton, coordinates)
    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    driven_by = {d.index: index[d.coordinate] for d in skeleton.drivers}
    idx_q = skeleton.idx_qs
    zero = np.zeros(coupling.shape[:2] + (3,))
    cumulative = {0: (zero, zero)}  # ground
    for k in ancestor_joints(skeleton, [skeleton.body_joint[b] for b in bodies]):
        axis = rotation[k] @ skeleton.joint_axis[k]  # (P, 3) in ground
        i = idx_q[k]
        weight = (slope[:, i] * coupling[:, :, driven_by[i]])[..., None]  # (A, P, 1)
        angular, linear = cumulative[int(skeleton.parents[k])]
        if skeleton.joint_revolute[k]:
            cumulative[k] = (angular + weight * axis,
                             linear + weight * np.cross(translation[k], axis))
        else:
            cumulative[k] = (angular, linear + weight * axis)
    return {body: cumulative[skeleton.body_joint[body]] for body in bodies}


def _moving_point_velocity(skeleton, point, coordinates, coupling, here, step):
    """d(location in body)/dq_j of a MovingPathPoint in the world (n, P, 3),
    as OpenSim's getdPointdQ: each of x, y, z differentiated with respect to
    its own coordinate at the coordinate's unclamped value, and the whole
    vector credited to the x coordinate (GeometryPath.produceForces);
    ``coupling`` (n, P, n_coordinates): coordinate_coupling of the n
    coordinates."""
    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    count = coordinates.shape[0]
    n = coupling.shape[0]
    d_local = np.zeros((count, 3))
    for axis, entry in enumerate(point.location_functions):
        if entry is None or entry[0] is None:
            continue
        coordinate, function = entry
        value = coordinates[:, index[coordinate]]
        d_local[:, axis] = (function(value + step) - function(value - step)) / (2.0 * step)
    x_coordinate = point.location_functions[0][0] if point.location_functions[0] else None
    if x_coordinate is None:  # OpenSim credits nothing without an x coordinate
        return np.zeros((n, count, 3))
    rotation, _ = here[point.frame.body]
    d_world = np.einsum("pij,pj->pi", rotation, d_local @ point.frame.offset.rotation.T)
    return coupling[:, :, index[x_coordinate], None] * d_world[None]


def _bodies_of(model, muscle) -> set[str]:
    bodies = {p.frame.body for p in muscle.path}
    bodies.update(model.wrap_objects[w.wrap_object].body for w in muscle.wraps)
    return bodies
