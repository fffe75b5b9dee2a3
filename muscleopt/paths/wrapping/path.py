"""OpenSim's GeometryPath wrapping (OpenSim/Simulation/Model/GeometryPath.cpp,
4.6: computePath, applyWrapObjects, calcPathLengthChange,
calcLengthAfterPathComputation), vectorized over poses.

Per pose, the path starts as the active path points in order. Each PathWrap,
in order, removes its two wrap points from the path, tries every segment of
the path within its range (segments may end at other wraps' tangent points;
not a segment between two points of its own surface), and keeps the first
segment that must wrap (MANDATORY_WRAP) or else the one whose wrap lengthens
the path least; its tangent points are inserted into that segment. (A surface
whose rows are independent, WrapSurface.independent_rows, gets all segments of
a pass in one call; the segments OpenSim would not have tried are dropped.) With two
or more wraps this repeats, up to 8 times, until the length changes by less
than 0.5 mm, swapping the first two wraps once if the first did not wrap and
the second had an end point inside. The length is the sum of the straight
segments plus, between the two tangent points of a surface, the surface
length.

Stale ground locations: OpenSim measures path lengths with
Point::getLocationInGround, which caches each point's ground location in a
Position-stage cache variable on first use; PathWrapPoint::setLocation does
not invalidate it. So within one pose, once a wrap point's ground location
has been used (by calcPathLengthChange, or by the length computed after each
pass), later passes move the point (the surfaces see the new location) but
lengths keep using the first one. This only matters with two or more wraps
on a path (one wrap: one pass, points used once). ``opensim_cache=True``
(default) reproduces it; False measures the final points.

State: OpenSim keeps each PathWrap's previous result (_previousWrap) and
passes it to the surfaces; the surfaces overwrite every value they use
(its stored scale factor is never copied and stays NaN, so reused points are
NaN). Each pose here is computed on its own; no result depends on history.

Compiled: when the kernel policy allows it (``_compiled``) and every wrap of
the path has a compiled surface kernel, ``_path_kernel`` computes all this
pose by pose, the same operations in the same order (the same bits); the
numpy code here is the reference and the route without numba.

Units: metres.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from muscleopt.model.description import PathWrap, WrapObject

from ._common import INSIDE_RADIUS, MANDATORY_WRAP, NO_WRAP, WRAPPED, WrapResult, norm
from ._compiled import kernel_module
from .surfaces import wrap_surface

_MAX_ITERATIONS = 8          # applyWrapObjects, with two or more wraps
_CONVERGED = 0.0005          # m, change of the path length that ends the iterations


def wrap_segment(wrap_object: WrapObject, method: str, p1: np.ndarray, p2: np.ndarray,
                 single_wrap: bool = True) -> WrapResult:
    """Wrap segments p1->p2 ((N, 3), in the surface frame) over ``wrap_object``
    (its surface from muscleopt.paths.wrapping.surfaces)."""
    return _surface(wrap_object).wrap(p1, p2, wrap_object.dimensions, wrap_object.quadrant,
                                      method, single_wrap)


def _surface(wrap_object: WrapObject):
    surface = wrap_surface(wrap_object.type)
    if surface is None:
        raise ValueError(f"{wrap_object.source}: unsupported wrap object type {wrap_object.type!r}")
    return surface


@dataclass(frozen=True)
class WrappedPath:
    """The wrapped path of P poses over W wraps.

    ``length`` (P,); per wrap (in the path's order): ``wrapped`` (P, W) whether
    its tangent points are in the final path, ``r1``, ``r2`` (P, W, 3) the
    tangent points in the world (NaN where not wrapped), ``wrap_length``
    (P, W) the length on the surface; ``iterations`` (P,) passes made.
    The final path: ``sequence`` (P, K + 2W) element indices in path order,
    padded with -1 (element k < K is path point k, K + 2w and K + 2w + 1 are
    wrap w's tangent points), ``positions`` (P, K + 2W, 3) their final world
    locations and ``ground_positions`` the ones OpenSim's getLocationInGround
    returns (stale for wrap points, see the module notes)."""

    length: np.ndarray
    wrapped: np.ndarray
    r1: np.ndarray
    r2: np.ndarray
    wrap_length: np.ndarray
    iterations: np.ndarray
    sequence: np.ndarray | None = None
    positions: np.ndarray | None = None
    ground_positions: np.ndarray | None = None


def wrapped_path_length(points, active, wraps, wrap_frames, opensim_cache: bool = True
                        ) -> np.ndarray:
    """Total path length (P,) in metres, as OpenSim's GeometryPath computes it.

    points: (P, K, 3) world positions of the muscle's K path points (all
    declared points, in order); active: (P, K) bool; wraps: sequence of
    (WrapObject, PathWrap) in the path's order; wrap_frames: for each wrap,
    (rotation (P, 3, 3), translation (P, 3)) of the surface frame in the world;
    opensim_cache: reproduce OpenSim's stale wrap-point ground locations
    (see the module notes)."""
    compiled = _compiled_path(points, active, wraps, wrap_frames, opensim_cache, details=False)
    if compiled is not None:
        return compiled[0]
    return compute_wrapped_path(points, active, wraps, wrap_frames, opensim_cache).length


def compute_wrapped_path(points, active, wraps: Sequence[tuple[WrapObject, PathWrap]],
                         wrap_frames, opensim_cache: bool = True) -> WrappedPath:
    """As :func:`wrapped_path_length`, with the wraps' details."""
    compiled = _compiled_path(points, active, wraps, wrap_frames, opensim_cache)
    if compiled is not None:
        length, wrapped, iterations, seq, pos, ground, elem_len = compiled
        K = seq.shape[1] - 2 * len(wraps)
        r1 = np.where(wrapped[..., None], pos[:, K::2], np.nan)
        r2 = np.where(wrapped[..., None], pos[:, K + 1::2], np.nan)
        wrap_length = np.where(wrapped, elem_len[:, K + 1::2], 0.0)
        return WrappedPath(length, wrapped, r1, r2, wrap_length, iterations, seq, pos, ground)
    points = np.asarray(points, float)
    active = np.asarray(active, bool)
    P, K = active.shape
    W = len(wraps)
    E = K + 2 * W                               # elements: K points, 2 per wrap
    frames = _frames(wrap_frames, P, W)
    names = {}
    elem_obj = np.full(E, -1)
    for w, (wo, _) in enumerate(wraps):
        elem_obj[K + 2 * w: K + 2 * w + 2] = names.setdefault(wo.name, len(names))
    pos = np.full((P, E, 3), np.nan)
    pos[:, :K] = points
    elem_len = np.zeros((P, E))
    seq = _compact(np.broadcast_to(np.arange(E), (P, E)).copy(),
                   np.concatenate([active, np.zeros((P, 2 * W), bool)], axis=1))
    wrapped = np.zeros((P, W), bool)
    iterations = np.zeros(P, int)
    # One wrap: one pass, each wrap point located once, at its final place.
    ground = _GroundCache(pos, K, opensim_cache and W >= 2)
    if W:
        path = _PathState(sequence=seq, position=pos, element_length=elem_len,
                          element_object=elem_obj, active=active, wraps=tuple(wraps),
                          frames=tuple(frames), wrapped=wrapped,
                          running=np.ones(P, bool), ground=ground)
        length = _apply_wraps(path, iterations)
    else:
        length = _path_length(seq, ground, elem_len, elem_obj)
    r1 = np.where(wrapped[..., None], pos[:, K::2], np.nan) if W else np.zeros((P, 0, 3))
    r2 = np.where(wrapped[..., None], pos[:, K + 1::2], np.nan) if W else np.zeros((P, 0, 3))
    wrap_length = np.where(wrapped, elem_len[:, K + 1::2], 0.0) if W else np.zeros((P, 0))
    return WrappedPath(length, wrapped, r1, r2, wrap_length, iterations, seq, pos,
                       ground.value if ground.stale else pos)


def _frames(wrap_frames, P, W):
    """The wrap frames broadcast to the P poses."""
    frames = []
    for rot, trans in wrap_frames:
        frames.append((np.broadcast_to(np.asarray(rot, float), (P, 3, 3)),
                       np.broadcast_to(np.asarray(trans, float), (P, 3))))
    if len(frames) != W:
        raise ValueError(f"{W} wraps but {len(frames)} wrap frames")
    return frames


def _compiled_path(points, active, wraps, wrap_frames, opensim_cache, details=True):
    """The compiled path's arrays (_path_kernel.compute: the same results bit
    for bit) when the kernel policy allows it and every wrap's surface has a
    compiled kernel; else None. details False: the lengths only."""
    kernel = kernel_module("_path_kernel")
    if kernel is None or not all(kernel.surface_code(wo) is not None for wo, _ in wraps):
        return None
    points = np.asarray(points, float)
    active = np.asarray(active, bool)
    frames = _frames(wrap_frames, active.shape[0], len(wraps))
    return kernel.compute(points, active, wraps, frames, opensim_cache, details)


class _GroundCache:
    """Ground locations as OpenSim's getLocationInGround returns them: path
    points always current; a wrap point's value frozen at its first use."""

    def __init__(self, pos, K, stale):
        self.pos = pos
        self.stale = stale
        if stale:
            self.value = pos.copy()
            self.cached = np.zeros(pos.shape[:2], bool)
            self.cached[:, :K] = True

    def get(self, rows, elems):
        """Ground locations of elements ``elems`` of poses ``rows`` (caching them)."""
        if not self.stale:
            return self.pos[rows, elems]
        new = ~self.cached[rows, elems]
        if new.any():
            r, e = np.broadcast_arrays(rows, elems)
            r, e = r[new], e[new]
            self.value[r, e] = self.pos[r, e]
            self.cached[r, e] = True
        return self.value[rows, elems]


@dataclass(frozen=True, eq=False)
class _PathState:
    """The working arrays of one wrapped-path computation over P poses, which
    applying the wraps updates in place. Elements: the K path points, then
    two per wrap (its tangent points).

    ``sequence`` (P, E): the current path as element indices, -1 padded;
    ``position`` (P, E, 3): element positions in the world;
    ``element_length`` (P, E): surface length ending at a wrap's second point;
    ``element_object`` (E,): the wrap-object index of each element (-1: a path point);
    ``active`` (P, K): active path points; ``wraps``, ``frames``: per wrap, in
    the path's order, (WrapObject, PathWrap) and the surface frame
    (rotation (P, 3, 3), translation (P, 3)); ``wrapped`` (P, W): the wrap's
    tangent points are in the path; ``running`` (P,): poses still iterating;
    ``ground``: getLocationInGround's values."""

    sequence: np.ndarray
    position: np.ndarray
    element_length: np.ndarray
    element_object: np.ndarray
    active: np.ndarray
    wraps: tuple
    frames: tuple
    wrapped: np.ndarray
    running: np.ndarray
    ground: "_GroundCache"

    @property
    def single_wrap(self) -> bool:
        return len(self.wraps) == 1


def _apply_wraps(path: _PathState, iterations: np.ndarray) -> np.ndarray:
    """GeometryPath::applyWrapObjects on all poses; counts the passes made.
    Returns the path length (P,) after the last pass, which is the final one
    (a pose's path changes only in a pass, and every pass ends measuring)."""
    P = path.active.shape[0]
    W = len(path.wraps)
    order = np.tile(np.arange(W), (P, 1))  # wrap applied at each position of the order
    running = path.running
    last = np.full(P, np.inf)
    for pass_number in range(1 if W < 2 else _MAX_ITERATIONS):
        if not running.any():
            break
        iterations[running] += 1
        actions = np.zeros((P, W), np.int8)  # WrapAction of each position's wrap, this pass
        for position in range(W):
            # The wraps at this position, in order (np.unique would import numpy.ma: 20 ms).
            for wrap_index in np.flatnonzero(np.bincount(order[running, position], minlength=W)):
                rows = np.flatnonzero(running & (order[:, position] == wrap_index))
                if rows.size:
                    _apply_one(path, wrap_index, rows, actions[:, position])
        length = _path_length(path.sequence, path.ground, path.element_length, path.element_object)
        running &= ~(np.abs(length - last) < _CONVERGED)
        last = length
        if pass_number == 0 and W > 1:
            swap = running & (actions[:, 0] == NO_WRAP) & (actions[:, 1] == INSIDE_RADIUS)
            if swap.any():
                order[swap, 0], order[swap, 1] = 1, 0
                _remove_wrap(path, np.flatnonzero(swap), 0)
    return last


def _apply_one(path: _PathState, wrap_index: int, rows: np.ndarray, actions: np.ndarray) -> None:
    """Apply wrap ``wrap_index`` to the poses ``rows``: remove its tangent
    points, try every segment in its range and insert the best wrap's
    tangent points. ``actions`` (P,) receives the WrapAction per pose."""
    seq, pos, elem_len, elem_obj = (path.sequence, path.position, path.element_length,
                                    path.element_object)
    active, ground = path.active, path.ground
    P, K = active.shape
    wrap_object, path_wrap = path.wraps[wrap_index]
    _remove_wrap(path, rows, wrap_index)
    if not wrap_object.active:
        return
    # The range (1-based; < 1 means the first / last point), then the first
    # and last active points within it.
    lo = path_wrap.range[0] - 1 if path_wrap.range[0] >= 1 else 0
    hi = path_wrap.range[1] - 1 if path_wrap.range[1] >= 1 else K - 1
    hi = min(hi, K - 1)
    sub = active[rows, lo:hi + 1] if hi >= lo else np.zeros((rows.size, 0), bool)
    has = sub.any(axis=1) if sub.shape[1] else np.zeros(rows.size, bool)
    # No active point in the range: OpenSim returns from applyWrapObjects,
    # leaving the path as it is for this pose.
    if not has.all():
        path.running[rows[~has]] = False
        rows, sub = rows[has], sub[has]
    if rows.size == 0:
        return
    first = lo + np.argmax(sub, axis=1)
    last = hi - np.argmax(sub[:, ::-1], axis=1)
    s = seq[rows]
    start = np.argmax(s == first[:, None], axis=1)
    end = np.argmax(s == last[:, None], axis=1)
    n = rows.size
    width = int(end.max())
    if width == 0:
        return
    # Segment j of a pose runs from s[j] to s[j + 1]; it is tried when it lies
    # within the range and its ends are not two points of one surface.
    e1, e2 = s[:, :width], s[:, 1:width + 1]
    o1, o2 = elem_obj[np.maximum(e1, 0)], elem_obj[np.maximum(e2, 0)]
    column = np.arange(width)
    eligible = ((start[:, None] <= column) & (column < end[:, None])
                & ((o1 < 0) | (o2 < 0) | (o1 != o2)))
    tried = _try_segments(path, wrap_index, rows, eligible, e1, e2)
    if tried is None:
        return
    pk, pj, res, r1, r2 = tried
    # OpenSim stops at a pose's first MANDATORY_WRAP segment: the segments
    # after it were not tried (a batched call computed them anyway).
    must = res.status == MANDATORY_WRAP
    if must.any():
        first_must = np.full(n, width)
        np.minimum.at(first_must, pk[must], pj[must])
        tried_here = pj <= first_must[pk]
        if not tried_here.all():
            pk, pj, r1, r2 = pk[tried_here], pj[tried_here], r1[tried_here], r2[tried_here]
            res = WrapResult(res.status[tried_here], res.r1[tried_here], res.r2[tried_here],
                             res.length[tried_here], res.has_path[tried_here])
            must = must[tried_here]
    status = res.status
    # The WrapAction of a pose is its last tried segment's.
    last_tried = np.full(n, -1)
    np.maximum.at(last_tried, pk, np.arange(pk.size))
    done = last_tried >= 0
    actions[rows[done]] = status[last_tried[done]]
    # calcPathLengthChange (only for WRAPPED results): wrapped minus
    # straight length of the segment, with getLocationInGround's values.
    maybe = np.flatnonzero(status == WRAPPED)
    chosen = np.full(n, -1)
    if maybe.size:
        km, jm = pk[maybe], pj[maybe]
        ga = ground.get(rows[km], e1[km, jm])
        gb = ground.get(rows[km], e2[km, jm])
        change = (norm(ga - r1[maybe]) + res.length[maybe] + norm(gb - r2[maybe])
                  - norm(ga - gb))
        # The least lengthening per pose, the first segment among equals
        # (OpenSim's strict <; NaN never taken).
        ok = change < np.inf
        if ok.any():
            c, change, km = maybe[ok], change[ok], km[ok]
            order = np.lexsort((c, change, km))
            c, km = c[order], km[order]
            lead = np.ones(c.size, bool)
            lead[1:] = km[1:] != km[:-1]
            chosen[km[lead]] = c[lead]
    if must.any():  # a MANDATORY_WRAP segment is taken whatever the others gave
        mi = np.flatnonzero(must)
        chosen[pk[mi]] = mi
    # Insert the chosen wrap's tangent points before the segment's second point.
    keep = np.flatnonzero(chosen >= 0)
    c = chosen[keep]
    wraps = res.has_path[c]
    keep, c = keep[wraps], c[wraps]
    if keep.size == 0:
        return
    poses = rows[keep]
    w1, w2 = K + 2 * wrap_index, K + 2 * wrap_index + 1
    seq[poses] = _insert(seq[poses], pj[c] + 1, w1, w2)
    pos[poses, w1] = r1[c]
    pos[poses, w2] = r2[c]
    elem_len[poses, w1] = 0.0
    elem_len[poses, w2] = res.length[c]
    path.wrapped[poses, wrap_index] = True


def _try_segments(path: _PathState, wrap_index: int, rows, eligible, e1, e2):
    """Wrap the eligible segments (n, width) of poses ``rows`` over the
    surface: (pose k, segment j) of each tried segment in segment-major order,
    the WrapResult, and its tangent points in the world; None if none.

    A surface whose rows are independent gets every eligible segment in one
    call (results the same bit for bit; the segments after a pose's first
    MANDATORY_WRAP are computed but dropped by the caller). Others are called
    segment by segment on the poses without a MANDATORY_WRAP yet, as OpenSim."""
    wrap_object, path_wrap = path.wraps[wrap_index]
    surface = _surface(wrap_object)
    rot, trans = path.frames[wrap_index]
    pos = path.position

    def wrap(k, j):
        poses = rows[k]
        R, t = rot[poses], trans[poses]
        a, b = pos[poses, e1[k, j]], pos[poses, e2[k, j]]
        res = surface.wrap(_to_local(R, t, a), _to_local(R, t, b), wrap_object.dimensions,
                           wrap_object.quadrant, path_wrap.method, path.single_wrap)
        return res, _to_world(R, t, res.r1), _to_world(R, t, res.r2)

    if surface.independent_rows:
        pj, pk = np.nonzero(eligible.T)  # segment-major
        if pk.size == 0:
            return None
        res, r1, r2 = wrap(pk, pj)
        return pk, pj, res, r1, r2
    parts = []
    mandatory = np.zeros(rows.size, bool)
    for j in range(eligible.shape[1]):
        k = np.flatnonzero(eligible[:, j] & ~mandatory)
        if k.size == 0:
            continue
        res, r1, r2 = wrap(k, np.full(k.size, j))
        parts.append((k, np.full(k.size, j), res, r1, r2))
        mandatory[k[res.status == MANDATORY_WRAP]] = True
    if not parts:
        return None
    if len(parts) == 1:
        return parts[0]
    cat = lambda i: np.concatenate([p[i] for p in parts])
    res = WrapResult(*(np.concatenate([getattr(p[2], f) for p in parts])
                       for f in ("status", "r1", "r2", "length", "has_path")))
    return cat(0), cat(1), res, cat(3), cat(4)


def _to_local(R, t, x):
    """World points x (n, 3) in the frames (R (n, 3, 3), t (n, 3))."""
    return np.einsum("nji,nj->ni", R, x - t)


def _to_world(R, t, x):
    return np.einsum("nij,nj->ni", R, x) + t


def _compact(seq, keep):
    """Move the kept entries of each row to the front, in order; pad with -1."""
    keep = keep & (seq >= 0)
    out = np.full_like(seq, -1)
    rows, columns = np.nonzero(keep)
    out[rows, np.cumsum(keep, axis=1)[rows, columns] - 1] = seq[rows, columns]
    return out


def _remove_wrap(path: _PathState, rows: np.ndarray, w: int) -> None:
    """Take wrap w's tangent points out of the paths of poses ``rows`` (those
    that hold them: exactly where ``wrapped`` says so)."""
    rows = rows[path.wrapped[rows, w]]
    if rows.size == 0:
        return
    K = path.active.shape[1]
    s = path.sequence[rows]
    path.sequence[rows] = _compact(s, (s != K + 2 * w) & (s != K + 2 * w + 1))
    path.wrapped[rows, w] = False


def _insert(s, at, w1, w2):
    """Insert w1, w2 at column ``at`` of each row (the last two entries, -1, drop off)."""
    cols = np.arange(s.shape[1])[None, :]
    at = at[:, None]
    src = np.where(cols < at, cols, cols - 2)
    out = np.take_along_axis(s, np.clip(src, 0, None), axis=1)
    out = np.where(cols == at, w1, out)
    return np.where(cols == at + 1, w2, out)


def _path_length(seq, ground, elem_len, elem_obj):
    """calcLengthAfterPathComputation: straight pieces, and the surface length
    between two consecutive points of the same wrap object."""
    P = seq.shape[0]
    rows = np.arange(P)[:, None]
    if ground.stale:  # every point of the path is located
        present = seq >= 0
        ground.get(np.broadcast_to(rows, seq.shape)[present], seq[present])
    index = np.maximum(seq, 0)
    located = ground.get(rows, index)  # (P, E, 3), gathered once
    ok = (seq[:, :-1] >= 0) & (seq[:, 1:] >= 0)
    obj = elem_obj[index]
    o1, o2 = obj[:, :-1], obj[:, 1:]
    same = (o1 >= 0) & (o1 == o2)
    straight = norm(located[:, :-1] - located[:, 1:])
    piece = np.where(same, elem_len[rows, index[:, 1:]], straight)
    return np.where(ok, piece, 0.0).sum(axis=1)
