"""WrapEllipsoid segment by segment, compiled with numba: ellipsoid.py's
numpy arithmetic on one row, operation for operation and in the same order
(the fan's 298 closest points by Newton, the Levenberg-Marquardt tangent
points, the polyline), so the results are the numpy code's bit for bit
(tests/test_wrap_kernels.py). Imported only through ``_compiled``.

``wrap_segment`` is the per-segment contract a compiled path engine calls:
(p1, p2) tuples in the ellipsoid frame, ``dims`` the 3 radii (float64 array),
``axis``/``sign`` from ``_common.parse_quadrant``, ``method`` 0 hybrid,
1 midpoint, 2 axial; returns (status, r1, r2, length, has_path).

Every vector is a tuple (x, y, z). Orders of addition are numpy's:
``_dot`` is einsum's (x + z) + y (``_common.dot``), ``_sumsq`` is
np.sum(axis=1)'s (x + y) + z, ``_dot3`` the tangent search's (x + y) + z.

Units: metres, radians (scaled by 3 / sum(radii) inside, as OpenSim).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from muscleopt.constants import EPS, ROUNDOFF_ERROR

from ._common import INSIDE_RADIUS, MANDATORY_WRAP, NO_WRAP

_MU_BLEND_MIN = 0.7073      # ellipsoid._MU_BLEND_MIN ...
_MU_BLEND_MAX = 0.9
_NUM_FAN_SAMPLES = 300
_SV_BOUNDARY_BLEND = 0.3
_TINY = 1e-8
_SEGMENT = 0.001
_MAX_SEGMENTS = 499
HYBRID, MIDPOINT, AXIAL = 0, 1, 2
METHODS = {"hybrid": HYBRID, "midpoint": MIDPOINT, "axial": AXIAL}
_NAN3 = (np.nan, np.nan, np.nan)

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
def _dot3(a, b):
    return (a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]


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
def _unit3(v):
    """_tangent_point's unit: (x + y) + z, the zero vector below EPS."""
    mag = np.sqrt(_dot3(v, v))
    if mag >= EPS:
        return (v[0] / mag, v[1] / mag, v[2] / mag)
    return (0.0, 0.0, 0.0)


@_jit
def _get(v, i):
    if i == 0:
        return v[0]
    if i == 1:
        return v[1]
    return v[2]


@_jit
def _put(v, i, x):
    if i == 0:
        return (x, v[1], v[2])
    if i == 1:
        return (v[0], x, v[2])
    return (v[0], v[1], x)


@_jit
def _argmax3(x0, x1, x2):
    """np.argmax of three values: the first largest, the first NaN."""
    best, m = 0, x0
    if np.isnan(m):
        return 0
    if not (x1 <= m):
        best, m = 1, x1
        if np.isnan(m):
            return 1
    if not (x2 <= m):
        best = 2
    return best


# -- closest points (WrapEllipsoid::findClosestPoint, closestPointToEllipse) --

@_jit
def _closest_on_ellipse(a, b, u, v):
    """ellipsoid._closest_point_on_ellipse for one point: (x, y)."""
    a2, b2 = a * a, b * b
    a2u2, b2v2 = a2 * u * u, b2 * v * v
    near_x = abs(u) <= ROUNDOFF_ERROR
    near_y = abs(v) <= ROUNDOFF_ERROR
    if near_x and near_y:
        if a < b:
            return (-a if u < 0.0 else a), v
        return u, (-b if v < 0.0 else b)
    if near_x:
        if (a >= b) or (abs(v) >= b - a2 / b):
            return u, (b if v >= 0 else -b)
        y = b2 * v / (b2 - a2)
        return a * np.sqrt(abs(1.0 - (y / b) ** 2)), y
    if near_y:
        if (b >= a) or (abs(u) >= a - b2 / a):
            return (a if u >= 0 else -a), v
        x = a2 * u / (a2 - b2)
        return x, b * np.sqrt(abs(1.0 - (x / a) ** 2))
    if (u / a) ** 2 + (v / b) ** 2 < 1.0:
        t = 0.0
    else:
        t = max(a, b) * np.sqrt(u * u + v * v)
    t_used = t
    for _ in range(64):
        t_used = t
        P, Q = t + a2, t + b2
        f = P * P * Q * Q - a2u2 * Q * Q - b2v2 * P * P
        if abs(f) < 1e-09:
            break
        fp = 2.0 * (P * Q * (P + Q) - a2u2 * Q - b2v2 * P)
        t = t - f / fp
    return a2 * u / (t_used + a2), b2 * v / (t_used + b2)


