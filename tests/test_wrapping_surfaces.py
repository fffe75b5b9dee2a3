"""Wrap surfaces: analytic cases, and every surface / quadrant / method
against OpenSim on a synthetic model (two free points, one surface), since
the shared models use only cylinders and ellipsoids."""
from __future__ import annotations

import numpy as np
import pytest

from muscleopt.model.description import PathWrap, Source, Transform, WrapObject
from muscleopt.paths.wrapping.surfaces import dimensions_from_tags
from muscleopt.paths.wrapping import (MANDATORY_WRAP, NO_WRAP, WRAPPED, closest_point_on_ellipsoid,
                                      compute_wrapped_path, parse_quadrant, wrap_cylinder,
                                      wrap_ellipsoid, wrap_sphere, wrap_torus,
                                      wrapped_path_length)


def _total(p1, p2, res):
    return np.where(res.wrapped,
                    np.linalg.norm(p1 - res.r1, axis=1) + res.length
                    + np.linalg.norm(p2 - res.r2, axis=1),
                    np.linalg.norm(p1 - p2, axis=1))


# -- analytic cases -------------------------------------------------------------------


def test_sphere_great_circle():
    R = 0.02
    ang = np.linspace(0.3, 1.2, 7)          # half-angle of p1, p2 seen from the centre
    d = 0.05
    p1 = np.stack([-d * np.sin(ang), -d * np.cos(ang), 0 * ang], axis=1)
    p2 = np.stack([d * np.sin(ang), -d * np.cos(ang), 0 * ang], axis=1)
    res = wrap_sphere(p1, p2, R)
    crosses = d * np.cos(ang) < R
    assert np.array_equal(res.wrapped, crosses)
    # Tangent lines sqrt(d^2 - R^2) and the arc R (2 ang - 2 acos(R/d)).
    expected = 2 * np.sqrt(d * d - R * R) + R * (2 * ang - 2 * np.arccos(R / d))
    w = res.wrapped
    assert np.allclose(_total(p1, p2, res)[w], expected[w], atol=1e-12, rtol=0)
    assert np.allclose(np.linalg.norm(res.r1[w], axis=1), R, atol=1e-12)
    assert np.allclose(np.sum(res.r1[w] * (p1[w] - res.r1[w]), axis=1), 0, atol=1e-12)
    assert np.all(res.status[w] == WRAPPED)


def test_sphere_constrained_far_side_length_is_negative():
    # Points just below a sphere constrained to +y (the line crosses it):
    # the path goes over the top, more than half way round. OpenSim reports
    # that far-side arc with a *negative* length, -R * arc; we reproduce it.
    R, x, y = 0.02, 0.008, 0.019
    p1 = np.array([[-x, -y, 0.0]])
    p2 = np.array([[x, -y, 0.0]])
    d = np.hypot(x, y)
    off = np.arccos(R / d)
    arc = 2 * ((np.pi - np.arctan2(x, y)) - off)                       # over the top
    assert arc > np.pi
    far = wrap_sphere(p1, p2, R, "+y")
    assert far.wrapped[0] and np.linalg.norm(far.r1[0]) == pytest.approx(R, abs=1e-15)
    assert far.length[0] == pytest.approx(-R * arc, abs=1e-12)
    assert np.linalg.norm(p1[0] - far.r1[0]) == pytest.approx(np.sqrt(d * d - R * R), abs=1e-12)
    free = wrap_sphere(p1, p2, R, "all")      # unconstrained: the short way, under the sphere
    assert free.length[0] == pytest.approx(R * (2 * np.arctan2(x, y) - 2 * off), abs=1e-12)


