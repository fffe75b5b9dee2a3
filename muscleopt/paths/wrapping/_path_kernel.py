"""path.py's wrapped path (OpenSim's GeometryPath::applyWrapObjects and
calcLengthAfterPathComputation) pose by pose in scalar code, compiled with
numba: the same decisions and the same floating-point operations in the same
order as path.py's numpy code, so the results are the same bit for bit
(checked by tests/test_wrap_kernels.py). Imported only through ``_compiled``.

Per pose: the path is the active points in order; each wrap, in the order
of the pass, takes its tangent points out, wraps the segments of its range
(not one between two points of one surface) until the first MANDATORY_WRAP,
and inserts the tangent points of that one, or of the least lengthening
(strict <); with two or more wraps up to 8 passes until the length changes
by less than 0.5 mm, the first two wraps swapped once after the first pass
(first NO_WRAP, second INSIDE_RADIUS). Lengths use getLocationInGround's
values, stale for wrap points when there are two or more wraps
(path.py's notes).

The orders of the sums are numpy's: the frame transforms are path.py's
einsums ("nji,nj->ni": (x + y) + z; "nij,nj->ni": (x + z) + y, then + t),
norms _common.norm's ((x + z) + y), and the path length np.sum over the
E - 1 pieces of a row (pairwise: a plain left-to-right loop under 8
pieces, eight partial sums from 8 on).

Surfaces: each type has a per-segment kernel ``wrap_segment`` (the contract
in ``_compiled``), called by its type code. A surface whose kernel module is
not there gets a stub here and is not listed in COMPILED_SURFACES, so the
path never routes it to this kernel.

numba's cache keys a function on its own file only: code inlined from the
surface kernels would stay stale when they change (or appear). So the
kernel carries a fingerprint of the surface kernels' sources, compiled in as
a constant; ``warm_up`` compares it and recompiles (and re-caches) on a
mismatch.

Units: metres.
"""
from __future__ import annotations

import dataclasses
import importlib
import zlib
from pathlib import Path

import numpy as np
from numba import njit

from ._common import INSIDE_RADIUS, MANDATORY_WRAP, NO_WRAP, WRAPPED, parse_quadrant

_MAX_ITERATIONS = 8          # path._MAX_ITERATIONS
_CONVERGED = 0.0005          # path._CONVERGED (m)

_jit = njit(cache=True, error_model="numpy", nogil=True)
_inline = njit(cache=True, error_model="numpy", nogil=True, inline="always")

# Surface type codes, and the kernel module of each.
CYLINDER, SPHERE, ELLIPSOID, TORUS = 0, 1, 2, 3
_SURFACE_MODULES = {"WrapCylinder": (CYLINDER, "_cylinder_kernel"),
                    "WrapSphere": (SPHERE, "_sphere_kernel"),
                    "WrapEllipsoid": (ELLIPSOID, "_ellipsoid_kernel"),
                    "WrapTorus": (TORUS, "_torus_kernel")}
METHODS = {"hybrid": 0, "midpoint": 1, "axial": 2}


@_jit
def _missing(p1, p2, dims, axis, sign, method, single_wrap):
    """A surface without a compiled kernel (never routed here)."""
    nan3 = (np.nan, np.nan, np.nan)
    return NO_WRAP, nan3, nan3, 0.0, False


def _load_surfaces():
    found, kernels, sources = {}, {}, []
    for kind, (code, name) in _SURFACE_MODULES.items():
        try:
            module = importlib.import_module(f"{__package__}.{name}")
        except ImportError:
            continue
        if not hasattr(module, "wrap_segment"):
            continue
        found[kind] = code
        kernels[code] = module.wrap_segment
        sources.append(name.encode() + Path(module.__file__).read_bytes())
    return found, kernels, zlib.crc32(b"".join(sources))


COMPILED_SURFACES, _KERNELS, _FINGERPRINT = _load_surfaces()
_cylinder = _KERNELS.get(CYLINDER, _missing)
_sphere = _KERNELS.get(SPHERE, _missing)
_ellipsoid = _KERNELS.get(ELLIPSOID, _missing)
_torus = _KERNELS.get(TORUS, _missing)


@_jit
def built_with():
    """The surface kernels' fingerprint this machine code was compiled with."""
    return _FINGERPRINT


