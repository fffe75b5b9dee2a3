"""Shared pieces of the wrap-surface algorithms: the result record, the
quadrant rule, and the small vector routines of OpenSim's WrapMath, all
vectorized over a leading axis of N line segments.

Units: metres (every length and position), radians.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# ROUNDOFF_ERROR: EQUAL_WITHIN_ERROR's; EPS: WrapMath::NormalizeOrZero's threshold.
from muscleopt.constants import EPS, ROUNDOFF_ERROR


def size_tag(tag: str, count: int = 1, xsd_type: str = "positive") -> dict:
    """Metadata of a field of a surface's dimensions dataclass: the XML
    element that holds it in .osim and URDF muscles files, how many numbers it
    holds, and its XML Schema type (io/urdf_schema.py). The readers require
    every value to be positive."""
    return {"tag": tag, "count": count, "xsd_type": xsd_type}

# WrapObject::WrapAction (OpenSim/Simulation/Wrap/WrapObject.h).
NO_WRAP = 0          # the segment misses the surface
INSIDE_RADIUS = 1    # an end point is inside the surface
WRAPPED = 2          # wraps, but another segment of the path may wrap better
MANDATORY_WRAP = 3   # the straight line crosses the surface: this segment must wrap


@dataclass(frozen=True)
class WrapResult:
    """The wrap of N segments p1->p2 over one surface, in the surface frame.

    ``status``: WrapAction code per segment (NO_WRAP .. MANDATORY_WRAP).
    ``r1``, ``r2``: (N, 3) tangent points nearest p1 and p2 (NaN when not computed).
    ``length``: (N,) path length on the surface from r1 to r2.
    ``has_path``: (N,) the wrap produced surface points (OpenSim: a non-empty
    ``wrap_pts``); GeometryPath keeps a wrap only then.
    """

    status: np.ndarray
    r1: np.ndarray
    r2: np.ndarray
    length: np.ndarray
    has_path: np.ndarray

    @property
    def wrapped(self) -> np.ndarray:
        return (self.status >= WRAPPED) & self.has_path


def empty_result(count: int) -> dict:
    """Mutable arrays for a result; status NO_WRAP, points NaN."""
    return dict(status=np.zeros(count, dtype=np.int8),
                r1=np.full((count, 3), np.nan), r2=np.full((count, 3), np.nan),
                length=np.zeros(count), has_path=np.zeros(count, dtype=bool))


def parse_quadrant(quadrant: str) -> tuple[int, int]:
    """(wrap axis, wrap sign) as WrapObject::extendFinalizeFromProperties; sign 0 = all."""
    q = (quadrant or "Unassigned").strip()
    if q in ("all", "ALL", "All", "Unassigned", ""):
        return 0, 0
    table = {"-x": (0, -1), "-X": (0, -1), "-y": (1, -1), "-Y": (1, -1),
             "-z": (2, -1), "-Z": (2, -1)}
    for axis, letter in enumerate("xyz"):
        for s in (letter, letter.upper()):
            table[s] = table["+" + s] = (axis, 1)
    if q not in table:
        raise ValueError(f"quadrant {quadrant!r} is not one of all, x, -x, y, -y, z, -z")
    return table[q]


def dsign(x: np.ndarray) -> np.ndarray:
    """SimmMacros DSIGN: +1 for x >= 0 (also -0.0), else -1 (NaN gives -1)."""
    return np.where(x >= 0.0, 1, -1)


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def norm(a: np.ndarray) -> np.ndarray:
    return np.sqrt(dot(a, a))


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products of (..., 3) arrays: numpy's arithmetic (a1 b2 - a2 b1, ...)
    without its axis handling, which costs more than the products on the
    small arrays of the iterations."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def normalize_or_zero(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """WrapMath::NormalizeOrZero: (unit vector or zero, magnitude)."""
    mag = norm(v)
    ok = mag >= EPS
    if ok.all():  # the usual case: one division, no masks (the same quotients)
        return v / mag[..., None], mag
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(ok[..., None], v / np.where(ok, mag, 1.0)[..., None], 0.0)
    return unit, mag


def unit_vec3(v: np.ndarray) -> np.ndarray:
    """SimTK::UnitVec3(v): v / |v| (NaN for a zero vector)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / norm(v)[..., None]


def closest_point_on_line(pt, line_pt, line):
    """WrapMath::GetClosestPointOnLineToPoint: closest point to ``pt`` on the
    line through ``line_pt`` along ``line`` (not necessarily unit), and t."""
    v1, mag = normalize_or_zero(pt - line_pt)
    # One direction for every point is normalized once (the same quotients).
    v2, mag2 = normalize_or_zero(np.asarray(line, float))
    t = dot(v1, v2) * mag
    closest = line_pt + t[..., None] * v2
    with np.errstate(invalid="ignore", divide="ignore"):
        return closest, t / mag2


def intersect_lines(p1, p2, p3, p4):
    """WrapMath::IntersectLines: closest points of line p1p2 and line p3p4.

    Returns (pint1, s, pint2, t, ok); s along p1->p2 and t along p3->p4 as
    fractions of those segments. Parallel lines: ok False, s = t = NaN and the
    points NaN (OpenSim leaves them unset)."""
    p1, p2, p3, p4 = np.broadcast_arrays(p1, p2, p3, p4)
    vec1, mag1 = normalize_or_zero(p2 - p1)
    vec2, mag2 = normalize_or_zero(p4 - p3)
    normal = cross(vec1, vec2)
    denom = dot(normal, normal)
    ok = ~(np.abs(denom) <= ROUNDOFF_ERROR)
    d = p3 - p1
    with np.errstate(invalid="ignore", divide="ignore"):
        # det([d; vec; cross]) = d . (vec x cross)
        t = dot(d, cross(vec1, normal)) / denom
        s = dot(d, cross(vec2, normal)) / denom
        pint2 = p3 + t[..., None] * vec2
        pint1 = p1 + s[..., None] * vec1
        s = s / mag1
        t = t / mag2
    if not ok.all():  # masks only when some lines are parallel
        nan = np.nan
        s = np.where(ok, s, nan)
        t = np.where(ok, t, nan)
        pint1 = np.where(ok[..., None], pint1, nan)
        pint2 = np.where(ok[..., None], pint2, nan)
    return pint1, s, pint2, t, ok


LINE_EPSILON = 1e-5  # WrapMath.cpp


def intersect_segment_plane(pt1, pt2, normal, d):
    """WrapMath::IntersectLineSegPlane: (hit, point) of segment pt1-pt2 with
    the plane normal . x + d = 0."""
    vec = pt2 - pt1
    dp = dot(vec, normal)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-d - dot(normal, pt1)) / dp
    hit = ~(np.abs(dp) < LINE_EPSILON) & ~(t < -LINE_EPSILON) & ~(t > 1.0 + LINE_EPSILON)
    return hit, pt1 + t[..., None] * vec
