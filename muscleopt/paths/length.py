"""Muscle path geometry over arrays of poses: path point positions in the
world, which points are active, and the musculotendon length.

As OpenSim's GeometryPath: the path is the active points in their declared
order (ConditionalPathPoint active while its coordinate is within range, with
a 1e-5 tolerance; MovingPathPoint locations are functions of their
coordinates, clamped into the coordinate's range), wrapped over the wrap
objects of the path, and the length is the sum of its segments, in order.

``musculotendon_lengths`` computes the placements of the bodies once, all
fixed path points of all its muscles on one body in one array operation, and
the straight lengths of all its unwrapped muscles with fixed points together;
``path_points`` and ``straight_path_length`` do the same arithmetic one muscle
at a time (the same bits).

Units: metres, radians.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

import numpy as np

from muscleopt.kinematics.skeleton import (Skeleton, body_frames, configurations, poses_last,
                                           walk)
from muscleopt.model.description import Muscle, WrapObject
from muscleopt.paths.wrapping import SAVED_SECONDS, wrapped_path_length

# OpenSim/Simulation/Model/ConditionalPathPoint.cpp isActive(): range +- 1e-5.
_CONDITIONAL_TOLERANCE = 1e-5

Placements = Mapping[str, tuple[np.ndarray, np.ndarray]]


def _world(rotation: np.ndarray, translation: np.ndarray, local: np.ndarray,
           out: np.ndarray | None = None) -> np.ndarray:
    """Points in the world (K, 3, n) from their body-frame ``local`` (K, 3) or
    (K, 3, P), poses last: ((R0 x + R1 y) + R2 z) + t, as Simbody's Vec3 sums."""
    if local.ndim == 2:
        local = local[:, :, None]
    if out is None:
        out = np.empty(np.broadcast_shapes((local.shape[0], 3, rotation.shape[-1]),
                                           local.shape))
    np.multiply(rotation[None, :, 0], local[:, 0, None], out=out)
    out += rotation[None, :, 1] * local[:, 1, None]
    out += rotation[None, :, 2] * local[:, 2, None]
    out += translation
    return out


def _in_body(point) -> np.ndarray:
    """A fixed point's location in its body (3,)."""
    offset = point.frame.offset
    return offset.rotation @ point.location + offset.translation


def _points(skeleton: Skeleton, muscle: Muscle, coordinates: np.ndarray, frames
            ) -> tuple[np.ndarray, np.ndarray]:
    """Poses-last world positions (K, 3, P) of the muscle's points and active (P, K)."""
    model = skeleton.model
    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    count = coordinates.shape[0]
    points = np.empty((len(muscle.path), 3, count))
    active = np.ones((count, len(muscle.path)), dtype=bool)
    for k, point in enumerate(muscle.path):
        rotation, translation = frames[point.frame.body]
        if point.kind == "moving":
            local = np.empty((1, 3, count))
            for axis, (coordinate, function) in enumerate(point.location_functions):
                if coordinate is None:
                    local[0, axis] = function(np.zeros(1))[0]
                    continue
                low, high = model.coordinates[coordinate].range
                local[0, axis] = function(np.clip(coordinates[:, index[coordinate]], low, high))
            offset = point.frame.offset
            in_body = _world(offset.rotation[:, :, None], offset.translation[:, None], local)
        else:
            in_body = _in_body(point)[None, :]
        points[k:k + 1] = _world(rotation, translation, in_body)
        if point.kind == "conditional":
            value = coordinates[:, index[point.coordinate]]
            low, high = point.range
            active[:, k] = ((value >= low - _CONDITIONAL_TOLERANCE)
                            & (value <= high + _CONDITIONAL_TOLERANCE))
    return points, active


def _in_poses(points: np.ndarray) -> np.ndarray:
    """Poses-last points (K, 3, P) as (P, K, 3), contiguous (one 2-d transpose)."""
    k, _, count = points.shape
    return points.reshape(3 * k, count).T.copy().reshape(count, k, 3)


def path_points(skeleton: Skeleton, muscle: Muscle, coordinates: np.ndarray,
                placements: Placements) -> tuple[np.ndarray, np.ndarray]:
    """World positions (P, K, 3) of the muscle's K declared path points, and
    whether each is active (P, K)."""
    frames = poses_last(placements, {p.frame.body for p in muscle.path})
    points, active = _points(skeleton, muscle, coordinates, frames)
    return _in_poses(points), active


def _segment_lengths(start: np.ndarray, end: np.ndarray, axis: int = 0) -> np.ndarray:
    """|end - start| over ``axis`` (of length 3): sqrt((x² + y²) + z²)."""
    segment = end - start
    segment *= segment
    x, y, z = (np.take(segment, i, axis=axis) for i in range(3))
    return np.sqrt((x + y) + z)