@_jit
def _closest_general(a, u, v, w):
    """ellipsoid._closest_general_xyz / _newton_block for one point:
    ((x, y, z), converged)."""
    A2, B2, C2 = a[0] * a[0], a[1] * a[1], a[2] * a[2]
    if (u / a[0]) ** 2 + (v / a[1]) ** 2 + (w / a[2]) ** 2 < 1.0:
        t = 0.0
    else:
        t = max(max(a[0], a[1]), a[2]) * np.sqrt(u * u + v * v + w * w)
    au, bv, cw = A2 * u * u, B2 * v * v, C2 * w * w
    done = False
    for _ in range(64):
        P, Q, R = t + A2, t + B2, t + C2
        P2, Q2, R2 = P * P, Q * Q, R * R
        f = P2 * Q2 * R2 - au * Q2 * R2 - bv * P2 * R2 - cw * P2 * Q2
        if abs(f) < 1e-09:
            done = True
            break
        PQ, PR, QR = P * Q, P * R, Q * R
        fp = PQ * R * ((QR + PR) + PQ)
        fp = fp - au * QR * (Q + R)
        fp = fp - bv * PR * (P + R)
        fp = fp - cw * PQ * (P + Q)
        fp = fp * 2.0
        t = t - f / fp
    return (A2 * u / (t + A2), B2 * v / (t + B2), C2 * w / (t + C2)), done


@_jit
def _closest_point(a, dsum, dims, p, special_axis):
    """ellipsoid.closest_point_on_ellipsoid for one point: (closest, ok).
    ``dsum``: dims.sum()."""
    axis = special_axis
    if special_axis < 0:
        best_sum = np.inf
        for i in range(3):
            s = dsum - dims[i]
            if abs(_get(p, i)) <= ROUNDOFF_ERROR and best_sum > s:
                axis = i
                best_sum = s
    if axis == 0:
        y, z = _closest_on_ellipse(a[1], a[2], p[1], p[2])
        return (p[0], y, z), True
    if axis == 1:
        z, x = _closest_on_ellipse(a[2], a[0], p[2], p[0])
        return (x, p[1], z), True
    if axis == 2:
        x, y = _closest_on_ellipse(a[0], a[1], p[0], p[1])
        return (x, y, p[2]), True
    return _closest_general(a, p[0], p[1], p[2])


# -- the wrapping plane (wrapLine's "COMPUTE WRAPPING PLANE") --

_FAN = _NUM_FAN_SAMPLES - 2      # samples k = 1 .. 298
_SCALAR_TAIL = 8                 # Newton's last unconverged samples: one by one


@_jit
def _newton_step(t, au, bv, cw, A2, B2, C2):
    """One evaluation of _closest_general's Newton: (converged, next t)."""
    P, Q, R = t + A2, t + B2, t + C2
    P2, Q2, R2 = P * P, Q * Q, R * R
    f = P2 * Q2 * R2 - au * Q2 * R2 - bv * P2 * R2 - cw * P2 * Q2
    PQ, PR, QR = P * Q, P * R, Q * R
    fp = PQ * R * ((QR + PR) + PQ)
    fp = fp - au * QR * (Q + R)
    fp = fp - bv * PR * (P + R)
    fp = fp - cw * PQ * (P + Q)
    fp = fp * 2.0
    conv = abs(f) < 1e-09
    return conv, (t if conv else t - f / fp)


