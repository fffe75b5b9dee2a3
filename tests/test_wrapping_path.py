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
