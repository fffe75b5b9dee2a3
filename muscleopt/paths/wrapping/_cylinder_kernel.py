"""WrapCylinder segment by segment, compiled with numba: the same floating-point
operations, in the same order, as cylinder.py's numpy arithmetic on each row,
so the results are the same bit for bit (checked by
tests/test_wrap_kernels.py). Imported only through ``_compiled``.
``wrap_segment`` is the per-segment contract (``_compiled``'s docstring) that
the path kernel calls; ``wrap_cylinder_rows`` (cylinder.py's route) loops it.

Every vector is a tuple (x, y, z). The orders of addition are numpy's:
``_dot`` is einsum's (x + z) + y on (n, 3) rows (``_common.dot``), ``_sumsq``
is np.sum(axis=1)'s (x + y) + z. Products with a zero factor that numpy
computes are computed here too (signed zeros, NaNs).

Units: metres, radians.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from muscleopt.constants import EPS, ROUNDOFF_ERROR

from ._common import INSIDE_RADIUS, MANDATORY_WRAP, NO_WRAP, WRAPPED

_LINE_EPSILON = 1e-5             # _common.LINE_EPSILON (WrapMath.cpp)
_MAX_ITERATIONS = 100            # cylinder._MAX_ITERATIONS
_TANGENCY_THRESHOLD = 0.1 * np.pi / 180.0
_SEGMENT = 0.002
_INT64_LIMIT = 9.223372036854775807e18  # numpy's astype(int64) of larger values: INT64_MIN

_jit = njit(cache=True, error_model="numpy", nogil=True)


@_jit
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@_jit
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@_jit
def _scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


@_jit
def _dot(a, b):
    return (a[0] * b[0] + a[2] * b[2]) + a[1] * b[1]


@_jit
def _sumsq(a):
    return (a[0] * a[0] + a[1] * a[1]) + a[2] * a[2]


@_jit
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@_jit
def _unit_or_zero(v):
    """normalize_or_zero: (unit vector or zero, magnitude)."""
    mag = np.sqrt(_dot(v, v))
    if mag >= EPS:
        return (v[0] / mag, v[1] / mag, v[2] / mag), mag
    return (0.0, 0.0, 0.0), mag


@_jit
def _unit_vec3(v):
    mag = np.sqrt(_dot(v, v))
    return (v[0] / mag, v[1] / mag, v[2] / mag)


@_jit
def _axis_point(p):
    """cylinder._axis_point: from (0, 0, -1) along z."""
    unit, mag = _unit_or_zero((p[0] - 0.0, p[1] - 0.0, p[2] - -1.0))
    return (0.0, 0.0, -1.0 + unit[2] * mag)


@_jit
def _z_cross(v):
    return (-v[1], v[0], 0.0 * v[1] - 0.0 * v[0])


@_jit
def _sign(x):
    return 1 if x >= 0.0 else -1


@_jit
def _component(v, axis):
    if axis == 0:
        return v[0]
    if axis == 1:
        return v[1]
    return v[2]


@_jit
def _candidates(p, pa, radius, r_sq):
    vv, dist_p = _unit_or_zero(_sub(p, pa))
    sin_theta = radius / dist_p
    d = radius * sin_theta
    pp = _add(pa, _scale(d, vv))
    d = np.sqrt(r_sq - d * d)
    uu = _z_cross(vv)
    return _add(pp, _scale(d, uu)), _sub(pp, _scale(d, uu)), dist_p


@_jit
def _closest_point_on_line(pt, line_pt, line):
    v1, mag = _unit_or_zero(_sub(pt, line_pt))
    v2, _ = _unit_or_zero(line)
    t = _dot(v1, v2) * mag
    return _add(line_pt, _scale(t, v2))


@_jit
def _segment_plane(r, normal, d):
    """intersect_segment_plane(r - 10 dn, r + 10 dn, normal, d)."""
    pt1 = (r[0] - 0.0, r[1] - 0.0, r[2] - 10.0)
    pt2 = (r[0] + 0.0, r[1] + 0.0, r[2] + 10.0)
    vec = _sub(pt2, pt1)
    dp = _dot(vec, normal)
    t = (-d - _dot(normal, pt1)) / dp
    hit = (not (abs(dp) < _LINE_EPSILON) and not (t < -_LINE_EPSILON)
           and not (t > 1.0 + _LINE_EPSILON))
    return hit, _add(pt1, _scale(t, vec))


@_jit
def _helix(a, b, long_wrap, radius):
    axial = b[2] - a[2]
    th = np.arctan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])
    if long_wrap:
        th = 2.0 * np.pi - th
    return th, axial, np.sqrt((radius * th) * (radius * th) + axial * axial)


@_jit
def _rotate_up(r, c, s, rise):
    """r turned by the angle of cosine c and sine s about z, raised by rise."""
    return (c * r[0] - s * r[1], s * r[0] + c * r[1], r[2] + rise)


@_jit
def _adjust_tangent_point(pt, r, w):
    """cylinder._adjust_tangent_point on one segment: (r, adjusted).

    Each normalization is made once: unit(pt - r) is -unit(r - pt) with the
    same magnitude (the squares are the same bits), and of it only z is used;
    unit(w - r) is rw. The same bits as the numpy code's six."""
    d = _sub(r, pt)
    mag_pr = np.sqrt(_dot(d, d))
    rw, mag_rw = _unit_or_zero(_sub(w, r))
    # |acos x - acos y| >= |x - y| on [-1, 1] (|acos'| >= 1): a difference of the
    # cosines clear of the threshold (by far more than acos' rounding) decides
    # as the angles would, without the two arccos (most of the sliding's steps).
    x = d[2] / mag_pr if mag_pr >= EPS else 0.0
    y = rw[2]
    clear = abs(x) <= 1.0 and abs(y) <= 1.0 and abs(x - y) > _TANGENCY_THRESHOLD + 1e-9
    if not clear and not (abs(np.arccos(x) - np.arccos(y)) > _TANGENCY_THRESHOLD):
        return r, False
    down = (pt[2] - r[2]) / mag_pr if mag_pr >= EPS else 0.0
    p1a = (r[0], r[1], r[2] + down * mag_pr)
    w1a = (r[0], r[1], r[2] + rw[2] * mag_rw)
    vec1, _ = _unit_or_zero(_sub(w, pt))
    vec2, _ = _unit_or_zero(_sub(w1a, p1a))
    normal = _cross(vec1, vec2)
    denom = _dot(normal, normal)
    t = _dot(_sub(p1a, pt), _cross(vec1, normal)) / denom
    cross_pt = _add(p1a, _scale(t, vec2))
    if abs(denom) <= ROUNDOFF_ERROR:
        cross_pt = (np.nan, np.nan, np.nan)
    return _add(r, _scale(1.5, _sub(cross_pt, r))), True