def straight_path_length(points: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Sum of the segments between consecutive active points (P,), in order."""
    count, k = active.shape
    # For each point, the index of the last active point before it.
    marks = np.where(active, np.arange(k), -1)
    last = np.maximum.accumulate(marks, axis=1)
    previous = np.concatenate([np.full((count, 1), -1), last[:, :-1]], axis=1)
    has_previous = active & (previous >= 0)
    rows = np.arange(count)[:, None]
    start = points[rows, np.maximum(previous, 0)]
    lengths = np.where(has_previous, _segment_lengths(start, points, axis=-1), 0.0)
    total = lengths[:, 0].copy()
    for column in range(1, k):
        total += lengths[:, column]
    return total


def wrap_frame(wrap: WrapObject, placements: Placements) -> tuple[np.ndarray, np.ndarray]:
    """The wrap surface's frame in the world: rotations (P,3,3), translations (P,3)."""
    rotation, translation = placements[wrap.body]
    return _wrap_frames([wrap], np.moveaxis(rotation, 0, -1), translation.T, rotation.shape[0])[0]


def _wrap_frames(wraps, rotation: np.ndarray, translation: np.ndarray, count: int) -> list:
    """World frames ((P, 3, 3), (P, 3), contiguous) of ``wraps`` on one body
    from its poses-last placement, all in one set of array operations."""
    local = np.array([w.placement.rotation for w in wraps])  # (W, 3, 3)
    offset = np.array([w.placement.translation for w in wraps])  # (W, 3)
    # [w, i, k, p] = sum over m of R[i, m, p] C_w[m, k], m in order; then t + R v_w.
    # Products into two buffers (fresh memory costs page faults: fewer arrays).
    shape = (len(wraps), 3, 3, rotation.shape[-1])
    rotations, term = np.empty(shape), np.empty(shape)
    np.multiply(rotation[None, :, 0, None, :], local[:, None, 0, :, None], out=rotations)
    for m in (1, 2):
        np.multiply(rotation[None, :, m, None, :], local[:, None, m, :, None], out=term)
        rotations += term
    moved = rotation[None, :, 0, :] * offset[:, 0, None, None]
    step = term[:, 0]
    for m in (1, 2):
        np.multiply(rotation[None, :, m, :], offset[:, m, None, None], out=step)
        moved += step
    moved += translation
    size = rotations.shape[-1]
    frames = []
    for w in range(len(wraps)):
        r = rotations[w].reshape(9, size).T.copy().reshape(size, 3, 3)
        t = moved[w].T.copy()
        if size != count:  # the same in every pose
            r, t = np.repeat(r, count, axis=0), np.repeat(t, count, axis=0)
        frames.append((r, t))
    return frames


@dataclass(frozen=True)
class _Layout:
    """How ``musculotendon_lengths`` batches a list of muscles (built once a list)."""

    bodies: tuple[str, ...]  # bodies of the points and active wraps
    blocks: tuple  # (body, first row, local points (Kb, 3)) of the fixed points
    columns: Mapping[str, np.ndarray]  # muscle with fixed points only -> its rows
    wraps: Mapping[str, tuple]  # body -> active wrap objects on it of the wrapped muscles
    last_use: Mapping[str, tuple]  # muscle -> wrap objects no later muscle uses
    straight: tuple[str, ...]  # of those, the unwrapped ones
    starts: np.ndarray  # (S, M) segment start columns of the straight muscles, padded
    ends: np.ndarray  # (S, M)


def _layout(skeleton: Skeleton, names: tuple[str, ...]) -> _Layout:
    memo = skeleton.memo.get(("lengths", names))
    if memo is not None:
        return memo
    model = skeleton.model
    bodies: dict[str, None] = {}
    on_body: dict[str, list] = {}
    fixed = []
    for name in names:
        muscle = model.muscles[name]
        for point in muscle.path:
            bodies[point.frame.body] = None
        for w in muscle.wraps:
            bodies[model.wrap_objects[w.wrap_object].body] = None
        if all(p.kind == "fixed" for p in muscle.path):
            fixed.append(name)
            for k, point in enumerate(muscle.path):
                on_body.setdefault(point.frame.body, []).append((name, k, _in_body(point)))
    blocks, columns, first = [], {n: np.empty(len(model.muscles[n].path), dtype=int)
                                  for n in fixed}, 0
    for body, entries in on_body.items():
        blocks.append((body, first, np.array([e[2] for e in entries])))
        for c, (name, k, _) in enumerate(entries):
            columns[name][k] = first + c
        first += len(entries)
    straight = tuple(n for n in fixed if not any(model.wrap_objects[w.wrap_object].active
                                                 for w in model.muscles[n].wraps))
    depth = max((len(columns[n]) - 1 for n in straight), default=0)
    starts = np.zeros((depth, len(straight)), dtype=int)
    ends = np.zeros((depth, len(straight)), dtype=int)
    for m, name in enumerate(straight):
        col = columns[name]
        starts[:, m] = ends[:, m] = col[-1]  # padding: a zero-length segment
        starts[:len(col) - 1, m], ends[:len(col) - 1, m] = col[:-1], col[1:]
    surfaces: dict[str, dict] = {}
    for name in names:
        for w in model.muscles[name].wraps:
            wrap = model.wrap_objects[w.wrap_object]
            if wrap.active:
                surfaces.setdefault(wrap.body, {})[wrap.name] = wrap
    wraps = {body: tuple(on.values()) for body, on in surfaces.items()}
    last: dict[str, str] = {}  # wrap object -> its last muscle in the list
    for name in names:
        if name not in straight:
            for w in model.muscles[name].wraps:
                if model.wrap_objects[w.wrap_object].active:
                    last[w.wrap_object] = name
    last_use: dict[str, list] = {}
    for wrap, name in last.items():
        last_use.setdefault(name, []).append(wrap)
    # A body's frames are made together: keep them until all of them are done.
    for body, on in wraps.items():
        final = max((names.index(last[w.name]) for w in on))
        for w in on:
            last_use[last[w.name]].remove(w.name)
            last_use.setdefault(names[final], []).append(w.name)
    layout = _Layout(tuple(bodies), tuple(blocks), columns, wraps,
                     {n: tuple(w) for n, w in last_use.items() if w}, straight, starts, ends)
    skeleton.memo[("lengths", names)] = layout
    return layout


def musculotendon_lengths(skeleton: Skeleton, coordinates: np.ndarray,
                          muscles: Iterable[str] | None = None,
                          q: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Musculotendon length (P,) of each muscle for full coordinate values
    (P, n_coordinates)."""
    model = skeleton.model
    names = tuple(model.muscles if muscles is None else muscles)
    if model.length_engine is not None:  # lengths defined by another engine (MJCF: MuJoCo)
        return model.length_engine.lengths(skeleton.coordinate_names, coordinates, list(names))
    layout = _layout(skeleton, names)
    joints = [skeleton.body_joint[b] for b in layout.bodies]
    if q is None:
        q = configurations(skeleton, coordinates, joints)
    count = coordinates.shape[0]
    frames = body_frames(skeleton, *walk(skeleton, q, joints), layout.bodies)
    fixed = np.empty((sum(b[2].shape[0] for b in layout.blocks), 3, count))
    for body, first, local in layout.blocks:
        _world(*frames[body], local, out=fixed[first:first + local.shape[0]])
    lengths: dict[str, np.ndarray] = {}
    if layout.straight:
        segments = _segment_lengths(fixed[layout.starts], fixed[layout.ends], axis=2)  # (S, M, P)
        total = segments[0].copy()
        for row in segments[1:]:
            total += row
        lengths.update(zip(layout.straight, total))
    # Each body's wrap frames made when first needed and dropped after their
    # last muscle: less memory alive, so fewer fresh pages.
    wrap_frames: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name in names:
        if name in lengths:
            continue
        muscle = model.muscles[name]
        if name in layout.columns:
            points = _in_poses(fixed[layout.columns[name]])
            active = np.ones(points.shape[:2], dtype=bool)
        else:
            points, active = _points(skeleton, muscle, coordinates, frames)
            points = _in_poses(points)
        # Inactive wrap objects are left out of the path, as OpenSim does.
        wraps = [(model.wrap_objects[w.wrap_object], w) for w in muscle.wraps]
        wraps = [(wrap, path_wrap) for wrap, path_wrap in wraps if wrap.active]
        if not wraps:
            lengths[name] = straight_path_length(points, active)
            continue
        for wrap, _ in wraps:
            if wrap.name not in wrap_frames:
                on_body = layout.wraps[wrap.body]
                wrap_frames.update(zip((w.name for w in on_body),
                                       _wrap_frames(on_body, *frames[wrap.body], count)))
        lengths[name] = wrapped_path_length(points, active, wraps,
                                            [wrap_frames[wrap.name] for wrap, _ in wraps])
        for wrap in layout.last_use.get(name, ()):
            del wrap_frames[wrap]
    return {name: lengths[name] for name in names}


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


def compiled_wrap_savings(model, poses: Mapping[str, int]) -> float:
    """CPU seconds the compiled wrap kernels would save over the numpy code
    on the lengths of the muscles of ``poses`` (muscle -> pose count): each
    wrapped muscle-pose at its dearest active surface's rate
    (muscleopt.paths.wrapping.SAVED_SECONDS). An estimate, for deciding
    whether numba's start-up pays."""
    seconds = 0.0
    for name, count in poses.items():
        types = [model.wrap_objects[w.wrap_object].type for w in model.muscles[name].wraps
                 if model.wrap_objects[w.wrap_object].active]
        seconds += count * max((SAVED_SECONDS.get(t, 0.0) for t in types), default=0.0)
    return seconds