def test_cylinder_planar_wrap_is_exact():
    # Points in a plane normal to the axis: tangents + arc.
    R, d = 0.015, 0.04
    half = np.array([1.0, 1.25, 1.3, 1.4])   # half-angle between p1, p2 seen from the axis
    p1 = np.stack([-d * np.sin(half), d * np.cos(half), 0 * half], axis=1)
    p2 = np.stack([d * np.sin(half), d * np.cos(half), 0 * half], axis=1)
    t, off = np.sqrt(d * d - R * R), np.arccos(R / d)
    short = 2 * t + R * (2 * half - 2 * off)
    crosses = d * np.cos(half) < R
    assert crosses.tolist() == [False, True, True, True]
    for quadrant in ("all", "+y"):
        res = wrap_cylinder(p1, p2, R, 0.1, quadrant)
        assert np.array_equal(res.wrapped, crosses)
        assert np.allclose(_total(p1, p2, res)[crosses], short[crosses], atol=1e-12)
    # Constrained to -y: round the far side.
    res = wrap_cylinder(p1[crosses], p2[crosses], R, 0.1, "-y")
    long_way = 2 * t + R * (2 * np.pi - 2 * half[crosses] - 2 * off)
    assert res.wrapped.all()
    assert np.allclose(_total(p1[crosses], p2[crosses], res), long_way, atol=1e-12)


def test_cylinder_helix_length():
    # End points at different heights: the surface part is OpenSim's helix,
    # sqrt((R theta)^2 + dz^2) between its tangent points; with tangent
    # sliding (several wraps on the path) the whole path approaches the
    # geodesic, a straight line on the unrolled cylinder.
    R, d, h = 0.015, 0.04, 1.3
    p1 = np.array([[-d * np.sin(h), d * np.cos(h), -0.02]])
    p2 = np.array([[d * np.sin(h), d * np.cos(h), 0.03]])
    for single in (True, False):
        res = wrap_cylinder(p1, p2, R, 0.2, "all", single_wrap=single)
        r1, r2 = res.r1[0], res.r2[0]
        theta = np.arctan2(r1[0] * r2[1] - r1[1] * r2[0], r1[:2] @ r2[:2])
        assert np.linalg.norm(r1[:2]) == pytest.approx(R, abs=1e-12)
        assert res.length[0] == pytest.approx(np.hypot(R * theta, r2[2] - r1[2]), abs=1e-14)
    t = np.sqrt(d * d - R * R)
    arc = R * (2 * h - 2 * np.arccos(R / d))
    geodesic = np.hypot(2 * t + arc, 0.05)
    slid = _total(p1, p2, wrap_cylinder(p1, p2, R, 0.2, "all", single_wrap=False))[0]
    plain = _total(p1, p2, wrap_cylinder(p1, p2, R, 0.2, "all", single_wrap=True))[0]
    print(f"helix: geodesic {geodesic:.9f}, slid {slid:.9f}, unslid {plain:.9f}")
    assert slid == pytest.approx(geodesic, abs=1e-6)
    assert plain >= geodesic - 1e-9          # no path over the surface beats the geodesic
    # Both tangent points (z = 0.0039, 0.0061) beyond a shorter cylinder's ends: no wrap.
    assert wrap_cylinder(p1, p2, R, 0.006, "all").status[0] == NO_WRAP
    assert wrap_cylinder(p1, p2, R, 0.009, "all").status[0] == MANDATORY_WRAP


def test_cylinder_inside_and_miss():
    res = wrap_cylinder(np.array([[0.001, 0, 0], [0.05, 0.05, 0]]),
                        np.array([[0.05, 0, 0], [0.05, -0.05, 0]]), 0.01, 0.1)
    assert res.status.tolist() == [1, NO_WRAP] and not res.wrapped.any()


def test_ellipsoid_with_equal_radii_is_the_sphere():
    R = 0.02
    rng = np.random.default_rng(3)
    p1 = rng.uniform(-0.06, 0.06, (400, 3))
    p2 = rng.uniform(-0.06, 0.06, (400, 3))
    sph = wrap_sphere(p1, p2, R)
    for method in ("hybrid", "midpoint", "axial"):
        ell = wrap_ellipsoid(p1, p2, [R, R, R], "all", method)
        both = sph.wrapped & ell.wrapped
        assert both.sum() > 40 and np.array_equal(sph.wrapped, ell.wrapped)
        assert np.all(ell.status[both] == MANDATORY_WRAP)
        # Tangent points on the surface; polyline of ~1 mm chords vs the arc.
        assert np.allclose(np.linalg.norm(ell.r1[both], axis=1), R, atol=1e-5)
        err = _total(p1, p2, ell)[both] - _total(p1, p2, sph)[both]
        assert np.abs(err).max() < 2e-5, method


