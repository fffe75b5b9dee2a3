"""Muscle path geometry over arrays of poses: path point positions in the
world, which points are active, and the musculotendon length.

As OpenSim's GeometryPath: the path is the active points in their declared
order (ConditionalPathPoint active while its coordinate is within range, with
a 1e-5 tolerance; MovingPathPoint locations are functions of their
coordinates, clamped into the coordinate's range), wrapped over the wrap
objects of the path, and the length is the sum of its segments.

Units: metres, radians.
"""
from __future__ import annotations

from typing import Iterable, Mapping

import numpy as np

from muscleopt.kinematics.skeleton import Skeleton, body_placements, configurations
from muscleopt.model.description import Muscle, WrapObject
from muscleopt.paths.wrapping import wrapped_path_length

# OpenSim/Simulation/Model/ConditionalPathPoint.cpp isActive(): range +- 1e-5.
_CONDITIONAL_TOLERANCE = 1e-5

Placements = Mapping[str, tuple[np.ndarray, np.ndarray]]


def path_points(skeleton: Skeleton, muscle: Muscle, coordinates: np.ndarray,
                placements: Placements) -> tuple[np.ndarray, np.ndarray]:
    """World positions (P, K, 3) of the muscle's K declared path points, and
    whether each is active (P, K)."""
    model = skeleton.model
    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    count = coordinates.shape[0]
    points = np.empty((count, len(muscle.path), 3))
    active = np.ones((count, len(muscle.path)), dtype=bool)
    for k, point in enumerate(muscle.path):
        rotation, translation = placements[point.frame.body]
        offset = point.frame.offset
        if point.kind == "moving":
            local = np.empty((count, 3))
            for axis, (coordinate, function) in enumerate(point.location_functions):
                if coordinate is None:
                    local[:, axis] = function(np.zeros(1))[0]
                    continue
                low, high = model.coordinates[coordinate].range
                value = np.clip(coordinates[:, index[coordinate]], low, high)
                local[:, axis] = function(value)
            in_body = local @ offset.rotation.T + offset.translation
            points[:, k] = np.einsum("pij,pj->pi", rotation, in_body) + translation
        else:
            in_body = offset.rotation @ point.location + offset.translation
            points[:, k] = rotation @ in_body + translation
        if point.kind == "conditional":
            value = coordinates[:, index[point.coordinate]]
            low, high = point.range
            active[:, k] = (value >= low - _CONDITIONAL_TOLERANCE) & (value <= high + _CONDITIONAL_TOLERANCE)
    return points, active


def straight_path_length(points: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Sum of the segments between consecutive active points (P,)."""
    count, k = active.shape
    # For each point, the index of the last active point before it.
    marks = np.where(active, np.arange(k), -1)
    last = np.maximum.accumulate(marks, axis=1)
    previous = np.concatenate([np.full((count, 1), -1), last[:, :-1]], axis=1)
    has_previous = active & (previous >= 0)
    rows = np.arange(count)[:, None]
    segment = points - points[rows, np.maximum(previous, 0)]
    return np.where(has_previous, np.linalg.norm(segment, axis=-1), 0.0).sum(axis=1)


def wrap_frame(wrap: WrapObject, placements: Placements) -> tuple[np.ndarray, np.ndarray]:
    """The wrap surface's frame in the world: rotations (P,3,3), translations (P,3)."""
    rotation, translation = placements[wrap.body]
    return (rotation @ wrap.placement.rotation,
            rotation @ wrap.placement.translation + translation)


def musculotendon_lengths(skeleton: Skeleton, coordinates: np.ndarray,
                          muscles: Iterable[str] | None = None,
                          q: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Musculotendon length (P,) of each muscle for full coordinate values
    (P, n_coordinates)."""
    model = skeleton.model
    names = list(model.muscles if muscles is None else muscles)
    if model.length_engine is not None:  # lengths defined by another engine (MJCF: MuJoCo)
        return model.length_engine.lengths(skeleton.coordinate_names, coordinates, names)
    if q is None:
        q = configurations(skeleton, coordinates)
    bodies = set()
    for name in names:
        muscle = model.muscles[name]
        bodies.update(p.frame.body for p in muscle.path)
        bodies.update(model.wrap_objects[w.wrap_object].body for w in muscle.wraps)
    placements = body_placements(skeleton, q, bodies)
    return {name: muscle_length(skeleton, model.muscles[name], coordinates, placements)
            for name in names}


def muscle_length(skeleton: Skeleton, muscle: Muscle, coordinates: np.ndarray,
                  placements: Placements) -> np.ndarray:
    points, active = path_points(skeleton, muscle, coordinates, placements)
    # Inactive wrap objects are left out of the path, as OpenSim does.
    wraps = [(skeleton.model.wrap_objects[w.wrap_object], w) for w in muscle.wraps]
    wraps = [(wrap, path_wrap) for wrap, path_wrap in wraps if wrap.active]
    if not wraps:
        return straight_path_length(points, active)
    frames = [wrap_frame(wrap, placements) for wrap, _ in wraps]
    return wrapped_path_length(points, active, wraps, frames)