@_jit
def _surface(code, p1, p2, dims, axis, sign, method, single_wrap):
    if code == CYLINDER:
        return _cylinder(p1, p2, dims, axis, sign, method, single_wrap)
    if code == SPHERE:
        return _sphere(p1, p2, dims, axis, sign, method, single_wrap)
    if code == ELLIPSOID:
        return _ellipsoid(p1, p2, dims, axis, sign, method, single_wrap)
    return _torus(p1, p2, dims, axis, sign, method, single_wrap)


@_inline
def _to_local(R, t, x):
    """path._to_local on one point: R^T (x - t)."""
    d0, d1, d2 = x[0] - t[0], x[1] - t[1], x[2] - t[2]
    return ((R[0, 0] * d0 + R[1, 0] * d1) + R[2, 0] * d2,
            (R[0, 1] * d0 + R[1, 1] * d1) + R[2, 1] * d2,
            (R[0, 2] * d0 + R[1, 2] * d1) + R[2, 2] * d2)


@_inline
def _to_world(R, t, x):
    """path._to_world on one point: R x + t."""
    return (((R[0, 0] * x[0] + R[0, 2] * x[2]) + R[0, 1] * x[1]) + t[0],
            ((R[1, 0] * x[0] + R[1, 2] * x[2]) + R[1, 1] * x[1]) + t[1],
            ((R[2, 0] * x[0] + R[2, 2] * x[2]) + R[2, 1] * x[1]) + t[2])


@_inline
def _distance(a0, a1, a2, b0, b1, b2):
    """_common.norm(a - b)."""
    d0, d1, d2 = a0 - b0, a1 - b1, a2 - b2
    return np.sqrt((d0 * d0 + d2 * d2) + d1 * d1)


