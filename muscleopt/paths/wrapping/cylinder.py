"""OpenSim's WrapCylinder (OpenSim/Simulation/Wrap/WrapCylinder.cpp, 4.6),
vectorized over segments.

The cylinder frame: axis along z through the origin, the surface spanning
z in [-length/2, length/2] (only the tangent points are checked against it).
The path on the surface is OpenSim's helix between the tangent points
(_make_spiral_path): length sqrt((radius*theta)^2 + axial^2).

Units: metres, radians.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._common import (EPS, INSIDE_RADIUS, MANDATORY_WRAP, NO_WRAP, ROUNDOFF_ERROR, WRAPPED,
                      WrapResult, closest_point_on_line, cross, dot, dsign, empty_result,
                      intersect_lines, intersect_segment_plane, norm, normalize_or_zero,
                      parse_quadrant, unit_vec3, size_tag)
from ._compiled import kernel_module

_P0 = np.array([0.0, 0.0, -1.0])  # a point of the axis (WrapCylinder.cpp static p0)
_DN = np.array([0.0, 0.0, 1.0])   # the axis direction (static dn)
_MAX_ITERATIONS = 100              # tangent-point sliding iterations
_TANGENCY_THRESHOLD = 0.1 * np.pi / 180.0
_SEGMENT = 0.002                   # wrap_pts spacing, decides when sliding is tried


@dataclass(frozen=True)
class CylinderDimensions:
    """WrapCylinder's size (m): radius, and length along its z axis."""

    radius: float = field(metadata=size_tag("radius"))
    length: float = field(metadata=size_tag("length"))


def wrap_segments(p1, p2, dimensions: CylinderDimensions, quadrant: str, method: str,
                  single_wrap: bool) -> WrapResult:
    """The registry's entry point (muscleopt.paths.wrapping.surfaces)."""
    return wrap_cylinder(p1, p2, dimensions.radius, dimensions.length, quadrant, single_wrap)


def wrap_cylinder(p1, p2, radius: float, length: float, quadrant: str = "all",
                  single_wrap: bool = True) -> WrapResult:
    """Wrap segments p1->p2 ((N, 3), cylinder frame) over a cylinder.

    ``single_wrap``: the path has a single PathWrap (OpenSim's
    WrapResult::singleWrap). With more than one, OpenSim slides the tangent
    points along the axis until the straight parts are tangent to the helix
    within 0.1 degree (_adjust_tangent_point); with one it does not."""
    axis, sign = parse_quadrant(quadrant)
    return _wrap(np.asarray(p1, float), np.asarray(p2, float), float(radius), float(length),
                 axis, sign, single_wrap)


def _wrap(p1, p2, radius, length, axis, sign, single_wrap) -> WrapResult:
    n = p1.shape[0]
    out = empty_result(n)
    compiled = kernel_module("_cylinder_kernel")
    if compiled is not None:  # the same arithmetic segment by segment (_cylinder_kernel.py)
        compiled.wrap_cylinder_rows(np.ascontiguousarray(p1), np.ascontiguousarray(p2), radius,
                                    length, axis, sign, bool(single_wrap), out["status"],
                                    out["r1"], out["r2"], out["length"], out["has_path"])
        return WrapResult(**out)
    with np.errstate(invalid="ignore", divide="ignore"):
        _compute(p1, p2, radius, length, axis, sign, single_wrap, out)
    return WrapResult(**out)


