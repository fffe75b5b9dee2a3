"""OpenSim's WrapEllipsoid (OpenSim/Simulation/Wrap/WrapEllipsoid.cpp, 4.6),
vectorized over segments.

Not a geodesic: OpenSim picks a wrapping plane through p1, p2 and a point c1
on the surface (by the "midpoint", "axial" (Frans) or "hybrid" (Frans blended
with a fan of closest points) method), finds in that plane the tangent points
from p1 and p2 by a Levenberg-Marquardt iteration (calcTangentPoint), and
measures the plane's cut of the ellipsoid between them as a polyline of about
1 mm pieces (CalcDistanceOnEllipsoid). All of it runs in coordinates scaled by
3 / sum(radii), as OpenSim does; the iterations stop at the same tolerances,
so results agree with OpenSim's, not with an exact geodesic.

The ellipsoid frame: centred at the origin, radii along x, y, z. Units: metres.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._common import (EPS, INSIDE_RADIUS, MANDATORY_WRAP, ROUNDOFF_ERROR, WrapResult,
                      cross, dot, dsign, empty_result, norm, normalize_or_zero,
                      parse_quadrant, size_tag)
from ._compiled import kernel_module

_MU_BLEND_MIN = 0.7073      # below: 100% fan
_MU_BLEND_MAX = 0.9         # above: 100% Frans
_NUM_FAN_SAMPLES = 300
_SV_BOUNDARY_BLEND = 0.3
_TINY = 1e-8                # ELLIPSOID_TINY, calcTangentPoint's ssq target
_SEGMENT = 0.001            # CalcDistanceOnEllipsoid desiredSegLength (m)
_MAX_SEGMENTS = 499
_CHUNK = 256                # rows per block of the surface polyline
_NEWTON_BLOCK = 16384        # points per block of the closest-point Newton (cache)
_FAN_BLOCK = 16384          # fan sample points per block (cache)
_D4 = np.arange(4)


@dataclass(frozen=True)
class EllipsoidDimensions:
    """WrapEllipsoid's size (m): the radii along its x, y and z axes (the
    file's <dimensions>)."""

    radii: tuple[float, float, float] = field(metadata=size_tag("dimensions", 3, "radii"))


def wrap_segments(p1, p2, dimensions: EllipsoidDimensions, quadrant: str, method: str,
                  single_wrap: bool) -> WrapResult:
    """The registry's entry point (muscleopt.paths.wrapping.surfaces)."""
    return wrap_ellipsoid(p1, p2, dimensions.radii, quadrant, method)


def wrap_ellipsoid(p1, p2, dimensions, quadrant: str = "all", method: str = "hybrid") -> WrapResult:
    """Wrap segments p1->p2 ((N, 3), ellipsoid frame) over the ellipsoid with
    radii ``dimensions``. ``method``: "hybrid", "midpoint" or "axial"."""
    method = method.lower() if method not in ("Unassigned", None) else "hybrid"
    if method not in ("hybrid", "midpoint", "axial"):
        raise ValueError(f"wrap method {method!r} is not hybrid, midpoint or axial")
    axis, sign = parse_quadrant(quadrant)
    dims = np.asarray(dimensions, float).reshape(3)
    p1 = np.asarray(p1, float)
    p2 = np.asarray(p2, float)
    out = empty_result(p1.shape[0])
    compiled = kernel_module("_ellipsoid_kernel")
    if compiled is not None:  # the same arithmetic segment by segment (_ellipsoid_kernel.py)
        compiled.wrap_ellipsoid_rows(np.ascontiguousarray(p1), np.ascontiguousarray(p2), dims,
                                     axis, sign, compiled.METHODS[method], True, out["status"],
                                     out["r1"], out["r2"], out["length"], out["has_path"])
        return WrapResult(**out)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        _compute(p1, p2, dims, axis, sign, method, out)
    return WrapResult(**out)