@_inline
def _pairwise_sum(x, n):
    """np.sum of x[:n] as numpy's pairwise summation computes it (n <= 128)."""
    if n < 8:
        res = -0.0
        for i in range(n):
            res += x[i]
        return res
    r0, r1, r2, r3 = x[0], x[1], x[2], x[3]
    r4, r5, r6, r7 = x[4], x[5], x[6], x[7]
    i = 8
    while i < n - n % 8:
        r0 += x[i]
        r1 += x[i + 1]
        r2 += x[i + 2]
        r3 += x[i + 3]
        r4 += x[i + 4]
        r5 += x[i + 5]
        r6 += x[i + 6]
        r7 += x[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += x[i]
        i += 1
    return res


@_inline
def _locate(p, e, pos, ground, cached, stale):
    """_GroundCache.get of element e: its ground location (caching it)."""
    if stale:
        if not cached[e]:
            ground[p, e, 0] = pos[p, e, 0]
            ground[p, e, 1] = pos[p, e, 1]
            ground[p, e, 2] = pos[p, e, 2]
            cached[e] = True
        return ground[p, e, 0], ground[p, e, 1], ground[p, e, 2]
    return pos[p, e, 0], pos[p, e, 1], pos[p, e, 2]


@_inline
def _path_length(p, seq, pos, ground, cached, stale, elem_len, elem_obj, pieces):
    """path._path_length of pose p."""
    E = seq.shape[1]
    if stale:  # every point of the path is located
        for i in range(E):
            if seq[p, i] >= 0:
                _locate(p, seq[p, i], pos, ground, cached, stale)
    for i in range(E - 1):
        a, b = seq[p, i], seq[p, i + 1]
        if a < 0 or b < 0:
            pieces[i] = 0.0
        elif elem_obj[a] >= 0 and elem_obj[a] == elem_obj[b]:
            pieces[i] = elem_len[p, b]
        else:
            g = _locate(p, a, pos, ground, cached, stale)
            h = _locate(p, b, pos, ground, cached, stale)
            pieces[i] = _distance(g[0], g[1], g[2], h[0], h[1], h[2])
    return 0.0 + _pairwise_sum(pieces, E - 1)


@_inline
def _same_bits(a, b):
    """a and b are the same float64 (signed zeros apart; NaN never)."""
    return a == b and np.copysign(1.0, a) == np.copysign(1.0, b)


@_inline
def _recall(memo_key, memo_count, w, p, e1, e2, pos):
    """The index of the memo entry of wrap w for the segment pos[e1] -> pos[e2]
    (the same bits), or -1."""
    for m in range(memo_count[w]):
        hit = True
        for c in range(3):
            if not (_same_bits(memo_key[w, m, c], pos[p, e1, c])
                    and _same_bits(memo_key[w, m, 3 + c], pos[p, e2, c])):
                hit = False
                break
        if hit:
            return m
    return -1


@_inline
def _remove_wrap(p, w, K, seq, wrapped):
    """path._remove_wrap for pose p."""
    if not wrapped[p, w]:
        return
    E = seq.shape[1]
    n = 0
    for i in range(E):
        e = seq[p, i]
        if e >= 0 and e != K + 2 * w and e != K + 2 * w + 1:
            seq[p, n] = e
            n += 1
    for i in range(n, E):
        seq[p, i] = -1
    wrapped[p, w] = False


@_inline
def _apply_one(p, r, w, K, active, seq, pos, ground, cached, stale, elem_len, elem_obj, wrapped,
               rot, trans, kind, dims, axis, sign, method, lo, hi, wrap_active, single_wrap,
               memo_key, memo_status, memo_points, memo_length, memo_has, memo_count):
    """path._apply_one for pose p (its working rows r) and wrap w: (still
    running, WrapAction or -1).

    A surface's result is a function of the segment alone (the surfaces keep
    no state): a segment wrapped again in a later pass of the pose with the
    same end points (often: the other wraps did not move) takes the memo's
    result, the same bits."""
    _remove_wrap(r, w, K, seq, wrapped)
    if not wrap_active[w]:
        return True, -1
    first = -1
    last = -1
    for k in range(lo[w], hi[w] + 1):
        if active[p, k]:
            if first < 0:
                first = k
            last = k
    if first < 0:  # no active point in the range: OpenSim leaves the path as it is
        return False, -1
    E = seq.shape[1]
    start = 0
    while seq[r, start] != first:
        start += 1
    end = start
    while seq[r, end] != last:
        end += 1
    R = rot[w, p]
    t = trans[w, p]
    nan3 = (np.nan, np.nan, np.nan)
    action = -1
    chosen = -1
    best = np.inf
    best_r1, best_r2, best_length, best_has = nan3, nan3, 0.0, False
    for j in range(start, end):
        e1, e2 = seq[r, j], seq[r, j + 1]
        o1, o2 = elem_obj[e1], elem_obj[e2]
        if o1 >= 0 and o2 >= 0 and o1 == o2:
            continue
        m = _recall(memo_key, memo_count, w, r, e1, e2, pos)
        if m >= 0:
            status, length, has_path = memo_status[w, m], memo_length[w, m], memo_has[w, m]
            r1 = (memo_points[w, m, 0], memo_points[w, m, 1], memo_points[w, m, 2])
            r2 = (memo_points[w, m, 3], memo_points[w, m, 4], memo_points[w, m, 5])
        else:
            a = _to_local(R, t, (pos[r, e1, 0], pos[r, e1, 1], pos[r, e1, 2]))
            b = _to_local(R, t, (pos[r, e2, 0], pos[r, e2, 1], pos[r, e2, 2]))
            status, r1, r2, length, has_path = _surface(kind[w], a, b, dims[w], axis[w],
                                                        sign[w], method[w], single_wrap)
            r1 = _to_world(R, t, r1)
            r2 = _to_world(R, t, r2)
            m = memo_count[w]
            if m < memo_key.shape[1]:
                for c in range(3):
                    memo_key[w, m, c] = pos[r, e1, c]
                    memo_key[w, m, 3 + c] = pos[r, e2, c]
                    memo_points[w, m, c] = r1[c]
                    memo_points[w, m, 3 + c] = r2[c]
                memo_status[w, m] = status
                memo_length[w, m] = length
                memo_has[w, m] = has_path
                memo_count[w] = m + 1
        action = status
        if status == MANDATORY_WRAP:  # taken whatever the others gave; the rest untried
            chosen = j
            best_r1, best_r2, best_length, best_has = r1, r2, length, has_path
            break
        if status == WRAPPED:  # calcPathLengthChange
            ga = _locate(r, e1, pos, ground, cached, stale)
            gb = _locate(r, e2, pos, ground, cached, stale)
            change = ((_distance(ga[0], ga[1], ga[2], r1[0], r1[1], r1[2]) + length)
                      + _distance(gb[0], gb[1], gb[2], r2[0], r2[1], r2[2])
                      - _distance(ga[0], ga[1], ga[2], gb[0], gb[1], gb[2]))
            if change < best:
                best = change
                chosen = j
                best_r1, best_r2, best_length, best_has = r1, r2, length, has_path
    if chosen < 0 or not best_has:
        return True, action
    # Insert the tangent points before the segment's second point.
    at = chosen + 1
    for i in range(E - 1, at + 1, -1):
        seq[r, i] = seq[r, i - 2]
    w1, w2 = K + 2 * w, K + 2 * w + 1
    seq[r, at] = w1
    seq[r, at + 1] = w2
    for k in range(3):
        pos[r, w1, k] = best_r1[k]
        pos[r, w2, k] = best_r2[k]
    elem_len[r, w1] = 0.0
    elem_len[r, w2] = best_length
    wrapped[r, w] = True
    return True, action


@_jit
def wrapped_paths(points, active, rot, trans, kind, dims, axis, sign, method, lo, hi,
                  wrap_active, elem_obj, stale, seq, pos, ground, elem_len, wrapped, iterations,
                  lengths):
    """path.compute_wrapped_path pose by pose.

    In: points (P, K, 3), active (P, K); per wrap w (in the path's order):
    rot (W, P, 3, 3), trans (W, P, 3) its frame, kind (surface code), dims
    (W, D), axis, sign, method codes, lo, hi (0-based range, hi <= K - 1),
    wrap_active; elem_obj (E,) the wrap object of each element (-1: a path
    point); stale: getLocationInGround's stale wrap points (W >= 2).
    Out (filled here): iterations (P,), lengths (P,), and the working rows
    seq (P, E), pos, ground (P, E, 3), elem_len (P, E), wrapped (P, W): one
    row per pose, or a single row (shape (1, ...)) reused by every pose when
    only the lengths are wanted."""
    P, K = active.shape
    W = kind.shape[0]
    E = K + 2 * W
    single_wrap = W == 1
    cached = np.zeros(E, np.bool_)
    pieces = np.zeros(max(E, 1))
    order = np.zeros(max(W, 1), np.int64)
    actions = np.zeros(max(W, 1), np.int64)
    # The memo of each wrap's segments in this pose (one pass tries < E).
    M = _MAX_ITERATIONS * E if W > 1 else 0
    memo_key = np.empty((W, M, 6))
    memo_points = np.empty((W, M, 6))
    memo_status = np.empty((W, M), np.int64)
    memo_length = np.empty((W, M))
    memo_has = np.empty((W, M), np.bool_)
    memo_count = np.zeros(max(W, 1), np.int64)
    details = seq.shape[0] == P
    for p in range(P):
        r = p if details else 0
        n = 0
        for k in range(K):
            for c in range(3):
                pos[r, k, c] = points[p, k, c]
                ground[r, k, c] = points[p, k, c]
            if active[p, k]:
                seq[r, n] = k
                n += 1
        for i in range(n, E):
            seq[r, i] = -1
        for e in range(K, E):
            for c in range(3):
                pos[r, e, c] = np.nan
                ground[r, e, c] = np.nan
        for e in range(E):
            elem_len[r, e] = 0.0
            cached[e] = e < K
        for w in range(W):
            wrapped[r, w] = False
            order[w] = w
            memo_count[w] = 0
        iterations[p] = 0
        if W == 0:
            lengths[p] = _path_length(r, seq, pos, ground, cached, stale, elem_len, elem_obj,
                                      pieces)
            continue
        running = True
        last = np.inf
        for pass_number in range(1 if W < 2 else _MAX_ITERATIONS):
            if not running:
                break
            iterations[p] += 1
            for position in range(W):
                actions[position] = NO_WRAP
            for position in range(W):
                running, action = _apply_one(
                    p, r, order[position], K, active, seq, pos, ground, cached, stale, elem_len,
                    elem_obj, wrapped, rot, trans, kind, dims, axis, sign, method, lo, hi,
                    wrap_active, single_wrap, memo_key, memo_status, memo_points, memo_length,
                    memo_has, memo_count)
                if action >= 0:
                    actions[position] = action
                if not running:
                    break
            length = _path_length(r, seq, pos, ground, cached, stale, elem_len, elem_obj,
                                  pieces)
            if abs(length - last) < _CONVERGED:
                running = False
            last = length
            if (pass_number == 0 and W > 1 and running and actions[0] == NO_WRAP
                    and actions[1] == INSIDE_RADIUS):
                order[0], order[1] = 1, 0
                _remove_wrap(r, 0, K, seq, wrapped)
        lengths[p] = last


def surface_code(wrap_object) -> int | None:
    """The compiled surface code of a wrap object's type (None: numpy only)."""
    return COMPILED_SURFACES.get(wrap_object.type)


def _dimensions(dimensions) -> list[float]:
    """The surface's sizes in the order of its dimensions dataclass's fields
    (a radii triple flattened)."""
    values = []
    for field in dataclasses.fields(dimensions):
        values.extend(np.ravel(np.asarray(getattr(dimensions, field.name), float)).tolist())
    return values


def compute(points, active, wraps, frames, opensim_cache, details=True):
    """The arrays of path.compute_wrapped_path (points (P, K, 3) float and
    active (P, K) bool as path.py prepares them, frames broadcast to P):
    (length, wrapped, iterations, sequence, positions, ground_positions,
    element_length); None if a wrap's surface or method has no compiled code.
    details False: the lengths only (the rest None)."""
    P, K = active.shape
    W = len(wraps)
    E = K + 2 * W
    if E - 1 > 128:  # _pairwise_sum's one block (numpy recurses beyond)
        return None
    kind = np.empty(W, np.int64)
    axis = np.empty(W, np.int64)
    sign = np.empty(W, np.int64)
    method = np.empty(W, np.int64)
    lo = np.empty(W, np.int64)
    hi = np.empty(W, np.int64)
    wrap_active = np.empty(W, np.bool_)
    sizes = []
    names = {}
    elem_obj = np.full(E, -1, np.int64)
    for w, (wo, pw) in enumerate(wraps):
        code = COMPILED_SURFACES.get(wo.type)
        if code is None or pw.method not in METHODS:
            return None
        kind[w] = code
        axis[w], sign[w] = parse_quadrant(wo.quadrant)
        method[w] = METHODS[pw.method]
        lo[w] = pw.range[0] - 1 if pw.range[0] >= 1 else 0
        hi[w] = min(pw.range[1] - 1 if pw.range[1] >= 1 else K - 1, K - 1)
        wrap_active[w] = bool(wo.active)
        sizes.append(_dimensions(wo.dimensions))
        elem_obj[K + 2 * w: K + 2 * w + 2] = names.setdefault(wo.name, len(names))
    dims = np.zeros((W, max([len(s) for s in sizes] + [1])))
    for w, s in enumerate(sizes):
        dims[w, :len(s)] = s
    rot = np.empty((W, P, 3, 3))
    trans = np.empty((W, P, 3))
    for w, (R, t) in enumerate(frames):
        rot[w] = R
        trans[w] = t
    stale = bool(opensim_cache and W >= 2)
    _check_fresh()
    rows = P if details else 1
    seq = np.empty((rows, E), np.int64)
    pos = np.empty((rows, E, 3))
    ground = np.empty((rows, E, 3))
    elem_len = np.empty((rows, E))
    wrapped = np.empty((rows, W), np.bool_)
    iterations = np.empty(P, np.int64)
    length = np.empty(P)
    wrapped_paths(np.ascontiguousarray(points), np.ascontiguousarray(active), rot, trans, kind,
                  dims, axis, sign, method, lo, hi, wrap_active, elem_obj, stale, seq, pos,
                  ground, elem_len, wrapped, iterations, length)
    if not details:
        return length, None, None, None, None, None, None
    return length, wrapped, iterations, seq, pos, ground if stale else pos, elem_len


def warm_up() -> None:
    """Load the machine code now (numba loads or compiles it at the first
    call), fresh for the surface kernels here (_check_fresh)."""
    _check_fresh()
    _run_once()


_fresh = False


def _check_fresh() -> None:
    """If this module's machine code was cached with other surface kernels
    than the ones here (numba's cache sees only this file), compile it anew
    (and cache that): every function here that inlines a surface."""
    global _fresh
    if _fresh:
        return
    if built_with() != _FINGERPRINT:
        for function in (_surface, _apply_one, wrapped_paths):
            function._cache.flush()
        built_with.recompile()
        wrapped_paths.recompile()
    _fresh = True


def _run_once():
    """One pose, one wrap: the argument types compute passes."""
    P, K, W = 1, 2, 1
    E = K + 2 * W
    points = np.zeros((P, K, 3))
    points[0, 1] = 1.0
    one = np.zeros(W, np.int64)
    rot = np.broadcast_to(np.eye(3), (W, P, 3, 3)).copy()
    wrapped_paths(points, np.ones((P, K), np.bool_), rot, np.zeros((W, P, 3)), one.copy(),
                  np.full((W, 2), 0.01), one.copy(), one.copy(), one.copy(), one.copy(),
                  np.full(W, K - 1, np.int64),
                  np.ones(W, np.bool_), np.full(E, -1, np.int64), False,
                  np.empty((P, E), np.int64), np.empty((P, E, 3)), np.empty((P, E, 3)),
                  np.empty((P, E)), np.empty((P, W), np.bool_), np.empty(P, np.int64),
                  np.empty(P))
