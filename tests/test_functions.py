"""Vectorized OpenSim functions equal OpenSim's calcValue."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import opensim_or_skip
from muscleopt.model import functions as fn

X = np.array([-2.0944, -1.5708, -1.0472, -0.5236, 0.0, 0.1745, 0.7, 1.2, 2.0944])
Y = np.array([0.0155, 0.0275, 0.0366, 0.0422, 0.0618, 0.0733, 0.05, 0.06, 0.0573])


def _points(function, x, y):
    for xi, yi in zip(x, y):
        function.addPoint(float(xi), float(yi))
    return function


def _calc(function, xs, opensim):
    return np.array([function.calcValue(opensim.Vector(1, float(x))) for x in xs])


@pytest.mark.parametrize("points", [2, 3, 4, 9])
def test_simm_spline_equals_opensim(points):
    opensim = opensim_or_skip()
    x, y = X[:points] if points < 9 else X, Y[:points] if points < 9 else Y
    theirs = _points(opensim.SimmSpline(), x, y)
    ours = fn.SimmSpline.fit(x, y)
    xs = np.concatenate([np.linspace(x[0] - 1, x[-1] + 1, 201), x])
    np.testing.assert_allclose(ours(xs), _calc(theirs, xs, opensim), rtol=0, atol=1e-12)


def test_piecewise_linear_equals_opensim():
    opensim = opensim_or_skip()
    theirs = _points(opensim.PiecewiseLinearFunction(), X, Y)
    ours = fn.PiecewiseLinearFunction.fit(X, Y)
    xs = np.linspace(-3, 3, 301)
    np.testing.assert_allclose(ours(xs), _calc(theirs, xs, opensim), atol=1e-12)


def test_piecewise_constant_equals_opensim_between_knots():
    opensim = opensim_or_skip()
    theirs = _points(opensim.PiecewiseConstantFunction(), X, Y)
    ours = fn.PiecewiseConstantFunction(X, Y)
    xs = np.linspace(-3, 3, 301)
    xs = xs[np.min(np.abs(xs[:, None] - X[None, :]), axis=1) > 1e-6]  # knots are ties
    np.testing.assert_allclose(ours(xs), _calc(theirs, xs, opensim), atol=1e-12)


def test_linear_polynomial_multiplier_constant():
    opensim = opensim_or_skip()
    xs = np.linspace(-2, 2, 41)
    np.testing.assert_allclose(fn.LinearFunction(2.5, -0.3)(xs),
                               _calc(opensim.LinearFunction(2.5, -0.3), xs, opensim))
    coefficients = [0.5, -1.0, 2.0, 0.25]
    vector = opensim.Vector(len(coefficients), 0.0)
    for i, c in enumerate(coefficients):
        vector.set(i, c)
    np.testing.assert_allclose(fn.PolynomialFunction(tuple(coefficients))(xs),
                               _calc(opensim.PolynomialFunction(vector), xs, opensim))
    inner = fn.SimmSpline.fit(X, Y)
    # OpenSim's MultiplierFunction is calcValue * scale; building one from Python
    # double-frees its function at exit (opensim 4.6 bindings), so compare with that.
    spline = _points(opensim.SimmSpline(), X, Y)
    np.testing.assert_allclose(fn.MultiplierFunction(inner, 1.07)(xs),
                               1.07 * _calc(spline, xs, opensim), atol=1e-12)
    assert fn.Constant(0.3)(xs).shape == xs.shape and np.all(fn.Constant(0.3)(xs) == 0.3)


def test_natural_cubic_spline_has_zero_end_curvature():
    spline = fn.NaturalCubicSpline.fit(X, Y)
    np.testing.assert_allclose(spline(X), Y, atol=1e-15)
    h = 1e-4
    for end in (X[0], X[-1]):
        inside = end + (h if end == X[0] else -h)
        curvature = (spline(inside + h) - 2 * spline(inside) + spline(inside - h)) / h**2
        assert abs(curvature) < 1e-2


@pytest.mark.parametrize("half_order", [1, 2, 3])
def test_gcv_spline_without_smoothing_equals_opensim(half_order):
    opensim = opensim_or_skip()
    theirs = opensim.GCVSpline()
    theirs.setDegree(2 * half_order - 1)
    _points(theirs, X, Y)
    ours = fn.GCVSpline.fit(X, Y, half_order)
    xs = np.concatenate([np.linspace(X[0] - 1, X[-1] + 1, 201), X])
    np.testing.assert_allclose(ours(xs), _calc(theirs, xs, opensim), rtol=0, atol=1e-9)
    np.testing.assert_allclose(ours(X), Y, atol=1e-12)


def test_gcv_spline_is_read_from_osim_xml(tmp_path):
    from muscleopt.io.formats.osim import OsimReader
    from lxml import etree
    node = etree.fromstring("<GCVSpline name='f'><half_order>3</half_order>"
                            f"<x>{' '.join(map(str, X))}</x><y>{' '.join(map(str, Y))}</y>"
                            "</GCVSpline>")
    function = OsimReader("inline.osim").function(node)
    np.testing.assert_allclose(function(X), Y, atol=1e-12)