def _compute(p1, p2, radius, length, axis, sign, single_wrap, out):
    r_sq = radius * radius
    dn = _DN
    # wrapLine: abort if an end point is inside the (infinite) cylinder.
    inside = (p1[:, 0] ** 2 + p1[:, 1] ** 2 < r_sq) | (p2[:, 0] ** 2 + p2[:, 1] ** 2 < r_sq)
    status = np.full(p1.shape[0], WRAPPED, dtype=np.int8)
    status[inside] = INSIDE_RADIUS

    # Closest approach of the muscle line to the axis segment.
    half = 0.5 * length
    cyl_start = np.array([0.0, 0.0, -half])
    cyl_end = np.array([0.0, 0.0, half])
    near12, t12, near00, _, _ = intersect_lines(p1, p2, cyl_start, cyl_end)
    crosses = (np.sum((near12 - near00) ** 2, axis=1) < r_sq) & (t12 > 0.0) & (t12 < 1.0)
    live = ~inside
    if sign == 0:
        status[live & crosses] = MANDATORY_WRAP
        status[live & ~crosses] = NO_WRAP
        live &= crosses
    else:
        s1, s2 = dsign(p1[:, axis]), dsign(p2[:, axis])
        either = (s1 == sign) | (s2 == sign)
        status[live & either & crosses] = MANDATORY_WRAP
        # A potential wrap if the points are on opposite sides and the line's
        # nearest point is off the constrained side; otherwise no wrap.
        potential = (s1 != s2) & (dsign(near12[:, axis]) != sign)
        miss = live & either & ~crosses & ~potential
        status[miss] = NO_WRAP
        live &= ~miss

    # The rest concerns the segments still in play only: the same operations
    # row by row, on fewer rows.
    out["status"][:] = status
    keep = np.flatnonzero(live)
    if keep.size == 0:
        return
    p1, p2 = p1[keep], p2[keep]

    # Points p11, p22 on the axis nearest p1, p2, and the two tangent
    # candidates of each end point (tangent lines in the plane normal to the axis).
    p11, p22 = _axis_point(p1), _axis_point(p2)

    def candidates(p, pa):
        vv, dist_p = normalize_or_zero(p - pa)
        sin_theta = radius / dist_p
        d = radius * sin_theta
        pp = pa + d[:, None] * vv
        d = np.sqrt(r_sq - d * d)
        uu = _z_cross(vv)
        return pp + d[:, None] * uu, pp - d[:, None] * uu, dist_p

    r1a, r1b, p11_dist = candidates(p1, p11)
    r2a, r2b, p22_dist = candidates(p2, p22)

    far_side = np.zeros(p1.shape[0], dtype=bool)
    long_wrap = np.zeros(p1.shape[0], dtype=bool)
    if sign != 0:
        r1am, r1bm, r2am, r2bm = r1a - p11, r1b - p11, r2a - p22, r2b - p22
        alpha = np.arccos(dot(r1am, r2bm) / (norm(r1am) * norm(r2bm)))
        beta = np.arccos(dot(r1bm, r2am) / (norm(r1bm) * norm(r2am)))
        g = alpha > beta
        A = dsign(r1a[:, axis]) == sign
        B = dsign(r1b[:, axis]) == sign
        C = dsign(r2a[:, axis]) == sign
        D = dsign(r2b[:, axis]) == sign
        none_on = ~A & ~B & ~C & ~D
        # Which pair: (r1a, r2b) or (r1b, r2a), as the cases of wrapLine.
        use_ab = (A & B & ~C) | (A & ~B) | (~A & ~B & ~C & D) | (none_on & g)
        far_side = np.where(use_ab, g, ~g)
        far_side[none_on] = True
        r1 = np.where(use_ab[:, None], r1a, r1b)
        r2 = np.where(use_ab[:, None], r2b, r2a)
        # A long wrap (more than half way round) if the tangent points sit
        # behind the axis as seen from the muscle line.
        sum_musc = (r1 - p1) + (r2 - p2)
        sum_r = (r1 - p11) + (r2 - p22)
        long_wrap = dot(sum_r, sum_musc) < 0.0
    else:
        r1am, _ = normalize_or_zero(r1a - p11)
        r1bm, _ = normalize_or_zero(r1b - p11)
        r2am, _ = normalize_or_zero(r2a - p22)
        r2bm, _ = normalize_or_zero(r2b - p22)
        d1, d2, d3, d4 = dot(r1am, r2am), dot(r1am, r2bm), dot(r1bm, r2am), dot(r1bm, r2bm)
        c1 = (d1 > d2) & (d1 > d3) & (d1 > d4)
        c2 = ~c1 & (d2 > d3) & (d2 > d4)
        c3 = ~c1 & ~c2 & (d3 > d4)
        first_a = c1 | c2
        second_a = c1 | c3
        r1 = np.where(first_a[:, None], r1a, r1b)
        r2 = np.where(second_a[:, None], r2a, r2b)

    # Apex: where the plane through p1, p2 and the axis point under the
    # muscle line meets the cylinder, on the wrapping side.
    t = p11_dist / (p11_dist + p22_dist)
    mpt = p1 + t[:, None] * (p2 - p1)
    axispt = _axis_point(mpt)
    l1, _ = normalize_or_zero(p1 - axispt)
    l2, _ = normalize_or_zero(p2 - axispt)
    plane_normal, _ = normalize_or_zero(unit_vec3(cross(l1, l2)))
    vert1, _ = normalize_or_zero(_z_cross(plane_normal))
    vert2 = -vert1  # cross(plane_normal, dn), the same products negated
    apex1 = axispt + radius * vert1
    apex2 = axispt + radius * vert2
    dist1 = np.sum((mpt - apex1) ** 2, axis=1)
    dist2 = np.sum((mpt - apex2) ** 2, axis=1)
    pick1 = np.where(far_side, ~(dist1 < dist2), dist1 < dist2)
    apex = np.where(pick1[:, None], apex1, apex2)

    # Slide r1, r2 along their lines of tangency to the plane (p1, p2, apex).
    uu, _ = normalize_or_zero(p1 - apex)
    vv, _ = normalize_or_zero(p2 - apex)
    plane_normal = unit_vec3(cross(uu, vv))
    d = -dot(p1, plane_normal)
    hit1, r1p = intersect_segment_plane(r1 - 10.0 * dn, r1 + 10.0 * dn, plane_normal, d)
    hit2, r2p = intersect_segment_plane(r2 - 10.0 * dn, r2 + 10.0 * dn, plane_normal, d)
    # (OpenSim measures these along the line through p11 with direction p22.)
    base = np.sum((p11 - p22) ** 2, axis=1)
    q1, _ = closest_point_on_line(r1p, p11, p22)
    q2, _ = closest_point_on_line(r2p, p11, p22)
    take1 = hit1 & (np.sum((q1 - p22) ** 2, axis=1) < base)
    take2 = hit2 & (np.sum((q2 - p11) ** 2, axis=1) < base)
    r1 = np.where(take1[:, None], r1p, r1)
    r2 = np.where(take2[:, None], r2p, r2)

    # No wrap if both tangent points are beyond the cylinder's length.
    beyond = (((r1[:, 2] < -half) | (r1[:, 2] > half))
              & ((r2[:, 2] < -half) | (r2[:, 2] > half)))
    out["status"][keep[beyond]] = NO_WRAP
    local = np.flatnonzero(~beyond)
    if local.size == 0:
        return
    idx = keep[local]
    r1, r2, wrap_length = _spiral(p1[local], p2[local], r1[local], r2[local], long_wrap[local],
                                  radius, single_wrap)
    out["r1"][idx] = r1
    out["r2"][idx] = r2
    out["length"][idx] = wrap_length
    out["has_path"][idx] = True