def _compute(p1, p2, dims, axis, sign, method, out):
    factor = 3.0 / dims.sum()  # keep the numbers near 1
    p1 = p1 * factor
    p2 = p2 * factor
    a = dims * factor
    p1e = np.sum((p1 / a) ** 2, axis=1) - 1.0
    p2e = np.sum((p2 / a) ** 2, axis=1) - 1.0
    status = out["status"]
    inside = (p1e < -0.0001) | (p2e < -0.0001)
    status[inside] = INSIDE_RADIUS
    live = ~inside
    p1p2 = p1 - p2
    p1m, _ = normalize_or_zero(p1)
    p2m, _ = normalize_or_zero(p2)
    collinear = np.abs(dot(p1m, p2m) - 1.0) < 0.0001  # p1, p2 in line with the centre
    live &= ~collinear
    # Intersections of the line p1p2 with the ellipsoid, both within the segment.
    f1 = p1p2 / a
    f2 = p2 / a
    aa = dot(f1, f1)
    bb = 2.0 * dot(f1, f2)
    cc = dot(f2, f2) - 1.0
    disc = bb * bb - 4.0 * aa * cc
    live &= ~(disc < 0.0)
    l1 = (-bb + np.sqrt(disc)) / (2.0 * aa)
    l2 = (-bb - np.sqrt(disc)) / (2.0 * aa)
    live &= (0.0 < l1) & (l1 < 1.0) & (0.0 < l2) & (l2 < 1.0)
    idx = np.flatnonzero(live)
    if idx.size == 0:
        return
    p1, p2, p1p2, p1e, p2e = p1[idx], p2[idx], p1p2[idx], p1e[idx], p2e[idx]
    r1 = p2 + l1[idx, None] * p1p2
    r2 = p2 + l2[idx, None] * p1p2
    c1, sv, fan_weight, r1, r2, mu_b = _wrapping_plane_point(p1p2, r1, r2, a, dims, method)

    if sign != 0:
        # Constrained: flip c1 to the active side, pulled towards the
        # dividing plane by the fan weight, back onto the surface.
        flip = dsign(c1[:, axis]) != sign
        if flip.any():
            orig = c1[:, axis].copy()
            c1[flip, axis] = -c1[flip, axis]
            r1 = np.where(flip[:, None], c1, r1)
            r2 = np.where(flip[:, None], c1, r2)
            # (OpenSim's fallback for an unset fan weight compares -inf with
            # EQUAL_WITHIN_ERROR, which is never true: the weight stays -inf.)
            w = np.minimum(fan_weight, 1.0)
            pull = flip & (w > 0.0)
            if pull.any():
                bisection = (orig + c1[:, axis]) / 2.0
                tc1 = c1[pull].copy()
                tc1[:, axis] = tc1[:, axis] + w[pull] * (bisection[pull] - tc1[:, axis])
                new, ok = closest_point_on_ellipsoid(a, dims, tc1)
                c1[pull] = np.where(ok[:, None], new, tc1)

    # The wrapping plane vs . x + vs4 = 0 through p1, p2 and c1.
    vs, _ = normalize_or_zero(cross(p1p2, p1 - c1))
    vs4 = -dot(vs, c1)
    n = idx.size
    both = _tangent_point(np.concatenate([p1e, p2e]), np.concatenate([r1, r2]),
                          np.concatenate([p1, p2]), a, np.concatenate([vs, vs]),
                          np.concatenate([vs4, vs4]))
    r1, r2 = both[:n], both[n:]

    length, w1, w2, npts = _distance_on_ellipsoid(r1, r2, a, vs, vs4,
                                                  np.zeros(len(r1), bool), factor)
    if sign != 0:
        # A wrong-way wrap (first or last surface piece doubling back along the
        # straight line) is redone the long way round ("far side").
        r1p1, _ = normalize_or_zero(p1 - r1)
        r1w1, _ = normalize_or_zero(w1 - r1)
        r2p2, _ = normalize_or_zero(p2 - r2)
        r2w2, _ = normalize_or_zero(w2 - r2)
        redo = (npts > 2) & ((dot(r1p1, r1w1) > 0.0) | (dot(r2p2, r2w2) > 0.0))
        if redo.any():
            j = np.flatnonzero(redo)
            length[j] = _distance_on_ellipsoid(r1[j], r2[j], a, vs[j], vs4[j],
                                               np.ones(j.size, bool), factor)[0]

    status[idx] = MANDATORY_WRAP
    out["r1"][idx] = r1 / factor
    out["r2"][idx] = r2 / factor
    out["length"][idx] = length / factor
    out["has_path"][idx] = True


def _wrapping_plane_point(p1p2, r1, r2, a, dims, method):
    """'COMPUTE WRAPPING PLANE' of wrapLine: the surface point c1 (and sv on
    the muscle line) that orients the wrapping plane; also the starting r1, r2
    of the tangent search, and the fan weight used by constrained wraps."""
    n = r1.shape[0]
    rows = np.arange(n)
    r1r2 = r2 - r1
    mu = np.abs(normalize_or_zero(p1p2)[0])
    fan_weight = np.full(n, -np.inf)
    c1 = np.full((n, 3), np.nan)  # OpenSim starts from the previous wrap's c1;
    sv = np.full((n, 3), np.nan)  # every branch below overwrites it
    # Frans: where the muscle line crosses each coordinate plane.
    t = -r1 / r1r2
    t_sv = r1[:, None, :] + t[:, :, None] * r1r2[:, None, :]          # (n, 3 planes, 3)
    t_c1 = np.empty_like(t_sv)
    for i in range(3):
        t_c1[:, i], _ = closest_point_on_ellipsoid(a, dims, t_sv[:, i], special_axis=i)
    best = np.argmax(mu, axis=1)  # most parallel axis, first on ties
    mu_b = mu[rows, best]
    t_b = t[rows, best]

    if method == "midpoint":
        sv = r1 + 0.5 * (r2 - r1)
        new, ok = closest_point_on_ellipsoid(a, dims, sv)
        c1 = np.where(ok[:, None], new, c1)
    else:
        if method == "hybrid":
            # Fade the Frans result out when its sv nears the ends of r1->r2.
            s = np.ones(n)
            s = np.where((t_b < 0.0) | (t_b > 1.0), 0.0,
                         np.where(t_b < _SV_BOUNDARY_BLEND, t_b / _SV_BOUNDARY_BLEND,
                                  np.where(t_b > 1.0 - _SV_BOUNDARY_BLEND,
                                           (1.0 - t_b) / _SV_BOUNDARY_BLEND, 1.0)))
            fade = (mu_b > _MU_BLEND_MIN) & (s < 1.0)
            mu_b = np.where(fade, _MU_BLEND_MIN + s * (mu_b - _MU_BLEND_MIN), mu_b)
        frans = (mu_b > _MU_BLEND_MIN) if method == "hybrid" else np.ones(n, bool)
        c1 = np.where(frans[:, None], t_c1[rows, best], c1)
        sv = np.where(frans[:, None], t_sv[rows, best], sv)
        if method == "hybrid":
            fan = mu_b < _MU_BLEND_MAX
            if fan.any():
                j = np.flatnonzero(fan)
                c1[j], sv[j], fan_weight[j] = _fan(r1[j], r1r2[j], a, dims, mu_b[j],
                                                   c1[j], sv[j], t_c1[j])
    use_c1 = np.ones(n, bool) if method != "axial" else (t_b > 0.0) & (t_b < 1.0)
    r1 = np.where(use_c1[:, None], c1, r1)
    r2 = np.where(use_c1[:, None], c1, r2)
    return c1, sv, fan_weight, r1, r2, mu_b