@_jit
def _fan_blade_sum(r1, r1r2, a, dsum, dims, prev, work):
    """ellipsoid._fan_blade_sum for one segment; ``prev``: the Frans point of
    the x plane (a failed closest-point search keeps the previous point).
    ``work``: a (15, 298) scratch array.

    The samples' Newton iterations run side by side (passes over the samples
    that the compiler vectorizes; a converged sample's t stays, being
    re-evaluated to the same converged f), each sample's iterates exactly
    those of _closest_general; the few that need more passes finish one by
    one. Then the unit vectors are summed in sample order."""
    A2, B2, C2 = a[0] * a[0], a[1] * a[1], a[2] * a[2]
    amax = max(max(a[0], a[1]), a[2])
    us, vs_, ws, ts, aus, bvs, cws, okf, spec = (work[0], work[1], work[2], work[3], work[4],
                                                 work[5], work[6], work[7], work[8])
    for i in range(_FAN):
        tt = (i + 1) / _NUM_FAN_SAMPLES
        u = r1[0] + tt * r1r2[0]
        v = r1[1] + tt * r1r2[1]
        w = r1[2] + tt * r1r2[2]
        us[i], vs_[i], ws[i] = u, v, w
        inside = (u / a[0]) ** 2 + (v / a[1]) ** 2 + (w / a[2]) ** 2 < 1.0
        ts[i] = 0.0 if inside else amax * np.sqrt(u * u + v * v + w * w)
        aus[i], bvs[i], cws[i] = A2 * u * u, B2 * v * v, C2 * w * w
        spec[i] = 1.0 if ((abs(u) <= ROUNDOFF_ERROR) or (abs(v) <= ROUNDOFF_ERROR)
                          or (abs(w) <= ROUNDOFF_ERROR)) else 0.0
    passes = 0
    while passes < 64:
        passes += 1
        left = 0
        for i in range(_FAN):
            conv, ts[i] = _newton_step(ts[i], aus[i], bvs[i], cws[i], A2, B2, C2)
            okf[i] = 1.0 if conv else 0.0
            left += 0 if conv else 1
        if left <= _SCALAR_TAIL:
            break
    if left:
        for i in range(_FAN):
            if okf[i] == 0.0:
                t = ts[i]
                conv = False
                for _ in range(passes, 64):
                    conv, t = _newton_step(t, aus[i], bvs[i], cws[i], A2, B2, C2)
                    if conv:
                        break
                ts[i] = t
                okf[i] = 1.0 if conv else 0.0
    # The closest points and unit vectors (vectorized), then the special
    # samples (on a coordinate plane: 2-D cases; failed: the previous point).
    cx, cy, cz, ex, ey, ez = work[9], work[10], work[11], work[12], work[13], work[14]
    special = 0
    for i in range(_FAN):
        u, v, w, t = us[i], vs_[i], ws[i], ts[i]
        x, y, z = A2 * u / (t + A2), B2 * v / (t + B2), C2 * w / (t + C2)
        cx[i], cy[i], cz[i] = x, y, z
        dx, dy, dz = x - u, y - v, z - w
        mag = np.sqrt((dx * dx + dz * dz) + dy * dy)
        good = mag >= EPS
        ex[i] = dx / mag if good else 0.0
        ey[i] = dy / mag if good else 0.0
        ez[i] = dz / mag if good else 0.0
        special += 1 if (spec[i] != 0.0 or okf[i] == 0.0) else 0
    if special:
        for i in range(_FAN):
            u, v, w = us[i], vs_[i], ws[i]
            if spec[i] != 0.0:
                c, ok = _closest_point(a, dsum, dims, (u, v, w), -1)
            else:
                c, ok = (cx[i], cy[i], cz[i]), okf[i] != 0.0
            if ok:
                prev = c
                if spec[i] == 0.0:
                    continue
            else:
                c = prev
            cx[i], cy[i], cz[i] = c
            dx, dy, dz = c[0] - u, c[1] - v, c[2] - w
            mag = np.sqrt((dx * dx + dz * dz) + dy * dy)
            if mag >= EPS:
                ex[i], ey[i], ez[i] = dx / mag, dy / mag, dz / mag
            else:
                ex[i] = ey[i] = ez[i] = 0.0
    sx, sy, sz = ex[0], ey[0], ez[0]
    for i in range(1, _FAN):
        sx, sy, sz = sx + ex[i], sy + ey[i], sz + ez[i]
    return (sx, sy, sz)