def _spiral(p1, p2, r1, r2, long_wrap, radius, single_wrap):
    """WrapCylinder::_make_spiral_path: helix length from r1 to r2; with more
    than one wrap in the path, r1/r2 are slid until tangency (restart loop).

    The axis is z, so the products with dn, the rotation about it and the
    projections on it are written out: the same operations on the
    coordinates that take part (terms with a zero factor dropped). The
    sliding works on (3, m) coordinate arrays of the segments still sliding
    (one numpy call per vector operation); a segment's values are written
    back when it stops."""
    r1, r2 = r1.copy(), r2.copy()
    wrap_length = _helix(r1.T, r2.T, long_wrap, radius)[2]
    if single_wrap:
        return r1, r2, wrap_length
    todo = np.arange(r1.shape[0])
    a, b = r1.T.copy(), r2.T.copy()
    pa, pb = p1.T.copy(), p2.T.copy()
    long_t = long_wrap
    th, axial, length = _helix(a, b, long_t, radius)

    def store(rows):
        r1[todo[rows]], r2[todo[rows]] = a[:, rows].T, b[:, rows].T
        wrap_length[todo[rows]] = length[rows]

    iterations = 0
    while True:
        segments = np.maximum((length / _SEGMENT).astype(np.int64), 1)
        keep = segments >= 2  # the check sits at the second wrap point
        if iterations >= _MAX_ITERATIONS or not keep.any():
            break
        if not keep.all():
            store(~keep)
            todo, long_t, th, axial, segments, length = (todo[keep], long_t[keep], th[keep],
                                                         axial[keep], segments[keep],
                                                         length[keep])
            a, b, pa, pb = a[:, keep], b[:, keep], pa[:, keep], pb[:, keep]
        t = 1.0 / segments
        sense_th = np.where(long_t, -1.0, 1.0) * th
        w1 = _rotate_up(a, sense_th * t, t * axial)
        a, adj1 = _adjust_tangent_point(pa, a, w1)
        # (OpenSim rotates the already adjusted r1 for the second check.)
        w2 = _rotate_up(a, sense_th * (1.0 - t), (1.0 - t) * axial)
        b, adj2 = _adjust_tangent_point(pb, b, w2)
        moved = adj1 | adj2
        iterations += 1
        if not moved.any():
            break
        if not moved.all():
            store(~moved)
            todo, long_t, a, b, pa, pb = (todo[moved], long_t[moved], a[:, moved], b[:, moved],
                                          pa[:, moved], pb[:, moved])
        th, axial, length = _helix(a, b, long_t, radius)
    store(slice(None))
    return r1, r2, wrap_length


