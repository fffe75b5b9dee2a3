"""The compiled ellipsoid wrap (paths/wrapping/_ellipsoid_kernel.py) gives the
numpy code's results bit for bit, segment by segment; and the numpy code's
result for a segment does not depend on the other segments of the call.
(Both are compared with OpenSim in tests/test_wrapping_opensim.py, under
MUSCLEOPT_WRAP_KERNELS=numpy and =compiled.)"""
from __future__ import annotations

import numpy as np
import pytest

from muscleopt.paths.wrapping import _compiled, ellipsoid
from muscleopt.paths.wrapping._common import INSIDE_RADIUS, MANDATORY_WRAP, NO_WRAP, parse_quadrant

FIELDS = ("status", "r1", "r2", "length", "has_path")
ARNOLD = (0.0218, 0.2, 0.0215)   # elongated, like the Arnold 2010 (test2) femur ellipsoids


def differing(a, b) -> list[str]:
    """The fields of two WrapResults that differ in any bit (NaN equal to NaN)."""
    out = [f for f in FIELDS if not np.array_equal(getattr(a, f), getattr(b, f),
                                                   equal_nan=f in ("r1", "r2", "length"))]
    return out + [f for f in ("r1", "r2", "length")
                  if not np.array_equal(np.signbit(getattr(a, f)), np.signbit(getattr(b, f)))]


def ellipsoid_segments(dims, seed: int, count: int = 1500):
    """Segments through and around an ellipsoid, with degenerate rows: end
    points on coordinate planes (0 and -0), inside, on the surface, in line
    with the centre, equal ends."""
    rng = np.random.default_rng(seed)
    a = np.asarray(dims)
    centre = rng.uniform(-0.7, 0.7, (count, 3)) * a
    d = rng.normal(size=(count, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    reach = rng.uniform(1.5, 4.0, (count, 1)) * a.max()
    p1, p2 = centre - reach * d, centre + rng.uniform(0.5, 1.5, (count, 1)) * reach * d
    p1[:100, 0] = 0.0
    p2[100:200, 1] = -0.0
    p1[200:250, 2] = 0.0
    p2[200:250, 2] = 0.0                                  # the segment in a coordinate plane
    p1[250:300] = centre[250:300] * 0.1                   # inside
    p1[300:350] = a * [1.0, 0.0, 0.0]                     # on the surface
    p2[350:400] = -3.0 * p1[350:400]                      # in line with the centre
    p2[400:420] = p1[400:420]
    return p1, p2


def both(monkeypatch, *call):
    monkeypatch.setenv(_compiled.POLICY_VARIABLE, "numpy")
    theirs = ellipsoid.wrap_ellipsoid(*call)
    monkeypatch.setenv(_compiled.POLICY_VARIABLE, "compiled")
    ours = ellipsoid.wrap_ellipsoid(*call)
    return theirs, ours


@pytest.mark.parametrize("method", ["hybrid", "midpoint", "axial"])
@pytest.mark.parametrize("quadrant", ["all", "x", "-y", "z", "-z"])
def test_the_compiled_ellipsoid_is_the_numpy_ellipsoid_bit_for_bit(monkeypatch, method, quadrant):
    pytest.importorskip("numba", reason="numba is not installed: only the numpy path runs")
    wrapped = 0
    for seed, dims in ((1, ARNOLD), (2, (0.04, 0.025, 0.06)), (3, (0.03, 0.03, 0.03))):
        p1, p2 = ellipsoid_segments(dims, seed)
        theirs, ours = both(monkeypatch, p1, p2, dims, quadrant, method)
        assert differing(theirs, ours) == [], (dims, seed)
        wrapped += int(ours.wrapped.sum())
    assert wrapped > 1500
    assert set(np.unique(theirs.status)) == {NO_WRAP, INSIDE_RADIUS, MANDATORY_WRAP}


def test_wrap_segment_is_the_per_segment_contract(monkeypatch):
    """_ellipsoid_kernel.wrap_segment(p1, p2, dims, axis, sign, method,
    single_wrap) -> (status, r1, r2, length, has_path), tuples in the
    ellipsoid frame: what a compiled path engine calls."""
    pytest.importorskip("numba", reason="numba is not installed: only the numpy path runs")
    from muscleopt.paths.wrapping import _ellipsoid_kernel as kernel

    p1, p2 = ellipsoid_segments(ARNOLD, 4, 300)
    theirs, _ = both(monkeypatch, p1, p2, ARNOLD, "-x", "hybrid")
    axis, sign = parse_quadrant("-x")
    dims = np.asarray(ARNOLD)
    for i in range(0, 300, 7):
        status, r1, r2, length, has_path = kernel.wrap_segment(
            tuple(p1[i]), tuple(p2[i]), dims, axis, sign, kernel.HYBRID, True)
        assert status == theirs.status[i] and has_path == theirs.has_path[i]
        if has_path:
            assert np.array_equal(r1, theirs.r1[i], equal_nan=True)
            assert np.array_equal(r2, theirs.r2[i], equal_nan=True)
            assert np.array_equal(length, theirs.length[i], equal_nan=True)
        else:
            assert np.isnan(r1).all() and np.isnan(r2).all() and length == 0.0


@pytest.mark.parametrize("method", ["hybrid", "midpoint"])
def test_a_segments_numpy_result_does_not_depend_on_the_others_of_the_call(monkeypatch, method):
    """The surface polyline's pieces are summed in order, row by row (as
    OpenSim does), not over the call's longest row: one call of many rows
    gives each row what a call of that row alone gives."""
    monkeypatch.setenv(_compiled.POLICY_VARIABLE, "numpy")
    p1, p2 = ellipsoid_segments(ARNOLD, 5, 400)
    together = ellipsoid.wrap_ellipsoid(p1, p2, ARNOLD, "all", method)
    lengths = together.length[together.has_path]
    assert lengths.max() > 3 * lengths.min()       # rows of different numbers of pieces
    for i in np.flatnonzero(together.has_path)[::9]:
        alone = ellipsoid.wrap_ellipsoid(p1[i:i + 1], p2[i:i + 1], ARNOLD, "all", method)
        assert alone.length[0] == together.length[i]
        assert np.array_equal(alone.r1[0], together.r1[i])


def test_the_ellipsoid_kernel_is_used_as_the_policy_says(monkeypatch):
    pytest.importorskip("numba", reason="numba is not installed: only the numpy path runs")
    monkeypatch.setenv(_compiled.POLICY_VARIABLE, "numpy")
    assert _compiled.kernel_module("_ellipsoid_kernel") is None
    monkeypatch.setenv(_compiled.POLICY_VARIABLE, "compiled")
    assert _compiled.kernel_module("_ellipsoid_kernel") is not None