def test_ellipsoid_closest_point():
    # (In scaled coordinates, as the wrap uses it: OpenSim's absolute 1e-9
    # tolerance is out of reach for large coordinates.)
    a = np.array([0.6, 1.0, 1.4])
    rng = np.random.default_rng(1)
    pts = rng.uniform(-2, 2, size=(500, 3))
    c, ok = closest_point_on_ellipsoid(a, a, pts)
    assert ok.all()
    assert np.allclose(np.sum((c / a) ** 2, axis=1), 1.0, atol=1e-9)
    # The offset is along the surface normal.
    normal = c / a**2
    cross = np.cross(pts - c, normal)
    assert np.abs(cross).max() < 1e-6


def test_torus_planar_case():
    # Vertical line through the tube at y = 0: wraps round the tube's inner side.
    Ro, r, x0, h = 0.05, 0.01, 0.045, 0.03
    p1 = np.array([[x0, 0.0, h]])
    p2 = np.array([[x0, 0.0, -h]])
    res = wrap_torus(p1, p2, r, Ro)
    d = np.hypot(x0 - Ro, h)
    phi = np.arctan2(h, x0 - Ro)
    expected = 2 * np.sqrt(d * d - r * r) + r * (2 * np.pi - 2 * phi - 2 * np.arccos(r / d))
    assert res.wrapped[0]
    assert _total(p1, p2, res)[0] == pytest.approx(expected, abs=1e-12)


def test_quadrants():
    assert parse_quadrant("all") == (0, 0) and parse_quadrant("Unassigned") == (0, 0)
    assert parse_quadrant("-y") == (1, -1) and parse_quadrant("+Z") == (2, 1)
    with pytest.raises(ValueError):
        parse_quadrant("q")


def test_path_without_wraps_and_inactive_points():
    pts = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 1]]], float).repeat(2, 0)
    active = np.array([[True, True, True, True], [True, False, True, True]])
    assert np.allclose(wrapped_path_length(pts, active, [], []), [3.0, 1 + np.sqrt(2)])


def _sphere(name="s", radius=0.02, translation=(0, 0, 0), quadrant="all"):
    return WrapObject(name, "WrapSphere", "ground", Transform(np.eye(3), np.array(translation, float)),
                      True, quadrant, dimensions_from_tags("WrapSphere", {"radius": radius}),
                      Source("test"))


def test_path_picks_the_segment_and_inserts_tangent_points():
    # Three points; the sphere sits under the second segment only.
    P = 3
    pts = np.array([[-0.1, 0.1, 0], [0.0, 0.01, 0], [0.1, 0.01, 0]])[None].repeat(P, 0)
    pts[:, 2, 0] = [0.1, 0.12, 0.14]
    sph = _sphere(translation=(0.05, 0.0, 0.0))
    frames = [(np.eye(3), np.array([0.05, 0.0, 0.0]))]
    res = compute_wrapped_path(pts, np.ones((P, 3), bool), [(sph, PathWrap("s", "hybrid", (-1, -1),
                                                                             Source("t")))], frames)
    local = wrap_sphere(pts[:, 1] - [0.05, 0, 0], pts[:, 2] - [0.05, 0, 0], 0.02)
    expect = np.linalg.norm(pts[:, 0] - pts[:, 1], axis=1) + _total(
        pts[:, 1] - [0.05, 0, 0], pts[:, 2] - [0.05, 0, 0], local)
    assert res.wrapped[:, 0].all()
    assert np.allclose(res.length, expect, atol=1e-15)
    # Restricting the range to the first segment: no wrap.
    only_first = PathWrap("s", "hybrid", (1, 2), Source("t"))
    assert np.allclose(wrapped_path_length(pts, np.ones((P, 3), bool), [(sph, only_first)], frames),
                       np.linalg.norm(np.diff(pts, axis=1), axis=2).sum(axis=1))


# -- against OpenSim on a synthetic model --------------------------------------------