def _helix(a, b, long_wrap, radius):
    """Angle about the axis, axial rise and helix length from a to b ((3, m)
    coordinate arrays)."""
    axial = b[2] - a[2]
    ux, uy, vx, vy = a[0], a[1], b[0], b[1]
    th = np.arctan2(ux * vy - uy * vx, ux * vx + uy * vy)
    th = np.where(long_wrap, 2.0 * np.pi - th, th)
    return th, axial, np.sqrt((radius * th) ** 2 + axial ** 2)


def _rotate_up(r, angle, rise):
    """r ((3, m)) rotated by ``angle`` about z and moved ``rise`` along it."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.empty_like(r)
    x, y = r[0], r[1]
    out[0] = c * x - s * y
    out[1] = s * x + c * y
    out[2] = r[2] + rise
    return out


def _dot3(u, v):
    """dot of (3, m) coordinate arrays, in einsum's order on (m, 3) rows
    (_common.dot): (x + z) + y."""
    return (u[0] * v[0] + u[2] * v[2]) + u[1] * v[1]


def _cross3(a, b):
    """_common.cross on (3, m) coordinate arrays (the same products)."""
    out = np.empty_like(a)
    np.subtract(a[1] * b[2], a[2] * b[1], out=out[0])
    np.subtract(a[2] * b[0], a[0] * b[2], out=out[1])
    np.subtract(a[0] * b[1], a[1] * b[0], out=out[2])
    return out


def _unit3(v):
    """_common.normalize_or_zero on (3, m) coordinate arrays: (unit or zero, magnitude)."""
    mag = np.sqrt(_dot3(v, v))
    ok = mag >= EPS
    if ok.all():
        return v / mag, mag
    unit = np.where(ok, v / np.where(ok, mag, 1.0), 0.0)
    return unit, mag


def _adjust_tangent_point(pt, r, w):
    """WrapCylinder::_adjust_tangent_point on (3, m) coordinate arrays: if
    pt->r and r->w differ in angle to the axis by more than 0.1 degree, move
    r 1.5 times towards the point where the line pt-w crosses r's axial line."""
    pr, _ = _unit3(r - pt)
    rw, _ = _unit3(w - r)
    adjust = np.abs(np.arccos(pr[2]) - np.arccos(rw[2])) > _TANGENCY_THRESHOLD
    if not adjust.any():
        return r, adjust
    every = adjust.all()
    if every:
        ri, pti, wi = r, pt, w
    else:
        i = np.flatnonzero(adjust)
        ri, pti, wi = r[:, i], pt[:, i], w[:, i]
    # closest_point_on_line(x, r, dn): r moved along z by the z part of the
    # unit vector to x times the distance (WrapMath's unit vector times length).
    p1a = ri.copy()
    unit, mag = _unit3(pti - ri)
    p1a[2] += unit[2] * mag
    w1a = ri.copy()
    unit, mag = _unit3(wi - ri)
    w1a[2] += unit[2] * mag
    # intersect_lines(pt, w, p1a, w1a)'s point on the second line.
    vec1, _ = _unit3(wi - pti)
    vec2, _ = _unit3(w1a - p1a)
    normal = _cross3(vec1, vec2)
    denom = _dot3(normal, normal)
    t = _dot3(p1a - pti, _cross3(vec1, normal)) / denom
    cross_pt = p1a + t * vec2
    parallel = np.abs(denom) <= ROUNDOFF_ERROR
    if parallel.any():
        cross_pt[:, parallel] = np.nan
    moved = ri + 1.5 * (cross_pt - ri)
    if every:
        return moved, adjust
    out = r.copy()
    out[:, i] = moved
    return out, adjust


def _axis_point(p):
    """closest_point_on_line(p, _P0, dn): the axis point nearest p, as WrapMath
    computes it (unit vector times length, from _P0 = (0, 0, -1))."""
    unit, mag = normalize_or_zero(p - _P0)
    out = np.zeros_like(unit)
    out[:, 2] = -1.0 + unit[:, 2] * mag
    return out


def _z_cross(v):
    """cross(dn, v) for dn = z: (-v_y, v_x, 0)."""
    out = np.empty_like(v)
    np.negative(v[:, 1], out=out[:, 0])
    out[:, 1] = v[:, 0]
    out[:, 2] = 0.0 * v[:, 1] - 0.0 * v[:, 0]
    return out