@_jit
def _wrapping_plane_point(p1p2, r1, r2, a, dsum, dims, method, work):
    """ellipsoid._wrapping_plane_point (with _fan) for one segment:
    (c1, fan_weight, r1, r2)."""
    r1r2 = _sub(r2, r1)
    mu_v, _ = _unit_or_zero(p1p2)
    mu = (abs(mu_v[0]), abs(mu_v[1]), abs(mu_v[2]))
    fan_weight = -np.inf
    c1 = _NAN3
    sv = _NAN3
    t = (-r1[0] / r1r2[0], -r1[1] / r1r2[1], -r1[2] / r1r2[2])
    t_sv0 = _add(r1, _scale(t[0], r1r2))
    t_sv1 = _add(r1, _scale(t[1], r1r2))
    t_sv2 = _add(r1, _scale(t[2], r1r2))
    t_c10, _ = _closest_point(a, dsum, dims, t_sv0, 0)
    t_c11, _ = _closest_point(a, dsum, dims, t_sv1, 1)
    t_c12, _ = _closest_point(a, dsum, dims, t_sv2, 2)
    best = _argmax3(mu[0], mu[1], mu[2])
    mu_b = _get(mu, best)
    t_b = _get(t, best)
    if best == 0:
        best_sv, best_c1 = t_sv0, t_c10
    elif best == 1:
        best_sv, best_c1 = t_sv1, t_c11
    else:
        best_sv, best_c1 = t_sv2, t_c12

    if method == MIDPOINT:
        sv = _add(r1, _scale(0.5, _sub(r2, r1)))
        new, ok = _closest_point(a, dsum, dims, sv, -1)
        if ok:
            c1 = new
    else:
        if method == HYBRID:
            if (t_b < 0.0) or (t_b > 1.0):
                s = 0.0
            elif t_b < _SV_BOUNDARY_BLEND:
                s = t_b / _SV_BOUNDARY_BLEND
            elif t_b > 1.0 - _SV_BOUNDARY_BLEND:
                s = (1.0 - t_b) / _SV_BOUNDARY_BLEND
            else:
                s = 1.0
            if (mu_b > _MU_BLEND_MIN) and (s < 1.0):
                mu_b = _MU_BLEND_MIN + s * (mu_b - _MU_BLEND_MIN)
        frans = (mu_b > _MU_BLEND_MIN) if method == HYBRID else True
        if frans:
            c1 = best_c1
            sv = best_sv
        if method == HYBRID and mu_b < _MU_BLEND_MAX:
            # _fan: the unit vectors from r1->r2 to their closest points.
            mid = _add(r1, _scale(0.5, r1r2))
            v_sum, _ = _unit_or_zero(_fan_blade_sum(r1, r1r2, a, dsum, dims, t_c10, work))
            tip = _add(mid, v_sum)
            projected, ok = _closest_point(a, dsum, dims, tip, -1)
            if mu_b <= _MU_BLEND_MIN:
                if ok:
                    c1 = projected
                sv = mid
                fan_weight = 1.0
            else:
                ttb = (mu_b - _MU_BLEND_MIN) / (_MU_BLEND_MAX - _MU_BLEND_MIN)
                t1 = projected if ok else t_c11
                t2 = _add(_scale(ttb, c1), _scale(1.0 - ttb, t1))
                sv = _add(_scale(ttb, sv), _scale(1.0 - ttb, mid))
                c2, ok2 = _closest_point(a, dsum, dims, t2, -1)
                if ok2:
                    c1 = c2
                fan_weight = 1.0 - ttb
    use_c1 = True if method != AXIAL else ((t_b > 0.0) and (t_b < 1.0))
    if use_c1:
        r1 = c1
        r2 = c1
    return c1, fan_weight, r1, r2