def _opensim_lengths(m, state, mus, w, pts):
    """OpenSim's lengths of the synthetic muscle with its two points at
    ``pts`` (n, 2, 3), and the wrap surface's frame (R, t) in ground."""
    coords = m.getCoordinateSet()
    expected = np.empty(len(pts))
    for i in range(len(pts)):
        for b in range(2):
            for k in range(3):
                coords.get(f"j{b}_coord_{k + 3}").setValue(state, float(pts[i, b, k]), False)
        m.realizePosition(state)
        expected[i] = mus.getLength(state)
    X = w.getTransform()
    R = np.array([[X.R().asMat33().get(i, j) for j in range(3)] for i in range(3)])
    t = np.array([X.p().get(i) for i in range(3)])
    return expected, R, t


def _synthetic(osim, kind, dims, quadrant, method, extra_wrap):
    m = osim.Model()
    g = m.getGround()
    bodies = []
    for i in range(2):
        b = osim.Body(f"b{i}", 1.0, osim.Vec3(0), osim.Inertia(1e-3))
        m.addBody(b)
        m.addJoint(osim.FreeJoint(f"j{i}", g, b))
        bodies.append(b)
    w = getattr(osim, kind)()
    for key, value in dims.items():
        if key == "dimensions":
            w.set_dimensions(osim.Vec3(*value))
        else:
            getattr(w, f"set_{key}")(value)
    w.setName("surf")
    w.set_quadrant(quadrant)
    w.set_xyz_body_rotation(osim.Vec3(0.3, -0.5, 0.9))
    w.set_translation(osim.Vec3(0.01, -0.02, 0.005))
    g.addWrapObject(w)
    mus = osim.Thelen2003Muscle("mus", 100.0, 0.1, 0.1, 0.0)
    mus.addNewPathPoint("p0", bodies[0], osim.Vec3(0))
    mus.addNewPathPoint("p1", bodies[1], osim.Vec3(0))
    m.addForce(mus)
    gp = mus.updGeometryPath()
    gp.addPathWrap(w)
    if extra_wrap:  # a second, distant wrap: OpenSim then slides cylinder tangent points
        far = osim.WrapSphere()
        far.setName("far")
        far.set_radius(0.01)
        far.set_translation(osim.Vec3(10, 10, 10))
        g.addWrapObject(far)
        gp.addPathWrap(far)
    pws = gp.getWrapSet()
    for k in range(pws.getSize()):
        pws.get(k).set_method(method)
    state = m.initSystem()
    return m, state, mus, w


CASES = ([("WrapCylinder", {"radius": 0.02, "length": 0.1}, q, "hybrid", extra)
          for q in ("all", "x", "-y", "z") for extra in (False, True)]
         + [("WrapEllipsoid", {"dimensions": (0.03, 0.02, 0.045)}, q, m, False)
            for q in ("all", "-x", "y", "z") for m in ("hybrid", "midpoint", "axial")]
         + [("WrapSphere", {"radius": 0.025}, q, "hybrid", False) for q in ("all", "x", "-z")])


@pytest.mark.parametrize("kind,dims,quadrant,method,extra", CASES)
def test_surface_against_opensim(kind, dims, quadrant, method, extra):
    try:
        import opensim as osim
    except Exception as exc:  # pragma: no cover
        pytest.skip(f"opensim is not importable: {exc}")
    osim.Logger.setLevelString("error")
    m, state, mus, w = _synthetic(osim, kind, dims, quadrant, method, extra)
    n = 150
    rng = np.random.default_rng(11)
    pts = rng.uniform(-0.07, 0.07, (n, 2, 3))
    expected, R, t = _opensim_lengths(m, state, mus, w, pts)
    wo = WrapObject("surf", kind, "ground", Transform(R, t), True, quadrant,
                    dimensions_from_tags(kind, dims), Source("test"))
    wraps = [(wo, PathWrap("surf", method, (-1, -1), Source("test")))]
    frames = [(R, t)]
    if extra:
        far = _sphere("far", 0.01, (10, 10, 10))
        wraps.append((far, PathWrap("far", method, (-1, -1), Source("test"))))
        frames.append((np.eye(3), np.array([10.0, 10, 10])))
    res = compute_wrapped_path(pts, np.ones((n, 2), bool), wraps, frames)
    both_nan = np.isnan(res.length) & np.isnan(expected)   # OpenSim's own NaNs (ellipsoid)
    err = np.where(both_nan, 0.0, np.abs(res.length - expected))
    print(f"\n{kind} {quadrant} {method} extra={extra}: {res.wrapped[:, 0].sum()} of {n} wrap, "
          f"max |error| {np.nanmax(err):.3g} m, {both_nan.sum()} NaN in both")
    assert res.wrapped[:, 0].sum() > 10
    assert np.all(err <= 1e-6), err.max()