def _fan(r1, r1r2, a, dims, mu_b, c1, sv, t_c1):
    """Fan technique: average of the unit vectors from points along r1->r2 to
    their closest surface points; blended with Frans between the mu limits."""
    n = r1.shape[0]
    mid = r1 + 0.5 * r1r2
    v_sum, _ = normalize_or_zero(_fan_blade_sum(r1, r1r2, a, dims, t_c1))
    tip = mid + v_sum
    pure = mu_b <= _MU_BLEND_MIN
    new_c1 = c1.copy()
    new_sv = sv.copy()
    weight = np.empty(n)
    projected, ok = closest_point_on_ellipsoid(a, dims, tip)
    if pure.any():
        new_c1[pure] = np.where(ok[pure, None], projected[pure], c1[pure])
        new_sv[pure] = mid[pure]
        weight[pure] = 1.0
    blend = ~pure
    if blend.any():
        ttb = (mu_b[blend] - _MU_BLEND_MIN) / (_MU_BLEND_MAX - _MU_BLEND_MIN)
        t1 = np.where(ok[blend, None], projected[blend], t_c1[blend, 1])
        t2 = ttb[:, None] * c1[blend] + (1.0 - ttb)[:, None] * t1
        new_sv[blend] = ttb[:, None] * sv[blend] + (1.0 - ttb)[:, None] * mid[blend]
        c2, ok2 = closest_point_on_ellipsoid(a, dims, t2)
        new_c1[blend] = np.where(ok2[:, None], c2, c1[blend])
        weight[blend] = 1.0 - ttb
    return new_c1, new_sv, weight