# -- the tangent points (WrapEllipsoid::calcTangentPoint) --

@_jit
def _residuals(x, d1, p, vs, vs4, a, a2):
    nr = (2.0 * x[0] / a2[0], 2.0 * x[1] / a2[1], 2.0 * x[2] / a2[2])
    e0 = _dot3(vs, x) + vs4
    q0, q1, q2 = x[0] / a[0], x[1] / a[1], x[2] / a[2]
    q0, q1, q2 = q0 * q0, q1 * q1, q2 * q2
    e1 = ((-1.0 + q0) + q1) + q2
    e2 = _dot3(nr, x) + d1
    e3 = _dot3(nr, p) + d1
    ssq = ((e0 * e0 + e1 * e1) + e2 * e2) + e3 * e3
    return (e0, e1, e2, e3), ssq, nr


@_jit
def _solve4(M, b, A):
    """ellipsoid._solve4 on one system: M (4, 4) array, b a 4-tuple, A a
    (4, 5) work array. Returns y (4-tuple)."""
    for i in range(4):
        for j in range(4):
            A[i, j] = M[i, j]
    A[0, 4], A[1, 4], A[2, 4], A[3, 4] = b
    for k in range(3):
        piv = k
        m = abs(A[k, k])
        if not np.isnan(m):
            for i in range(k + 1, 4):
                x = abs(A[i, k])
                if not (x <= m):
                    piv, m = i, x
                    if np.isnan(m):
                        break
        if piv != k:
            for c in range(k, 5):
                A[k, c], A[piv, c] = A[piv, c], A[k, c]
        reciprocal = 1.0 / A[k, k]
        for i in range(k + 1, 4):
            factor = A[i, k] * reciprocal
            for c in range(k + 1, 5):
                A[i, c] -= factor * A[k, c]
    y3 = A[3, 4] / A[3, 3]
    y2 = (A[2, 4] - A[2, 3] * y3) / A[2, 2]
    y1 = ((A[1, 4] - A[1, 2] * y2) - A[1, 3] * y3) / A[1, 1]
    y0 = (((A[0, 4] - A[0, 1] * y1) - A[0, 2] * y2) - A[0, 3] * y3) / A[0, 0]
    return (y0, y1, y2, y3)


@_jit
def _damped(JJ, diag, alpha, M):
    for i in range(4):
        for j in range(4):
            M[i, j] = JJ[i, j]
        M[i, i] = diag[i] * (1.0 + alpha)