TORUS_CASES = [({"inner_radius": 0.01, "outer_radius": 0.05}, q, 0.08) for q in ("all", "x", "-y", "z")] \
    + [({"inner_radius": 0.02, "outer_radius": 0.04}, q, 0.2) for q in ("all", "-x")]


@pytest.mark.parametrize("dims,quadrant,extent", TORUS_CASES)
def test_torus_against_opensim(dims, quadrant, extent):
    """OpenSim finds the torus' circle point with its modified MINPACK lmdif
    at a loose tolerance; a converged root finder lands elsewhere on ~2-4% of
    poses (up to 0.38 m here). We run the same lmdif, so every pose agrees to
    rounding (max ~1e-14 m on 20000 poses)."""
    try:
        import opensim as osim
    except Exception as exc:  # pragma: no cover
        pytest.skip(f"opensim is not importable: {exc}")
    osim.Logger.setLevelString("error")
    m, state, mus, w = _synthetic(osim, "WrapTorus", dims, quadrant, "hybrid", False)
    n = 300
    rng = np.random.default_rng(5)
    pts = rng.uniform(-extent, extent, (n, 2, 3))
    expected, R, t = _opensim_lengths(m, state, mus, w, pts)
    wo = WrapObject("surf", "WrapTorus", "ground", Transform(R, t), True, quadrant,
                    dimensions_from_tags("WrapTorus", dims), Source("t"))
    res = compute_wrapped_path(pts, np.ones((n, 2), bool),
                               [(wo, PathWrap("surf", "hybrid", (-1, -1), Source("t")))], [(R, t)])
    err = np.abs(res.length - expected)
    print(f"\nWrapTorus {quadrant} {dims}: {res.wrapped[:, 0].sum()} of {n} wrap; "
          f"{(err <= 1e-6).sum()} within 1e-6 m, {(err <= 1e-12).sum()} within 1e-12 m, "
          f"max |error| {err.max():.3g} m")
    assert res.wrapped[:, 0].sum() > 30
    assert np.all(err <= 1e-10), err.max()


def test_torus_degenerate_segments():
    # p1 == p2 (NaN residual: lmdif keeps u = 0), a line along the torus axis
    # (NaN circle point), and a well-posed vertical line: no exception, and the
    # well-posed one wraps.
    p1 = np.array([[0.01, 0.02, 0.03], [0.0, 0.0, 0.05], [0.045, 0.0, 0.03]])
    p2 = np.array([[0.01, 0.02, 0.03], [0.0, 0.0, -0.05], [0.045, 0.0, -0.03]])
    res = wrap_torus(p1, p2, 0.01, 0.05)
    assert res.wrapped[2] and np.isfinite(res.length[2])
    assert np.isnan(res.length[:2]).all()


def test_lmdif1_matches_a_plain_root():
    from muscleopt.paths.wrapping.lmdif import lmdif1
    target = np.array([0.3, -2.0, 5.0])
    x, info, nfev = lmdif1(lambda x, i: x - target[i], 3, 1e-10, 1e-10, 0.0, 500, 0.2)
    assert np.allclose(x, target, atol=1e-8) and (info > 0).all() and (nfev < 500).all()
    x, info, nfev = lmdif1(lambda x, i: np.full(len(i), np.nan), 2, 1e-4, 1e-4, 0.0, 500, 0.2, 1.5)
    assert (x == 1.5).all() and (info == 5).all()