@_jit
def _segment_count(length):
    """max(int64(length / _SEGMENT), 1) as numpy computes it."""
    q = length / _SEGMENT
    if q >= 1.0 and q < _INT64_LIMIT:
        return int(q)
    return 1


@_jit
def _slide(p1, p2, a, b, long_wrap, radius):
    """cylinder._spiral's restart loop for one segment. Both turns' cosines
    and sines are taken before the first adjustment (the angles do not depend
    on it: the processor overlaps them with it); 1 / segments is kept while
    the count stays. (a, b, length, the iterations made)."""
    th, axial, length = _helix(a, b, long_wrap, radius)
    sense = -1.0 if long_wrap else 1.0
    counted = -1
    t = 0.0
    iterations = 0
    for _ in range(_MAX_ITERATIONS):
        segments = _segment_count(length)
        if segments < 2:
            break
        if segments != counted:
            counted = segments
            t = 1.0 / segments
        sense_th = sense * th
        angle1, angle2 = sense_th * t, sense_th * (1.0 - t)
        c1, s1 = np.cos(angle1), np.sin(angle1)
        c2, s2 = np.cos(angle2), np.sin(angle2)
        a, adj1 = _adjust_tangent_point(p1, a, _rotate_up(a, c1, s1, t * axial))
        b, adj2 = _adjust_tangent_point(p2, b, _rotate_up(a, c2, s2, (1.0 - t) * axial))
        iterations += 1
        if not (adj1 or adj2):
            break
        th, axial, length = _helix(a, b, long_wrap, radius)
    return a, b, length, iterations


