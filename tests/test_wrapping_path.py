"""The wrapped-path bookkeeping (paths/wrapping/path.py): a surface whose rows
are independent gets all segments of a pass in one call, and that must give
the very numbers of OpenSim's segment-by-segment search (which stops at a
pose's first MANDATORY_WRAP segment). Units: metres."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from muscleopt.model.description import PathWrap, Source, Transform, WrapObject
from muscleopt.paths.wrapping import compute_wrapped_path, surfaces
from muscleopt.paths.wrapping._common import MANDATORY_WRAP, WRAPPED
from muscleopt.paths.wrapping.surfaces import WRAP_SURFACE_REGISTRY, dimensions_from_tags

_RESULT_FIELDS = ("status", "r1", "r2", "length", "has_path")


def _wrap_object(name, kind, sizes, quadrant, translation=(0.0, 0.0, 0.0)):
    return WrapObject(name, kind, "ground", Transform(np.eye(3), np.array(translation, float)),
                      True, quadrant, dimensions_from_tags(kind, sizes), Source("test"))


def _path_wrap(name, path_range=(-1, -1)):
    return PathWrap(name, "hybrid", path_range, Source("test"))


def _zigzag(P, K, rng):
    """K points (P, K, 3) alternating either side of the z axis, so that
    several segments of a pose can cross a surface at the origin."""
    side = np.where(np.arange(K) % 2, 1.0, -1.0)
    points = rng.uniform(-0.03, 0.03, (P, K, 3))
    points[..., 0] += side * 0.06
    points[..., 2] = np.linspace(-0.04, 0.04, K) + rng.uniform(-0.01, 0.01, (P, K))
    return points


def _sequential(monkeypatch):
    """Every surface called segment by segment, as OpenSim does."""
    for entry in WRAP_SURFACE_REGISTRY:
        monkeypatch.setitem(surfaces._BY_TYPE, entry.type,
                            dataclasses.replace(entry, independent_rows=False))


CASES = {
    "cylinder": [(_wrap_object("cyl", "WrapCylinder", {"radius": 0.02, "length": 0.2}, "all"),
                  _path_wrap("cyl"))],
    "cylinder +x, range": [(_wrap_object("cyl", "WrapCylinder", {"radius": 0.02, "length": 0.2},
                                         "+x"), _path_wrap("cyl", (2, 5)))],
    "sphere -y": [(_wrap_object("sph", "WrapSphere", {"radius": 0.025}, "-y"), _path_wrap("sph"))],
    # Two and three wraps: passes, the swap of the first two, stale ground locations.
    "cylinder and sphere": [
        (_wrap_object("cyl", "WrapCylinder", {"radius": 0.015, "length": 0.2}, "-x"),
         _path_wrap("cyl")),
        (_wrap_object("sph", "WrapSphere", {"radius": 0.02}, "all", (0.0, 0.01, 0.02)),
         _path_wrap("sph"))],
    # The second surface often holds an end point (INSIDE_RADIUS): the first two swap.
    "swap": [
        (_wrap_object("cyl", "WrapCylinder", {"radius": 0.012, "length": 0.2}, "+x"),
         _path_wrap("cyl")),
        (_wrap_object("sph", "WrapSphere", {"radius": 0.05}, "all", (0.03, 0.0, 0.0)),
         _path_wrap("sph"))],
    "ellipsoid between cylinders": [
        (_wrap_object("cyl", "WrapCylinder", {"radius": 0.015, "length": 0.2}, "all"),
         _path_wrap("cyl")),
        (_wrap_object("ell", "WrapEllipsoid", {"dimensions": (0.02, 0.03, 0.025)}, "x",
                      (0.0, -0.01, 0.0)), _path_wrap("ell")),
        (_wrap_object("cyl2", "WrapCylinder", {"radius": 0.01, "length": 0.2}, "+y",
                      (0.01, 0.0, 0.0)), _path_wrap("cyl2", (1, 4)))],
}


@pytest.mark.parametrize("case", CASES)
def test_one_call_per_pass_gives_the_segment_by_segment_numbers(case, monkeypatch):
    rng = np.random.default_rng(2016)
    P, K = 400, 6
    points = _zigzag(P, K, rng)
    active = rng.uniform(size=(P, K)) > 0.15
    wraps = CASES[case]
    frames = [(np.eye(3), w.placement.translation) for w, _ in wraps]
    batched = compute_wrapped_path(points, active, wraps, frames)
    _sequential(monkeypatch)
    one_by_one = compute_wrapped_path(points, active, wraps, frames)
    for field in dataclasses.fields(batched):
        assert np.array_equal(getattr(batched, field.name), getattr(one_by_one, field.name),
                              equal_nan=True), field.name
    # The case is not trivial: many poses wrap.
    assert batched.wrapped.any(axis=1).mean() > 0.3


def test_the_zigzag_has_poses_with_several_wrapping_segments():
    """The condition the test above relies on: poses whose later segments
    would wrap too, after a first MANDATORY_WRAP (which OpenSim never tries)."""
    from muscleopt.paths.wrapping.cylinder import wrap_cylinder

    points = _zigzag(400, 6, np.random.default_rng(2016))
    status = np.stack([wrap_cylinder(points[:, j], points[:, j + 1], 0.02, 0.2).status
                       for j in range(5)], axis=1)
    assert ((status == MANDATORY_WRAP).sum(axis=1) >= 2).sum() > 20
    status = np.stack([wrap_cylinder(points[:, j], points[:, j + 1], 0.02, 0.2, "+x").status
                       for j in range(5)], axis=1)
    assert ((status == WRAPPED).sum(axis=1) >= 2).sum() > 10


@pytest.mark.parametrize("entry", [e for e in WRAP_SURFACE_REGISTRY if e.independent_rows],
                         ids=lambda e: e.type)
@pytest.mark.parametrize("quadrant", ["all", "-x", "+z"])
@pytest.mark.parametrize("single_wrap", [True, False])
def test_surfaces_marked_independent_give_each_row_the_same_alone(entry, quadrant, single_wrap):
    rng = np.random.default_rng(7)
    p1, p2 = rng.uniform(-0.08, 0.08, (2, 300, 3))
    sizes = {"WrapCylinder": {"radius": 0.02, "length": 0.1}, "WrapSphere": {"radius": 0.03}}
    dims = entry.dimensions_from_tags(sizes[entry.type])
    together = entry.wrap(p1, p2, dims, quadrant, "hybrid", single_wrap)
    assert together.has_path.sum() > 30
    subset = rng.permutation(300)[:40]
    parts = [entry.wrap(p1[i:i + 1], p2[i:i + 1], dims, quadrant, "hybrid", single_wrap)
             for i in subset[:20]]
    parts.append(entry.wrap(p1[subset], p2[subset], dims, quadrant, "hybrid", single_wrap))
    rows = [subset[i:i + 1] for i in range(20)] + [subset]
    for part, index in zip(parts, rows):
        for field in _RESULT_FIELDS:
            assert np.array_equal(getattr(part, field), getattr(together, field)[index],
                                  equal_nan=True), field


def test_a_single_wrap_reports_the_final_points_as_ground_locations():
    """With one wrap there is one pass: OpenSim locates every wrap point once,
    at its final place, so the ground locations are the positions."""
    rng = np.random.default_rng(3)
    points = _zigzag(200, 5, rng)
    wraps = CASES["cylinder"]
    frames = [(np.eye(3), np.zeros(3))]
    path = compute_wrapped_path(points, np.ones((200, 5), bool), wraps, frames)
    assert path.wrapped.any()
    assert np.array_equal(path.ground_positions, path.positions, equal_nan=True)
    fresh = compute_wrapped_path(points, np.ones((200, 5), bool), wraps, frames,
                                 opensim_cache=False)
    assert np.array_equal(fresh.length, path.length)


# -- against a pose-by-pose restatement of GeometryPath::applyWrapObjects -------------


def _opensim_path_length(points, active, wraps, translations):
    """One pose, in plain Python, as GeometryPath.cpp 4.6: computePath,
    applyWrapObjects (passes, the swap of the first two wraps) and
    calcLengthAfterPathComputation, with getLocationInGround's stale wrap
    points (located once, at first use). Identity frame rotations."""
    K, W = len(points), len(wraps)
    path = [("point", k) for k in range(K) if active[k]]
    place, ground, on_surface = {}, {}, {}

    def ground_location(element):
        if element[0] == "point":
            return points[element[1]]
        return ground.setdefault(element, place[element].copy()) if W > 1 else place[element]

    def same_surface(e1, e2):
        return (e1[0] == e2[0] == "wrap"
                and wraps[e1[1]][0].name == wraps[e2[1]][0].name)

    def length():
        total = 0.0
        for e1, e2 in zip(path[:-1], path[1:]):
            if same_surface(e1, e2):
                total += on_surface[e2[1]]
            else:
                total += np.linalg.norm(ground_location(e1) - ground_location(e2))
        return total

    order = list(range(W))
    previous = np.inf
    for pass_number in range(1 if W < 2 else 8):
        results = [0] * W
        for position in range(W):
            w = order[position]
            wrap_object, path_wrap = wraps[w]
            path = [e for e in path if e[:2] != ("wrap", w)]
            lo = path_wrap.range[0] - 1 if path_wrap.range[0] >= 1 else 0
            hi = min(path_wrap.range[1] - 1 if path_wrap.range[1] >= 1 else K - 1, K - 1)
            inside = [k for k in range(lo, hi + 1) if active[k]]
            if not inside:
                return length()
            start = path.index(("point", inside[0]))
            end = path.index(("point", inside[-1]))
            best, least = None, np.inf
            surface = surfaces.wrap_surface(wrap_object.type)
            for j in range(start, end):
                e1, e2 = path[j], path[j + 1]
                if same_surface(e1, e2):
                    continue
                a = (points[e1[1]] if e1[0] == "point" else place[e1]) - translations[w]
                b = (points[e2[1]] if e2[0] == "point" else place[e2]) - translations[w]
                res = surface.wrap(a[None], b[None], wrap_object.dimensions,
                                   wrap_object.quadrant, path_wrap.method, W == 1)
                results[position] = res.status[0]
                r1, r2 = res.r1[0] + translations[w], res.r2[0] + translations[w]
                if res.status[0] == MANDATORY_WRAP:
                    best = (j, res, r1, r2)
                    break
                if res.status[0] == WRAPPED:
                    ga, gb = ground_location(e1), ground_location(e2)
                    change = (np.linalg.norm(ga - r1) + res.length[0] + np.linalg.norm(gb - r2)
                              - np.linalg.norm(ga - gb))
                    if change < least:
                        best, least = (j, res, r1, r2), change
            if best is not None and best[1].has_path[0]:
                j, res, r1, r2 = best
                path[j + 1:j + 1] = [("wrap", w, 0), ("wrap", w, 1)]
                place[("wrap", w, 0)], place[("wrap", w, 1)] = r1, r2
                on_surface[w] = res.length[0]
        current = length()
        if abs(current - previous) < 0.0005:
            break
        previous = current
        if pass_number == 0 and W > 1 and results[0] == 0 and results[1] == 1:
            order[0], order[1] = 1, 0
            path = [e for e in path if e[:2] != ("wrap", 0)]
    return length()


@pytest.mark.parametrize("case", CASES)
def test_lengths_are_those_of_opensims_pose_by_pose_search(case):
    rng = np.random.default_rng(1991)
    P, K = 120, 6
    points = _zigzag(P, K, rng)
    active = rng.uniform(size=(P, K)) > 0.15
    wraps = CASES[case]
    translations = [w.placement.translation for w, _ in wraps]
    frames = [(np.eye(3), t) for t in translations]
    lengths = compute_wrapped_path(points, active, wraps, frames).length
    expected = [_opensim_path_length(points[p], active[p], wraps, translations) for p in range(P)]
    # Only the rounding of the sums differs (and the ellipsoid's polyline
    # grouping): any different choice of segment is millimetres.
    assert np.allclose(lengths, expected, rtol=0, atol=1e-13)


def test_compact_moves_the_kept_entries_to_the_front_in_order():
    from muscleopt.paths.wrapping.path import _compact

    seq = np.array([[0, 1, 2, 3, -1], [4, 0, 3, 1, 2], [-1, -1, -1, -1, -1]])
    keep = np.array([[True, False, True, True, True], [False, True, True, False, True],
                     [True, True, True, True, True]])
    assert _compact(seq, keep).tolist() == [[0, 2, 3, -1, -1], [0, 3, 2, -1, -1],
                                            [-1, -1, -1, -1, -1]]