@_jit
def _tangent_point(pe, r, p, a, vs, vs4, JJ, M, A):
    """ellipsoid._tangent_point for one point."""
    if abs(pe) < 0.0001:
        return p
    a2 = (a[0] * a[0], a[1] * a[1], a[2] * a[2])
    x = r
    nr = (2.0 * x[0] / a2[0], 2.0 * x[1] / a2[1], 2.0 * x[2] / a2[2])
    d1 = -_dot3(nr, x)
    ee, ssq, nr = _residuals(x, d1, p, vs, vs4, a, a2)
    pm = _unit3(p)
    s = (2.0 * p[0] / a2[0], 2.0 * p[1] / a2[1], 2.0 * p[2] / a2[2])
    if not (ssq > _TINY):
        return x
    alpha = 0.01
    nit = 0
    diag = np.empty(4)
    while True:
        nit += 1
        c1 = nr
        c2 = (2.0 * (2.0 * x[0]) / a2[0], 2.0 * (2.0 * x[1]) / a2[1], 2.0 * (2.0 * x[2]) / a2[2])
        pcos = _dot3(_unit3(_sub(p, x)), pm)
        dd = 1.0 - pcos ** 100.0 if pcos > 0.1 else 1.0
        v = (((-(vs[0] * ee[0]) - c1[0] * ee[1]) - c2[0] * ee[2]) - s[0] * ee[3],
             ((-(vs[1] * ee[0]) - c1[1] * ee[1]) - c2[1] * ee[2]) - s[1] * ee[3],
             ((-(vs[2] * ee[0]) - c1[2] * ee[1]) - c2[2] * ee[2]) - s[2] * ee[3],
             -ee[2] - ee[3])
        for i in range(3):
            for j in range(i, 3):
                JJ[i, j] = ((_get(vs, i) * _get(vs, j) + _get(c1, i) * _get(c1, j))
                            + _get(c2, i) * _get(c2, j)) + _get(s, i) * _get(s, j)
                JJ[j, i] = JJ[i, j]
            JJ[i, 3] = _get(c2, i) + _get(s, i)
            JJ[3, i] = JJ[i, 3]
        JJ[3, 3] = 2.0
        for i in range(4):
            diag[i] = JJ[i, i]
        # Raise the damping until a step lowers ssq (steps accumulate).
        _damped(JJ, diag, alpha, M)
        y = _solve4(M, v, A)
        vt = (dd * y[0] / 16.0, dd * y[1] / 16.0, dd * y[2] / 16.0, dd * y[3] / 16.0)
        x = (x[0] + vt[0], x[1] + vt[1], x[2] + vt[2])
        d1 += vt[3]
        ssqo = ssq
        ee, ssq, _ = _residuals(x, d1, p, vs, vs4, a, a2)
        alpha *= 4.0
        nit2 = 1
        while ssq >= ssqo and nit2 < 1000:
            _damped(JJ, diag, alpha, M)
            y = _solve4(M, v, A)
            vt = (dd * y[0] / 16.0, dd * y[1] / 16.0, dd * y[2] / 16.0, dd * y[3] / 16.0)
            x = (x[0] + vt[0], x[1] + vt[1], x[2] + vt[2])
            d1 = d1 + vt[3]
            ee, new, _ = _residuals(x, d1, p, vs, vs4, a, a2)
            ssqo = ssq
            ssq = new
            alpha *= 4.0
            nit2 += 1
        alpha /= 8.0
        # Then lengthen the step (x2 each time) while ssq keeps falling; undo the last.
        fakt = 0.5
        go = ssq <= ssqo
        nit2 = 0
        while go:
            fakt *= 2.0
            x = (x[0] + vt[0] * fakt, x[1] + vt[1] * fakt, x[2] + vt[2] * fakt)
            d1 = d1 + vt[3] * fakt
            ee, new, _ = _residuals(x, d1, p, vs, vs4, a, a2)
            ssqo = ssq
            ssq = new
            nit2 += 1
            go = ssq <= ssqo
            if nit2 >= 1000:
                break
        x = (x[0] - vt[0] * fakt, x[1] - vt[1] * fakt, x[2] - vt[2] * fakt)
        d1 = d1 - vt[3] * fakt
        ee, ssq, nr = _residuals(x, d1, p, vs, vs4, a, a2)
        if not (ssq > _TINY) or nit >= 50:
            return x


# -- the length on the surface (WrapEllipsoid::CalcDistanceOnEllipsoid) --

