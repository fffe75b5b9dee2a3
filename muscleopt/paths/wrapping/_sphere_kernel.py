"""WrapSphere segment by segment, compiled with numba: sphere._compute's
floating-point operations on one row, in the same order, so the results are
the same bit for bit (checked by tests/test_wrap_kernels.py). Imported only
through ``_compiled`` (the path kernel); the per-segment contract is in
``_compiled``'s docstring.

The orders are numpy's as in ``_cylinder_kernel`` (whose tuple routines this
uses): ``_dot`` is einsum's (x + z) + y, ``_sumsq`` np.sum(axis=1)'s
(x + y) + z, np.cross the products a1 b2 - a2 b1, ...; normalize_or_zero gives
a zero vector for a magnitude under EPS or NaN (as numpy's masked branch).

Units: metres, radians.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ._common import INSIDE_RADIUS, MANDATORY_WRAP, NO_WRAP, WRAPPED
from ._cylinder_kernel import (_add, _component, _cross, _dot, _scale, _sign, _sub, _sumsq,
                               _unit_or_zero)

_THROUGH_CENTRE = 0.00001        # sphere._compute's |p1p2 x p2| threshold
_NAN3 = (np.nan, np.nan, np.nan)

_jit = njit(cache=True, error_model="numpy", nogil=True)


@_jit
def _tangents(p, dist, nvec, radius):
    """sphere._compute's tangents(p, dist): the two tangent points seen from p."""
    y, _ = _unit_or_zero((-p[0], -p[1], -p[2]))
    z = _cross(nvec, y)
    ang = np.arcsin(radius / dist)
    c, s = np.cos(ang), np.sin(ang)
    reach = dist * c
    cy, sz = _scale(c, y), _scale(s, z)
    return (_add(p, _scale(reach, _sub(cy, sz))), _add(p, _scale(reach, _add(cy, sz))))


@_jit
def wrap_segment(p1, p2, dims, axis, sign, method, single_wrap):
    """sphere._compute on one segment p1->p2 (tuples, sphere frame) over a
    sphere of dims = (radius,): (status, r1, r2, length, has_path).
    ``method`` and ``single_wrap`` are not used."""
    radius = dims[0]
    d1 = np.sqrt(_dot(p1, p1))
    d2 = np.sqrt(_dot(p2, p2))
    if d1 < radius or d2 < radius:
        return INSIDE_RADIUS, _NAN3, _NAN3, 0.0, False
    # Both crossings of the line with the sphere within the segment.
    ri = _sub(p1, p2)
    mp = (-p2[0], -p2[1], -p2[2])
    a = _dot(ri, ri)
    b = -2.0 * _dot(mp, ri)
    c = _dot(mp, mp) - radius * radius
    disc = b * b - 4.0 * a * c
    l1 = (-b + np.sqrt(disc)) / (2.0 * a)
    l2 = (-b - np.sqrt(disc)) / (2.0 * a)
    if ((disc < 0.0) or not ((0.0 < l1) and (l1 < 1.0)) or not ((0.0 < l2) and (l2 < 1.0))
            or (l1 < l2)):
        return NO_WRAP, _NAN3, _NAN3, 0.0, False
    status = WRAPPED

    p1p2, _ = _unit_or_zero(ri)
    np2, _ = _unit_or_zero(p2)
    hp2 = _cross(p1p2, np2)
    through_centre = np.sqrt(_dot(hp2, hp2)) < _THROUGH_CENTRE
    nvec, _ = _unit_or_zero(hp2)
    r1a, r1b = _tangents(p1, d1, nvec, radius)
    r2a, r2b = _tangents(p2, d2, nvec, radius)
    r1am, _ = _unit_or_zero(r1a)
    r1bm, _ = _unit_or_zero(r1b)
    r2am, _ = _unit_or_zero(r2a)
    r2bm, _ = _unit_or_zero(r2b)
    j1, j2, j3, j4 = _dot(r1am, r2am), _dot(r1am, r2bm), _dot(r1bm, r2am), _dot(r1bm, r2bm)
    c1 = j1 > j2 and j1 > j3 and j1 > j4
    c2 = not c1 and j2 > j3 and j2 > j4
    c3 = not c1 and not c2 and j3 > j4
    r1 = r1a if (c1 or c2) else r1b
    r2 = r2a if (c1 or c3) else r2b
    far_side = False

    if sign != 0:
        s1, s2 = _sign(_component(p1, axis)), _sign(_component(p2, axis))
        either = s1 == sign or s2 == sign
        # closest_point_on_line(0, p1, p1p2), its t negated (p1p2 runs p2 -> p1).
        v1, mag = _unit_or_zero((0.0 - p1[0], 0.0 - p1[1], 0.0 - p1[2]))
        v2, mag2 = _unit_or_zero(p1p2)
        t = _dot(v1, v2) * mag
        mm = _add(p1, _scale(t, v2))
        tt = -(t / mag2)
        crosses = (_sumsq(mm) < radius * radius
                   and tt > 0.0 and tt < 1.0)
        potential = s1 != s2 and _sign(_component(mm, axis)) != sign
        if not through_centre and either:
            if crosses:
                status = MANDATORY_WRAP
            elif not potential:
                return NO_WRAP, _NAN3, _NAN3, 0.0, False
        pick = not through_centre and (s1 != sign or s2 != sign)
        wx = float(sign) if axis == 0 else 0.0
        wy = float(sign) if axis == 1 else 0.0
        wz = float(sign) if axis == 2 else 0.0
        toward, _ = _unit_or_zero((-p1[0] - p2[0], -p1[1] - p2[1], -p1[2] - p2[2]))
        use1a = _dot(r1am, toward) > _dot(r1bm, toward)
        use2a = _dot(r2am, toward) > _dot(r2bm, toward)
        q1, o1 = (r1a, r1b) if use1a else (r1b, r1a)
        q2, o2 = (r2a, r2b) if use2a else (r2b, r2a)
        sm, _ = _unit_or_zero(_add(_sub(q1, p1), _sub(q2, p2)))
        if _dot(sm, (wx, wy, wz)) < 0.0:
            q1, q2 = o1, o2
        sum_musc = _add(_sub(q1, p1), _sub(q2, p2))
        sum_r = _add(q1, q2)
        if pick:
            r1, r2 = q1, q2
        far_side = pick and _dot(sum_r, sum_musc) < 0.0

    if through_centre:  # OpenSim's previous wrap: NaN points
        r1, r2 = _NAN3, _NAN3
    r1n, _ = _unit_or_zero(r1)
    r2n, _ = _unit_or_zero(r2)
    angle = np.arccos(_dot(r1n, r2n))
    if far_side:
        angle = -(2.0 * np.pi - angle)
    return status, r1, r2, radius * angle, True


def warm_up() -> None:
    """Load the machine code now: one segment, the path kernel's argument types."""
    wrap_segment((0.1, 0.0, 0.0), (0.0, 0.1, 0.0), np.array([0.03]), 0, 0, 0, False)