_NAN3 = (np.nan, np.nan, np.nan)


@_jit
def wrap_segment(p1, p2, dims, axis, sign, method, single_wrap):
    """cylinder._compute on one segment p1->p2 (tuples, cylinder frame) over a
    cylinder of dims = (radius, length): the per-segment contract of
    ``_compiled`` (status, r1, r2, length, has_path); r1, r2 NaN and length 0
    where the numpy code leaves them so. ``method`` is not used."""
    radius = dims[0]
    cylinder_length = dims[1]
    r_sq = radius * radius
    half = 0.5 * cylinder_length
    vec2, mag2 = _unit_or_zero((0.0 - 0.0, 0.0 - 0.0, half - -half))
    inside = (p1[0] * p1[0] + p1[1] * p1[1] < r_sq) or (p2[0] * p2[0] + p2[1] * p2[1] < r_sq)
    if inside:
        return INSIDE_RADIUS, _NAN3, _NAN3, 0.0, False
    # intersect_lines(p1, p2, cyl_start, cyl_end): near12, t12, near00.
    cyl_start = (0.0, 0.0, -half)
    vec1, mag1 = _unit_or_zero(_sub(p2, p1))
    normal = _cross(vec1, vec2)
    denom = _dot(normal, normal)
    d = _sub(cyl_start, p1)
    crosses = False
    near_axis = np.nan
    if not (abs(denom) <= ROUNDOFF_ERROR):
        t = _dot(d, _cross(vec1, normal)) / denom
        s = _dot(d, _cross(vec2, normal)) / denom
        near00 = _add(cyl_start, _scale(t, vec2))
        near12 = _add(p1, _scale(s, vec1))
        s = s / mag1
        crosses = (_sumsq(_sub(near12, near00)) < r_sq) and (s > 0.0) and (s < 1.0)
        near_axis = _component(near12, axis)
    if sign == 0:
        if not crosses:
            return NO_WRAP, _NAN3, _NAN3, 0.0, False
        status = MANDATORY_WRAP
    else:
        s1, s2 = _sign(_component(p1, axis)), _sign(_component(p2, axis))
        either = s1 == sign or s2 == sign
        if either and crosses:
            status = MANDATORY_WRAP
        elif either:
            potential = s1 != s2 and _sign(near_axis) != sign
            if not potential:
                return NO_WRAP, _NAN3, _NAN3, 0.0, False
            status = WRAPPED
        else:
            status = WRAPPED

    p11, p22 = _axis_point(p1), _axis_point(p2)
    r1a, r1b, p11_dist = _candidates(p1, p11, radius, r_sq)
    r2a, r2b, p22_dist = _candidates(p2, p22, radius, r_sq)
    far_side = False
    long_wrap = False
    if sign != 0:
        r1am, r1bm, r2am, r2bm = _sub(r1a, p11), _sub(r1b, p11), _sub(r2a, p22), _sub(r2b, p22)
        alpha = np.arccos(_dot(r1am, r2bm)
                          / (np.sqrt(_dot(r1am, r1am)) * np.sqrt(_dot(r2bm, r2bm))))
        beta = np.arccos(_dot(r1bm, r2am)
                         / (np.sqrt(_dot(r1bm, r1bm)) * np.sqrt(_dot(r2am, r2am))))
        g = alpha > beta
        A = _sign(_component(r1a, axis)) == sign
        B = _sign(_component(r1b, axis)) == sign
        C = _sign(_component(r2a, axis)) == sign
        D = _sign(_component(r2b, axis)) == sign
        none_on = not A and not B and not C and not D
        use_ab = ((A and B and not C) or (A and not B) or (not A and not B and not C and D)
                  or (none_on and g))
        far_side = True if none_on else (g if use_ab else not g)
        r1 = r1a if use_ab else r1b
        r2 = r2b if use_ab else r2a
        sum_musc = _add(_sub(r1, p1), _sub(r2, p2))
        sum_r = _add(_sub(r1, p11), _sub(r2, p22))
        long_wrap = _dot(sum_r, sum_musc) < 0.0
    else:
        r1am, _ = _unit_or_zero(_sub(r1a, p11))
        r1bm, _ = _unit_or_zero(_sub(r1b, p11))
        r2am, _ = _unit_or_zero(_sub(r2a, p22))
        r2bm, _ = _unit_or_zero(_sub(r2b, p22))
        d1, d2 = _dot(r1am, r2am), _dot(r1am, r2bm)
        d3, d4 = _dot(r1bm, r2am), _dot(r1bm, r2bm)
        c1 = d1 > d2 and d1 > d3 and d1 > d4
        c2 = not c1 and d2 > d3 and d2 > d4
        c3 = not c1 and not c2 and d3 > d4
        r1 = r1a if (c1 or c2) else r1b
        r2 = r2a if (c1 or c3) else r2b

    # Apex of the wrapping side.
    t = p11_dist / (p11_dist + p22_dist)
    mpt = _add(p1, _scale(t, _sub(p2, p1)))
    axispt = _axis_point(mpt)
    l1, _ = _unit_or_zero(_sub(p1, axispt))
    l2, _ = _unit_or_zero(_sub(p2, axispt))
    plane_normal, _ = _unit_or_zero(_unit_vec3(_cross(l1, l2)))
    vert1, _ = _unit_or_zero(_z_cross(plane_normal))
    vert2 = (-vert1[0], -vert1[1], -vert1[2])
    apex1 = _add(axispt, _scale(radius, vert1))
    apex2 = _add(axispt, _scale(radius, vert2))
    dist1 = _sumsq(_sub(mpt, apex1))
    dist2 = _sumsq(_sub(mpt, apex2))
    pick1 = (not (dist1 < dist2)) if far_side else (dist1 < dist2)
    apex = apex1 if pick1 else apex2

    # Tangent points slid to the plane (p1, p2, apex).
    uu, _ = _unit_or_zero(_sub(p1, apex))
    vv, _ = _unit_or_zero(_sub(p2, apex))
    plane_normal = _unit_vec3(_cross(uu, vv))
    d_plane = -_dot(p1, plane_normal)
    hit1, r1p = _segment_plane(r1, plane_normal, d_plane)
    hit2, r2p = _segment_plane(r2, plane_normal, d_plane)
    base = _sumsq(_sub(p11, p22))
    q1 = _closest_point_on_line(r1p, p11, p22)
    q2 = _closest_point_on_line(r2p, p11, p22)
    if hit1 and _sumsq(_sub(q1, p22)) < base:
        r1 = r1p
    if hit2 and _sumsq(_sub(q2, p11)) < base:
        r2 = r2p

    if (((r1[2] < -half) or (r1[2] > half)) and ((r2[2] < -half) or (r2[2] > half))):
        return NO_WRAP, _NAN3, _NAN3, 0.0, False
    if single_wrap:
        wrap_length = _helix(r1, r2, long_wrap, radius)[2]
    else:
        r1, r2, wrap_length, _ = _slide(p1, p2, r1, r2, long_wrap, radius)
    return status, r1, r2, wrap_length, True