def _fan_blade_sum(r1, r1r2, a, dims, t_c1):
    """Sum over the fan samples r1 + k/300 r1r2 (k = 1..298) of the unit vectors
    to their closest surface points, (n, 3).

    Coordinates are kept as (samples, segments) arrays, a block of segments at
    a time; the arithmetic is the same as on (n, 298, 3) arrays, operation for
    operation and in numpy's order (einsum's 3-term dot sums (x² + z²) + y²; a
    sum over axis 1 of (n, 298, 3) adds the samples one after another)."""
    n = r1.shape[0]
    tt = (np.arange(1, _NUM_FAN_SAMPLES - 1) / _NUM_FAN_SAMPLES)[:, None]   # (S, 1)
    ns = tt.shape[0]
    total = np.empty((n, 3))
    step = max(1, _FAN_BLOCK // ns)
    r1c = np.ascontiguousarray(r1.T)           # (3, n): rows broadcast without buffering
    r1r2c = np.ascontiguousarray(r1r2.T)
    for s in range(0, n, step):
        e = min(n, s + step)
        q = [r1c[k, s:e] + tt * r1r2c[k, s:e] for k in range(3)]            # (S, m)
        u, v, w = q
        near = ((np.abs(u) <= ROUNDOFF_ERROR) | (np.abs(v) <= ROUNDOFF_ERROR)
                | (np.abs(w) <= ROUNDOFF_ERROR))
        x, y, z, ok = _closest_general_xyz(a, u, v, w)
        if near.any():
            # On a coordinate plane: OpenSim's 2-D special cases.
            sp, spok = closest_point_on_ellipsoid(a, dims, np.stack([u[near], v[near], w[near]],
                                                                    axis=1))
            x[near], y[near], z[near] = sp[:, 0], sp[:, 1], sp[:, 2]
            ok[near] = spok
        if not ok.all():
            # A failed closest-point search leaves OpenSim's output variable as it
            # was: the previous sample's point (or the Frans point for the first).
            prev = t_c1[s:e, 0].T.copy()
            c = np.stack([x, y, z])                                              # (3, S, m)
            for k in range(ns):
                c[:, k] = np.where(ok[k], c[:, k], prev)
                prev = c[:, k]
            x, y, z = c
        dx, dy, dz = x - u, y - v, z - w
        mag = np.sqrt((dx * dx + dz * dz) + dy * dy)
        bad = ~(mag >= EPS)                      # (NaN too)
        if bad.any():
            mag[bad] = 1.0
        else:
            bad = None
        acc = []
        for d in (dx, dy, dz):
            d /= mag
            if bad is not None:
                d[bad] = 0.0
            acc.append(_sum_in_order(d))
        total[s:e, 0], total[s:e, 1], total[s:e, 2] = acc
    return total


def _sum_in_order(x):
    """x (k, m) summed over k one term after another, x[0] + x[1] + ...: a
    reduce over the first axis does that for m > 1, but sums a single column
    pairwise (another rounding); accumulate always adds in order."""
    if x.shape[1] > 1:
        return np.add.reduce(x, axis=0)
    return np.add.accumulate(x, axis=0)[-1]


def _tangent_point(pe, r, p, a, vs, vs4):
    """WrapEllipsoid::calcTangentPoint: move r (on the surface, in the plane)
    until p->r is tangent to the ellipsoid; OpenSim's damped Gauss-Newton
    with its step-size searches, to ssq < 1e-8 or 50 iterations. (Centre m = 0.)
    Rows are independent: the caller passes the r1 and r2 searches together.

    ssq < 1e-8 is loose, so the result is the iterate where OpenSim stops:
    the arithmetic is OpenSim's, operation for operation and in its order
    (SimTK's Row * Vec adds left to right; its sums start from 0), on
    (coordinate, row) arrays of the rows still iterating. One exception: the
    damped normal matrix is solved by LU with partial pivoting where OpenSim
    inverts it (LAPACK getrf + getri) and multiplies; both are within
    rounding of each other."""
    r = r.copy()
    on = np.abs(pe) < 0.0001  # p itself is on the surface
    r[on] = p[on]
    idx = np.flatnonzero(~on)
    if idx.size == 0:
        return r
    x = r[idx].T.copy()            # (3, n) the tangent point r1
    p = p[idx].T.copy()            # p1
    vs = vs[idx].T.copy()
    vs4 = vs4[idx]
    a2 = (a * a)[:, None]          # SQR(a[i])
    ac = a[:, None]

    def dot3(u, v):
        return (u[0] * v[0] + u[1] * v[1]) + u[2] * v[2]

    def residuals(x, d1, p, vs, vs4):
        """(residuals (4, m), their sum of squares, the normal 2 x / a^2)."""
        nr = 2.0 * x / a2
        ee = np.empty((4, x.shape[1]))
        ee[0] = dot3(vs, x) + vs4
        q = x / ac
        q *= q
        ee[1] = ((-1.0 + q[0]) + q[1]) + q[2]
        ee[2] = dot3(nr, x) + d1
        ee[3] = dot3(nr, p) + d1
        e2 = ee * ee
        return ee, ((e2[0] + e2[1]) + e2[2]) + e2[3], nr

    def unit(v):
        """WrapMath::NormalizeOrZero of (3, m) columns."""
        mag = np.sqrt(dot3(v, v))
        ok = mag >= EPS
        return np.where(ok, v / np.where(ok, mag, 1.0), 0.0)

    nr = 2.0 * x / a2
    d1 = -dot3(nr, x)
    ee, ssq, nr = residuals(x, d1, p, vs, vs4)
    pm = unit(p)                   # p1 - m, normalized
    s = 2.0 * p / a2               # dedth[i][3]
    # Compact state of the rows still iterating (all of them step together, so
    # the iteration count is shared).
    rows = np.flatnonzero(ssq > _TINY)
    x_out = x.copy()
    if rows.size < idx.size:
        x, p, vs, ee, pm, nr, s = (q[:, rows] for q in (x, p, vs, ee, pm, nr, s))
        d1, vs4, ssq = d1[rows], vs4[rows], ssq[rows]
    alpha = np.full(rows.size, 0.01)
    ssqo = ssq.copy()
    nit = 0
    while rows.size:
        m = rows.size
        nit += 1
        # dedth: rows i < 3 are (vs_i, 2 x_i / a_i^2, 2 (2 x_i) / a_i^2, 2 p_i / a_i^2),
        # row 3 is (0, 0, 1, 1).
        c1 = nr
        c2 = 2.0 * (2.0 * x) / a2
        pcos = dot3(unit(p - x), pm)
        dd = np.where(pcos > 0.1, 1.0 - pcos ** 100, 1.0)
        # v = -dedth ee, dedth2 = dedth dedth^T, each sum from 0 in order.
        v = np.empty((4, m))
        v[:3] = ((-(vs * ee[0]) - c1 * ee[1]) - c2 * ee[2]) - s * ee[3]
        v[3] = -ee[2] - ee[3]
        JJ = np.empty((4, 4, m))       # (row, column, system)
        for i in range(3):
            for j in range(i, 3):
                JJ[i, j] = ((vs[i] * vs[j] + c1[i] * c1[j]) + c2[i] * c2[j]) + s[i] * s[j]
                JJ[j, i] = JJ[i, j]
        np.add(c2, s, out=JJ[:3, 3])
        JJ[3, :3] = JJ[:3, 3]
        JJ[3, 3] = 2.0
        diag = JJ[_D4, _D4].copy()     # (4, m)
        # Raise the damping until a step lowers ssq (steps accumulate): the
        # first try on every row, the retries on the rows it made worse.
        M = JJ.copy()
        M[_D4, _D4] = diag * (1.0 + alpha)
        vt = dd * _solve4(M, v) / 16.0
        x += vt[:3]
        d1 += vt[3]
        ssqo = ssq
        ee, ssq, _ = residuals(x, d1, p, vs, vs4)
        alpha *= 4.0
        k = np.flatnonzero(ssq >= ssqo)
        nit2 = 1
        while k.size and nit2 < 1000:
            M = JJ[:, :, k]
            M[_D4, _D4] = diag[:, k] * (1.0 + alpha[k])
            step = dd[k] * _solve4(M, v[:, k]) / 16.0
            vt[:, k] = step
            xk = x[:, k] + step[:3]
            d1k = d1[k] + step[3]
            een, new, _ = residuals(xk, d1k, p[:, k], vs[:, k], vs4[k])
            x[:, k] = xk
            d1[k] = d1k
            ee[:, k] = een
            ssqo[k] = ssq[k]
            ssq[k] = new
            alpha[k] *= 4.0
            nit2 += 1
            k = k[new >= ssqo[k]]
        alpha /= 8.0
        # Then lengthen the step (x2 each time) while ssq keeps falling; undo
        # the last. Rows that stop keep their values (masked updates).
        fakt = np.full(m, 0.5)
        go = ssq <= ssqo
        nit2 = 0
        while go.any():
            np.multiply(fakt, 2.0, out=fakt, where=go)
            xn = x + vt[:3] * fakt
            d1n = d1 + vt[3] * fakt
            een, new, _ = residuals(xn, d1n, p, vs, vs4)
            np.copyto(x, xn, where=go)
            np.copyto(d1, d1n, where=go)
            np.copyto(ee, een, where=go)
            np.copyto(ssqo, ssq, where=go)
            np.copyto(ssq, new, where=go)
            nit2 += 1
            go &= ssq <= ssqo
            if nit2 >= 1000:
                break
        x = x - vt[:3] * fakt
        d1 = d1 - vt[3] * fakt
        ee, ssq, nr = residuals(x, d1, p, vs, vs4)
        ssqo = ssq.copy()
        keep = ssq > _TINY
        if nit >= 50:
            keep[:] = False
        if not keep.all():
            x_out[:, rows] = x
            rows = rows[keep]
            x, p, vs, ee, pm, nr, s = (q[:, keep] for q in (x, p, vs, ee, pm, nr, s))
            d1, vs4, ssq, ssqo, alpha = (q[keep] for q in (d1, vs4, ssq, ssqo, alpha))
    r[idx] = x_out.T
    return r


def _solve4(M, b):
    """Solve M y = b for m systems of 4 equations: M (4, 4, m) (overwritten),
    b (4, m). Gaussian elimination with partial pivoting (the first largest
    |pivot|, as LAPACK's getf2), multipliers by the pivot's reciprocal.
    Returns y (4, m)."""
    A = np.empty((4, 5, M.shape[2]))
    A[:, :4] = M
    A[:, 4] = b
    for k in range(3):
        piv = k + np.argmax(np.abs(A[k:, k]), axis=0)
        for i in range(k + 1, 4):
            swap = piv == i
            if swap.any():
                row = A[k, k:].copy()
                np.copyto(A[k, k:], A[i, k:], where=swap)
                np.copyto(A[i, k:], row, where=swap)
        reciprocal = 1.0 / A[k, k]
        for i in range(k + 1, 4):
            factor = A[i, k] * reciprocal
            A[i, k + 1:] -= factor * A[k, k + 1:]
    y = np.empty_like(b)
    for k in range(3, -1, -1):
        acc = A[k, 4].copy()
        for j in range(k + 1, 4):
            acc -= A[k, j] * y[j]
        y[k] = acc / A[k, k]
    return y


def _distance_on_ellipsoid(r1, r2, a, vs, vs4, far_side, factor):
    """WrapEllipsoid::CalcDistanceOnEllipsoid: length of the polyline of the
    plane's cut of the ellipsoid from r1 to r2 (rays from a point a0 of the
    plane at equal angle steps, N = int(|r1 r2| / 1 mm) pieces, at most 499).
    The pieces are summed one after another, as OpenSim does (a row's sum
    does not depend on the other rows of the call).

    Returns (length, second point, second-to-last point, number of points),
    all scaled as the inputs."""
    n = r1.shape[0]
    chord = norm(r1 - r2) / factor
    length = chord * factor
    w1 = r2.copy()
    w2 = r1.copy()
    npts = np.full(n, 2)
    long_ = np.flatnonzero(~(chord < _SEGMENT))
    count = np.minimum((chord[long_] / _SEGMENT).astype(np.int64), _MAX_SEGMENTS)
    # Rows of similar piece counts together: a block computes its longest row's
    # count for every row (a row's sum does not depend on its block).
    order = np.argsort(count, kind="stable")
    long_, count = long_[order], count[order]
    for start in range(0, long_.size, _CHUNK):
        j = long_[start:start + _CHUNK]
        m = j.size
        rows = np.arange(m)
        segs = count[start:start + _CHUNK]
        # a0: where the plane meets the coordinate axis most normal to it.
        imax = np.argmax(np.abs(vs[j]), axis=1)
        mu = -vs4[j] / vs[j][rows, imax]
        a0 = np.zeros((m, 3))
        a0[rows, imax] = mu
        ar1, _ = normalize_or_zero(r1[j] - a0)
        ar2, _ = normalize_or_zero(r2[j] - a0)
        phi0 = np.arccos(dot(ar1, ar2))
        dphi = np.where(far_side[j], -(2.0 * np.pi - phi0), phi0) / segs
        vsz, _ = normalize_or_zero(cross(ar1, ar2))
        vsy = cross(vsz, ar1)
        top = int(segs.max())
        # (point, row) arrays of each coordinate: interior points 1..N-1.
        phi = np.arange(1, top)[:, None] * dphi
        cos, sin = np.cos(phi), np.sin(phi)
        ray = [cos * ar1[:, k] + sin * vsy[:, k] for k in range(3)]
        f1 = [ray[k] / a[k] for k in range(3)]
        aa = (f1[0] * f1[0] + f1[1] * f1[1]) + f1[2] * f1[2]
        # a0 is zero but on axis imax: f1 . f2 and f2 . f2 have one term.
        f2 = mu / a[imax]
        bb = 2.0 * (np.take_along_axis(np.stack(f1), imax[None, None, :], axis=0)[0] * f2)
        cc = f2 * f2 - 1.0
        mu3 = (-bb + np.sqrt(bb * bb - 4.0 * aa * cc)) / (2.0 * aa)
        pts = np.empty((3, top + 1, m))
        for k in range(3):
            pts[k, 0] = r1[j, k]
            pts[k, 1:top] = a0[:, k] + mu3 * ray[k]
            pts[k, segs, rows] = r2[j, k]                        # last point at index N
        d = np.diff(pts, axis=1)                                 # (3, top, m)
        pieces = np.sqrt((d[0] * d[0] + d[2] * d[2]) + d[1] * d[1])
        pieces[np.arange(top)[:, None] >= segs] = 0.0
        length[j] = _sum_in_order(pieces)
        npts[j] = segs + 1
        w1[j] = pts[:, 1].T
        w2[j] = pts[:, segs - 1, rows].T
    return length, w1, w2, npts


def closest_point_on_ellipsoid(a, dims, points, special_axis: int = -1):
    """WrapEllipsoid::findClosestPoint (Eberly, Graphics Gems IV): the point of
    the ellipsoid with radii ``a`` nearest each of ``points`` (M, 3).

    Points on a coordinate plane (within 2e-13; or all points, for
    ``special_axis`` 0/1/2) reduce to the 2-D ellipse of that plane; among
    several planes, the one whose ellipse has the smallest sum of radii
    (``dims``, the unscaled radii, as OpenSim). Returns (closest, ok); ok is
    False where the 3-D Newton iteration did not converge in 64 steps, in
    which case OpenSim leaves its output unchanged (callers keep the old value)."""
    m = points.shape[0]
    u, v, w = points[:, 0], points[:, 1], points[:, 2]
    if special_axis < 0:
        axis_of = np.full(m, -1)
        best_sum = np.full(m, np.inf)
        for i in range(3):
            s = dims.sum() - dims[i]
            near = np.abs(points[:, i]) <= ROUNDOFF_ERROR
            take = near & (best_sum > s)
            axis_of[take] = i
            best_sum[take] = s
    else:
        axis_of = np.full(m, special_axis)
    out = np.full((m, 3), np.nan)
    ok = np.ones(m, bool)
    A, B, C = a
    for i, (k1, k2, ra, rb) in enumerate(((1, 2, B, C), (2, 0, C, A), (0, 1, A, B))):
        sel = np.flatnonzero(axis_of == i)
        if sel.size:
            x, y = _closest_point_on_ellipse(ra, rb, points[sel, k1], points[sel, k2])
            out[sel, i] = points[sel, i]
            out[sel, k1] = x
            out[sel, k2] = y
    gen = np.flatnonzero(axis_of < 0)
    if gen.size:
        out[gen], ok[gen] = _closest_general(a, u[gen], v[gen], w[gen])
    return out, ok


def _closest_general(a, u, v, w):
    """Eberly's Newton iteration on t for points off the coordinate planes:
    stop at |f| < 1e-9 (absolute, as OpenSim) or give up after 64 steps.
    Returns ((M, 3) closest points, converged)."""
    x, y, z, done = _closest_general_xyz(a, u, v, w)
    return np.stack([x, y, z], axis=1), done


def _closest_general_xyz(a, u, v, w):
    """:func:`_closest_general` on coordinate arrays (any shape, same shape):
    (x, y, z, converged).

    The result depends on where OpenSim's iteration stops (|f| < 1e-9 is loose:
    the stopped t can be ~1e-6 from the root), so this runs the very same
    iterates with the same floating-point operations in the same order; only
    the bookkeeping differs (blocks that stay in cache, in-place ufuncs,
    converged points frozen rather than removed each step)."""
    A2, B2, C2 = a * a
    inside = (u / a[0]) ** 2 + (v / a[1]) ** 2 + (w / a[2]) ** 2 < 1.0
    if inside.all():  # the fan's samples: between the line's entry and exit
        t = np.zeros(inside.shape)
    else:
        t = np.where(inside, 0.0, a.max() * np.sqrt(u * u + v * v + w * w))
    au, bv, cw = A2 * u * u, B2 * v * v, C2 * w * w
    flat_t = t.reshape(-1)
    done = np.zeros(flat_t.size, bool)
    fa, fb, fc = au.reshape(-1), bv.reshape(-1), cw.reshape(-1)
    for s in range(0, flat_t.size, _NEWTON_BLOCK):
        e = s + _NEWTON_BLOCK
        _newton_block(flat_t[s:e], done[s:e], fa[s:e], fb[s:e], fc[s:e], A2, B2, C2)
    done = done.reshape(t.shape)
    return A2 * u / (t + A2), B2 * v / (t + B2), C2 * w / (t + C2), done


def _newton_block(t, done, au, bv, cw, A2, B2, C2):
    """Newton on f(t) = P²Q²R² - au Q²R² - bv P²R² - cw P²Q² (P = t + A2, ...)
    for one block, in place: t ends at the stopping iterate, done where
    |f| < 1e-9 was reached within 64 evaluations."""
    n = t.size
    buf = np.empty((12, n))
    cbuf = np.empty(n, bool)
    nbuf = np.empty(n, bool)
    tt = t.copy()
    idx = None                     # rows of the block still in the arrays (None: all)
    conv = cbuf
    start = 0
    if not tt.any():
        # Every point inside: the first evaluation, at t = 0, has scalar P, Q, R
        # (the same operations on fewer arrays).
        start = 1
        f, tmp, fp = buf[:3]
        P, Q, R = 0.0 + A2, 0.0 + B2, 0.0 + C2
        P2, Q2, R2 = P * P, Q * Q, R * R
        np.multiply(au, Q2, out=tmp)
        np.multiply(tmp, R2, out=tmp)
        np.subtract(P2 * Q2 * R2, tmp, out=f)
        np.multiply(bv, P2, out=tmp)
        np.multiply(tmp, R2, out=tmp)
        np.subtract(f, tmp, out=f)
        np.multiply(cw, P2, out=tmp)
        np.multiply(tmp, Q2, out=tmp)
        np.subtract(f, tmp, out=f)
        np.abs(f, out=tmp)
        np.less(tmp, 1e-09, out=cbuf)
        if cbuf.all():
            start = 64
        PQ, PR, QR = P * Q, P * R, Q * R
        np.multiply(au, QR, out=tmp)
        np.multiply(tmp, Q + R, out=tmp)
        np.subtract(PQ * R * ((QR + PR) + PQ), tmp, out=fp)
        np.multiply(bv, PR, out=tmp)
        np.multiply(tmp, P + R, out=tmp)
        np.subtract(fp, tmp, out=fp)
        np.multiply(cw, PQ, out=tmp)
        np.multiply(tmp, P + Q, out=tmp)
        np.subtract(fp, tmp, out=fp)
        np.multiply(fp, 2.0, out=fp)
        np.divide(f, fp, out=f)
        np.subtract(tt, f, out=tt, where=np.logical_not(cbuf, out=nbuf))
    for it in range(start, 64):
        k = tt.size
        P, Q, R, P2, Q2, R2, f, tmp, PQ, PR, QR, fp = buf[:, :k]
        conv = cbuf[:k]
        np.add(tt, A2, out=P)
        np.add(tt, B2, out=Q)
        np.add(tt, C2, out=R)
        np.multiply(P, P, out=P2)
        np.multiply(Q, Q, out=Q2)
        np.multiply(R, R, out=R2)
        # f = P2 * Q2 * R2 - au * Q2 * R2 - bv * P2 * R2 - cw * P2 * Q2
        np.multiply(P2, Q2, out=f)
        np.multiply(f, R2, out=f)
        np.multiply(au, Q2, out=tmp)
        np.multiply(tmp, R2, out=tmp)
        np.subtract(f, tmp, out=f)
        np.multiply(bv, P2, out=tmp)
        np.multiply(tmp, R2, out=tmp)
        np.subtract(f, tmp, out=f)
        np.multiply(cw, P2, out=tmp)
        np.multiply(tmp, Q2, out=tmp)
        np.subtract(f, tmp, out=f)
        np.abs(f, out=tmp)
        np.less(tmp, 1e-09, out=conv)
        nconv = np.count_nonzero(conv)
        if nconv == k:
            break
        # fp = 2 (PQ R (QR + PR + PQ) - au QR (Q + R) - bv PR (P + R) - cw PQ (P + Q))
        np.multiply(P, Q, out=PQ)
        np.multiply(P, R, out=PR)
        np.multiply(Q, R, out=QR)
        np.add(QR, PR, out=fp)
        np.add(fp, PQ, out=fp)
        np.multiply(PQ, R, out=tmp)
        np.multiply(tmp, fp, out=fp)
        np.multiply(au, QR, out=tmp)
        np.add(Q, R, out=P2)
        np.multiply(tmp, P2, out=tmp)
        np.subtract(fp, tmp, out=fp)
        np.multiply(bv, PR, out=tmp)
        np.add(P, R, out=P2)
        np.multiply(tmp, P2, out=tmp)
        np.subtract(fp, tmp, out=fp)
        np.multiply(cw, PQ, out=tmp)
        np.add(P, Q, out=P2)
        np.multiply(tmp, P2, out=tmp)
        np.subtract(fp, tmp, out=fp)
        np.multiply(fp, 2.0, out=fp)
        np.divide(f, fp, out=f)
        go = np.logical_not(conv, out=nbuf[:k])
        np.subtract(tt, f, out=tt, where=go)   # converged points keep their t
        if nconv and 2 * nconv >= k:
            # Drop the converged rows (their t is final).
            if idx is None:
                idx = np.arange(n)
            fin = idx[conv]
            t[fin] = tt[conv]
            done[fin] = True
            idx, tt, au, bv, cw = idx[go], tt[go], au[go], bv[go], cw[go]
    if idx is None:
        t[:] = tt
        done[:] = conv
    else:
        t[idx] = tt
        done[idx] = conv


def _closest_point_on_ellipse(a, b, u, v):
    """WrapEllipsoid::closestPointToEllipse, with its special cases near the axes."""
    a2, b2 = a * a, b * b
    a2u2, b2v2 = a2 * u * u, b2 * v * v
    near_x = np.abs(u) <= ROUNDOFF_ERROR
    near_y = np.abs(v) <= ROUNDOFF_ERROR
    x = np.empty_like(u)
    y = np.empty_like(v)
    # General case: Newton on t, stopping at |f| < 1e-9 or after 64 steps
    # (then using the t of the last evaluation).
    inside = (u / a) ** 2 + (v / b) ** 2 < 1.0
    t = np.where(inside, 0.0, max(a, b) * np.sqrt(u * u + v * v))
    todo = np.flatnonzero(~near_x & ~near_y)
    t_used = t.copy()
    # Compact copies of the points still iterating (rows leave when they converge).
    tt, au, bv = t[todo], a2u2[todo], b2v2[todo]
    for _ in range(64):
        if todo.size == 0:
            break
        P, Q = tt + a2, tt + b2
        f = P * P * Q * Q - au * Q * Q - bv * P * P
        go = ~(np.abs(f) < 1e-09)
        fp = 2.0 * (P * Q * (P + Q) - au * Q - bv * P)
        if go.all():
            t_used[todo] = tt
            tt = tt - f / fp
            continue
        t_used[todo] = tt
        todo, tt, au, bv = todo[go], tt[go] - f[go] / fp[go], au[go], bv[go]
    x[:] = a2 * u / (t_used + a2)
    y[:] = b2 * v / (t_used + b2)
    # Near the y axis (u = 0).
    s = near_x & ~near_y
    edge = s & ((a >= b) | (np.abs(v) >= b - a2 / b))
    x[edge] = u[edge]
    y[edge] = np.where(v[edge] >= 0, b, -b)
    inner = s & ~edge
    y[inner] = b2 * v[inner] / (b2 - a2)
    x[inner] = a * np.sqrt(np.abs(1.0 - (y[inner] / b) ** 2))
    # Near the x axis (v = 0).
    s = near_y & ~near_x
    edge = s & ((b >= a) | (np.abs(u) >= a - b2 / a))
    x[edge] = np.where(u[edge] >= 0, a, -a)
    y[edge] = v[edge]
    inner = s & ~edge
    x[inner] = a2 * u[inner] / (a2 - b2)
    y[inner] = b * np.sqrt(np.abs(1.0 - (x[inner] / a) ** 2))
    # At the centre.
    s = near_x & near_y
    if a < b:
        x[s] = np.where(u[s] < 0.0, -a, a)
        y[s] = v[s]
    else:
        x[s] = u[s]
        y[s] = np.where(v[s] < 0.0, -b, b)
    return x, y
