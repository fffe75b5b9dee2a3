"""OpenSim's WrapTorus (OpenSim/Simulation/Wrap/WrapTorus.cpp, 4.6),
vectorized over segments.

OpenSim finds the point of the muscle line "closest" to the torus' centre
circle (radius ``outer_radius`` in the z = 0 plane), puts a cylinder of
radius ``inner_radius`` tangent to that circle there, constrained to the side
facing the torus axis, and wraps over that cylinder. Its "closest" point is
the root of the residual calcCircleResids, which (as written in OpenSim)
weighs the circle term twice; we solve the same residual, from both end
points as OpenSim does, but with a converged Newton iteration where OpenSim
runs MINPACK lmdif to a 1e-4 relative tolerance: results can differ from
OpenSim's by that tolerance's effect.

WrapTorus always reports WRAPPED (never MANDATORY_WRAP), also when the
cylinder does not wrap; such results carry NaN points (OpenSim: NaN from its
unset previous wrap) and are never chosen by the path.

Units: metres.
"""
from __future__ import annotations

import numpy as np

from . import cylinder as _cylinder
from ._common import WRAPPED, WrapResult, dsign, empty_result, normalize_or_zero, parse_quadrant

_CYL_LENGTH = 10000.0


def wrap_torus(p1, p2, inner_radius: float, outer_radius: float, quadrant: str = "all",
               single_wrap: bool = True) -> WrapResult:
    """Wrap segments p1->p2 ((N, 3), torus frame) over a torus."""
    axis, sign = parse_quadrant(quadrant)
    p1 = np.asarray(p1, float)
    p2 = np.asarray(p2, float)
    n = p1.shape[0]
    out = empty_result(n)
    with np.errstate(invalid="ignore", divide="ignore"):
        centre, found = _closest_on_circle(float(outer_radius), p1, p2, axis, sign)
    idx = np.flatnonzero(found)
    if idx.size == 0:
        return WrapResult(**out)
    out["status"][idx] = WRAPPED
    # Cylinder frame: origin at the circle point c, x towards the torus axis,
    # y = -z of the torus, z = x cross y along the circle.
    c = centre[idx]
    x_axis, _ = normalize_or_zero(-c)
    y_axis = np.broadcast_to([0.0, 0.0, -1.0], x_axis.shape)
    z_axis = np.cross(x_axis, y_axis)
    rot = np.stack([x_axis, y_axis, z_axis], axis=1)          # rows: torus -> cylinder
    q1 = np.einsum("nij,nj->ni", rot, p1[idx] - c)
    q2 = np.einsum("nij,nj->ni", rot, p2[idx] - c)
    # OpenSim's local cylinder never gets its quadrant finalized: its
    # defaults (axis x, sign +1) apply, the same as the "+x" it is given.
    res = _cylinder._wrap(q1, q2, float(inner_radius), _CYL_LENGTH, 0, 1, single_wrap)
    ok = res.has_path
    back = lambda r: np.einsum("nji,nj->ni", rot, r) + c   # cylinder -> torus
    out["r1"][idx] = np.where(ok[:, None], back(res.r1), np.nan)
    out["r2"][idx] = np.where(ok[:, None], back(res.r2), np.nan)
    out["length"][idx] = np.where(ok, res.length, 0.0)
    out["has_path"][idx] = ok
    return WrapResult(**out)


def _residual(u, a, nvec, r):
    """calcCircleResids for the line a + u n, and its derivative in u."""
    c2 = 2.0 * np.sum(a * nvec, axis=1)
    c3 = a[:, 0] * nvec[:, 0] + a[:, 1] * nvec[:, 1]
    c4 = nvec[:, 0] ** 2 + nvec[:, 1] ** 2
    c5 = a[:, 0] ** 2 + a[:, 1] ** 2
    q = u * u * c4 + 2.0 * c3 * u + c5
    sq = np.sqrt(q)
    g = 2.0 * c4 * u + 2.0 * c3
    f = c2 + 2.0 * u - 2.0 * r * g / sq
    df = 2.0 - 2.0 * r * (2.0 * c4 / sq - 0.5 * g * g / (q * sq))
    return f, df


def _solve(a, b, r):
    """Root of the residual along a->b from u = 0 (safeguarded Newton)."""
    nvec, _ = normalize_or_zero(b - a)
    u = np.zeros(a.shape[0])
    f, df = _residual(u, a, nvec, r)
    for _ in range(100):
        step = -f / df
        step = np.where(np.isfinite(step), step, 0.0)
        # Halve a step that does not reduce |f| (a few times at most).
        trial = u + step
        ft, dft = _residual(trial, a, nvec, r)
        for _ in range(30):
            bad = ~(np.abs(ft) <= np.abs(f)) & (step != 0.0)
            if not bad.any():
                break
            step = np.where(bad, 0.5 * step, step)
            trial = u + step
            ft, dft = _residual(trial, a, nvec, r)
        done = np.abs(step) <= 1e-13 * (1.0 + np.abs(u))
        u, f, df = trial, ft, dft
        if done.all():
            break
    return a + u[:, None] * nvec


def _closest_on_circle(radius, p1, p2, axis, sign):
    """WrapTorus::findClosestPoint: the circle point under the better of the two
    line points found from p1 and from p2; False where a constrained torus has
    neither on its active side (no wrap)."""
    a1 = _solve(p1, p2, radius)
    a2 = _solve(p2, p1, radius)

    def distance(x):
        rho = np.sqrt(x[:, 0] ** 2 + x[:, 1] ** 2)
        return np.sqrt(np.sum(x * x, axis=1) + radius * radius - 2.0 * radius * rho)

    d1, d2 = distance(a1), distance(a2)
    found = np.ones(p1.shape[0], bool)
    if sign != 0:
        ok1 = dsign(a1[:, axis]) == sign
        ok2 = dsign(a2[:, axis]) == sign
        second = np.where(ok1 & ok2, ~(d1 < d2), ~ok1 & ok2)
        found = ok1 | ok2
    else:
        second = ~(d1 < d2)
    best = np.where(second[:, None], a2, a1)
    rho = np.sqrt(best[:, 0] ** 2 + best[:, 1] ** 2)
    centre = np.stack([best[:, 0] * radius / rho, best[:, 1] * radius / rho,
                       np.zeros_like(rho)], axis=1)
    return centre, found