@_jit
def wrap_cylinder_rows(p1s, p2s, radius, cylinder_length, axis, sign, single_wrap,
                       status, r1s, r2s, lengths, has_path):
    """cylinder._compute on each row of p1s, p2s ((n, 3), cylinder frame),
    written into the result arrays (filled as _common.empty_result)."""
    dims = np.array([radius, cylinder_length])
    for i in range(p1s.shape[0]):
        p1 = (p1s[i, 0], p1s[i, 1], p1s[i, 2])
        p2 = (p2s[i, 0], p2s[i, 1], p2s[i, 2])
        code, r1, r2, wrap_length, wraps = wrap_segment(p1, p2, dims, axis, sign, 0, single_wrap)
        status[i] = code
        if wraps:
            for k in range(3):
                r1s[i, k] = r1[k]
                r2s[i, k] = r2[k]
            lengths[i] = wrap_length
            has_path[i] = True


def warm_up() -> None:
    """Load the machine code now (numba loads or compiles it at the first
    call): one segment, with the argument types cylinder.py passes."""
    from ._common import empty_result

    out = empty_result(1)
    wrap_cylinder_rows(np.zeros((1, 3)), np.ones((1, 3)), 0.03, 0.2, 0, 0, False, out["status"],
                       out["r1"], out["r2"], out["length"], out["has_path"])