@_jit
def _distance(r1, r2, a, vs, vs4, far_side, factor):
    """ellipsoid._distance_on_ellipsoid for one segment: (length, second
    point, second-to-last point, number of points)."""
    chord = np.sqrt(_dot(_sub(r1, r2), _sub(r1, r2))) / factor
    length = chord * factor
    if chord < _SEGMENT:
        return length, r2, r1, 2
    q = chord / _SEGMENT
    if not (q < 9.2e18):  # numpy's astype(int64) of NaN / huge: INT64_MIN
        return np.nan, r2, r1, 2
    segs = min(int(q), _MAX_SEGMENTS)
    imax = _argmax3(abs(vs[0]), abs(vs[1]), abs(vs[2]))
    mu = -vs4 / _get(vs, imax)
    a0 = _put((0.0, 0.0, 0.0), imax, mu)
    ar1, _ = _unit_or_zero(_sub(r1, a0))
    ar2, _ = _unit_or_zero(_sub(r2, a0))
    phi0 = np.arccos(_dot(ar1, ar2))
    dphi = (-(2.0 * np.pi - phi0) if far_side else phi0) / segs
    vsz, _ = _unit_or_zero(_cross(ar1, ar2))
    vsy = _cross(vsz, ar1)
    f2 = mu / _get(a, imax)
    cc = f2 * f2 - 1.0
    total = 0.0
    prev = r1
    w1 = r2
    w2 = r1
    for k in range(1, segs):
        phi = k * dphi
        c, s = np.cos(phi), np.sin(phi)
        ray = (c * ar1[0] + s * vsy[0], c * ar1[1] + s * vsy[1], c * ar1[2] + s * vsy[2])
        f1 = (ray[0] / a[0], ray[1] / a[1], ray[2] / a[2])
        aa = (f1[0] * f1[0] + f1[1] * f1[1]) + f1[2] * f1[2]
        bb = 2.0 * (_get(f1, imax) * f2)
        mu3 = (-bb + np.sqrt(bb * bb - 4.0 * aa * cc)) / (2.0 * aa)
        pt = _add(a0, _scale(mu3, ray))
        d = _sub(pt, prev)
        piece = np.sqrt((d[0] * d[0] + d[2] * d[2]) + d[1] * d[1])
        total = piece if k == 1 else total + piece
        if k == 1:
            w1 = pt
        w2 = pt
        prev = pt
    d = _sub(r2, prev)
    piece = np.sqrt((d[0] * d[0] + d[2] * d[2]) + d[1] * d[1])
    total = piece if segs == 1 else total + piece
    return total, w1, w2, segs + 1


# -- one segment --

@_jit
def wrap_segment(p1, p2, dims, axis, sign, method, single_wrap):
    """ellipsoid._compute on one segment p1->p2 (tuples, ellipsoid frame, m):
    (status, r1, r2, length, has_path), r1/r2 NaN where not computed."""
    dsum = (dims[0] + dims[1]) + dims[2]
    factor = 3.0 / dsum
    p1 = _scale(factor, p1)
    p2 = _scale(factor, p2)
    a = (dims[0] * factor, dims[1] * factor, dims[2] * factor)
    q = (p1[0] / a[0], p1[1] / a[1], p1[2] / a[2])
    p1e = ((q[0] ** 2 + q[1] ** 2) + q[2] ** 2) - 1.0
    q = (p2[0] / a[0], p2[1] / a[1], p2[2] / a[2])
    p2e = ((q[0] ** 2 + q[1] ** 2) + q[2] ** 2) - 1.0
    if (p1e < -0.0001) or (p2e < -0.0001):
        return INSIDE_RADIUS, _NAN3, _NAN3, 0.0, False
    p1p2 = _sub(p1, p2)
    p1m, _ = _unit_or_zero(p1)
    p2m, _ = _unit_or_zero(p2)
    if abs(_dot(p1m, p2m) - 1.0) < 0.0001:  # p1, p2 in line with the centre
        return NO_WRAP, _NAN3, _NAN3, 0.0, False
    f1 = (p1p2[0] / a[0], p1p2[1] / a[1], p1p2[2] / a[2])
    f2 = (p2[0] / a[0], p2[1] / a[1], p2[2] / a[2])
    aa = _dot(f1, f1)
    bb = 2.0 * _dot(f1, f2)
    cc = _dot(f2, f2) - 1.0
    disc = bb * bb - 4.0 * aa * cc
    if disc < 0.0:
        return NO_WRAP, _NAN3, _NAN3, 0.0, False
    l1 = (-bb + np.sqrt(disc)) / (2.0 * aa)
    l2 = (-bb - np.sqrt(disc)) / (2.0 * aa)
    if not ((0.0 < l1) and (l1 < 1.0) and (0.0 < l2) and (l2 < 1.0)):
        return NO_WRAP, _NAN3, _NAN3, 0.0, False
    r1 = _add(p2, _scale(l1, p1p2))
    r2 = _add(p2, _scale(l2, p1p2))
    work = np.empty((15, _FAN)) if method == HYBRID else np.empty((15, 0))
    c1, fan_weight, r1, r2 = _wrapping_plane_point(p1p2, r1, r2, a, dsum, dims, method, work)

    if sign != 0:
        # Constrained: flip c1 to the active side, pulled towards the
        # dividing plane by the fan weight, back onto the surface.
        c = _get(c1, axis)
        if (1 if c >= 0.0 else -1) != sign:
            c1 = _put(c1, axis, -c)
            r1 = c1
            r2 = c1
            w = min(fan_weight, 1.0)
            if w > 0.0:
                bisection = (c + _get(c1, axis)) / 2.0
                x = _get(c1, axis)
                tc1 = _put(c1, axis, x + w * (bisection - x))
                new, ok = _closest_point(a, dsum, dims, tc1, -1)
                c1 = new if ok else tc1

    vs, _ = _unit_or_zero(_cross(p1p2, _sub(p1, c1)))
    vs4 = -_dot(vs, c1)
    JJ = np.empty((4, 4))
    M = np.empty((4, 4))
    A = np.empty((4, 5))
    r1 = _tangent_point(p1e, r1, p1, a, vs, vs4, JJ, M, A)
    r2 = _tangent_point(p2e, r2, p2, a, vs, vs4, JJ, M, A)

    length, w1, w2, npts = _distance(r1, r2, a, vs, vs4, False, factor)
    if sign != 0 and npts > 2:
        # A wrong-way wrap is redone the long way round ("far side").
        r1p1, _ = _unit_or_zero(_sub(p1, r1))
        r1w1, _ = _unit_or_zero(_sub(w1, r1))
        r2p2, _ = _unit_or_zero(_sub(p2, r2))
        r2w2, _ = _unit_or_zero(_sub(w2, r2))
        if (_dot(r1p1, r1w1) > 0.0) or (_dot(r2p2, r2w2) > 0.0):
            length = _distance(r1, r2, a, vs, vs4, True, factor)[0]
    return (MANDATORY_WRAP, (r1[0] / factor, r1[1] / factor, r1[2] / factor),
            (r2[0] / factor, r2[1] / factor, r2[2] / factor), length / factor, True)


@_jit
def wrap_ellipsoid_rows(p1s, p2s, dims, axis, sign, method, single_wrap,
                        status, r1s, r2s, lengths, has_path):
    """wrap_segment on each row of p1s, p2s ((n, 3), ellipsoid frame), written
    into the result arrays (filled as _common.empty_result)."""
    for i in range(p1s.shape[0]):
        st, r1, r2, length, path = wrap_segment(
            (p1s[i, 0], p1s[i, 1], p1s[i, 2]), (p2s[i, 0], p2s[i, 1], p2s[i, 2]),
            dims, axis, sign, method, single_wrap)
        status[i] = st
        if st == MANDATORY_WRAP:
            for k in range(3):
                r1s[i, k] = _get(r1, k)
                r2s[i, k] = _get(r2, k)
            lengths[i] = length
            has_path[i] = path


def warm_up() -> None:
    """Load the machine code now (numba loads or compiles it at the first
    call): one segment, with the argument types ellipsoid.py passes."""
    from ._common import empty_result

    out = empty_result(1)
    wrap_ellipsoid_rows(np.array([[0.0, 0.0, -0.1]]), np.array([[0.0, 0.01, 0.1]]),
                        np.array([0.02, 0.03, 0.05]), 0, 0, HYBRID, True, out["status"],
                        out["r1"], out["r2"], out["length"], out["has_path"])
