"""The numpy natural splines (muscleopt.model.splines) equal scipy's
make_interp_spline with natural end conditions — the splines the motion and
external-load paths used before — by every solver path, and the natural
cubic equals OpenSim's NaturalCubicSpline. scipy is only the ground truth
here (the run-time paths import none of scipy.interpolate)."""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.interpolate import CubicSpline, make_interp_spline

from conftest import opensim_or_skip
from muscleopt.model import functions as fn
from muscleopt.model import splines
from muscleopt.model.splines import natural_spline

# The collocation solvers (cubics too), and the cubics' moment equations.
DENSE, BANDED, LAPACK, MOMENTS = "dense", "banded", "lapack", "moments"


def scipy_spline(x, y, degree):
    if degree == 3:
        return make_interp_spline(x, y, k=3, bc_type="natural", axis=0)
    zero = np.zeros(y.shape[1:])
    natural = [(3, zero), (4, zero)]
    return make_interp_spline(x, y, k=5, bc_type=(natural, natural), axis=0)


def random_data(count, columns=3, seed=0):
    """Knots at random, non-uniform steps (a factor 5 between them)."""
    rng = np.random.default_rng(seed + count)
    x = 0.3 + np.cumsum(rng.uniform(0.002, 0.01, count))
    y = np.cumsum(rng.normal(size=(count, columns)), axis=0)
    return x, y


def evaluation_points(x):
    """The knots, the middle of every interval and beyond both ends."""
    step = x[-1] - x[0]
    return np.concatenate([x, 0.5 * (x[1:] + x[:-1]), [x[0] - 0.01 * step, x[-1] + 0.01 * step]])


def scipy_values(theirs, points, nu):
    """scipy's spline between its end knots; beyond them, the Taylor
    polynomial of degree m - 1 of scipy's spline at the nearer end (what
    SimTK's splines do there: a line for the cubic, a parabola for the
    quintic)."""
    values = theirs(points, nu)
    t, degree = theirs.t, theirs.k
    for end, beyond in ((t[0], points < t[0]), (t[-1], points > t[-1])):
        distance = (points[beyond] - end).reshape((-1,) + (1,) * (values.ndim - 1))
        values[beyond] = sum(theirs(end, order) * distance ** power / math.factorial(power)
                             for power, order in enumerate(range(nu, (degree + 1) // 2)))
    return values


def assert_equal_to_scipy(ours, theirs, points, rtol):
    for nu in range(4):
        expected = scipy_values(theirs, points, nu)
        scale = np.abs(expected).max(axis=0)
        error = np.abs(ours(points, nu) - expected).max(axis=0) / scale
        assert error.max() < rtol, (nu, error.max())


@pytest.mark.parametrize("count", [6, 50, 700])
@pytest.mark.parametrize("degree, path", [
    (3, DENSE), (3, BANDED), (3, LAPACK), (3, MOMENTS), (5, DENSE), (5, BANDED), (5, LAPACK),
], ids=["3-dense", "3-banded", "3-lapack", "3-moments", "5-dense", "5-banded", "5-lapack"])
def test_natural_spline_equals_scipy_by_every_solver(degree, path, count):
    x, y = random_data(count)
    ours, theirs = natural_spline(x, y, degree, solver=path), scipy_spline(x, y, degree)
    np.testing.assert_array_equal(ours.knots, theirs.t)
    np.testing.assert_allclose(ours.coefficients, theirs.c, rtol=0,
                               atol=1e-11 * np.abs(theirs.c).max())
    assert_equal_to_scipy(ours, theirs, evaluation_points(x), 1e-11)
    np.testing.assert_allclose(ours(x), y, rtol=0, atol=1e-12 * np.abs(y).max())


@pytest.mark.parametrize("degree", [3, 5])
def test_the_default_paths_by_size_equal_scipy(degree):
    """Each size goes where the limits say; a Storage resampled near its
    MAX_RESAMPLE_SIZE goes to LAPACK (25,000 rows here)."""
    for count in (6, splines.DENSE_SOLVE_LIMIT + 100, splines.BANDED_SOLVE_LIMIT + 5000):
        x, y = random_data(count, columns=2)
        assert_equal_to_scipy(natural_spline(x, y, degree), scipy_spline(x, y, degree),
                              evaluation_points(x), 1e-11)


@pytest.mark.parametrize("spread", [1e-2, 1e-4])
def test_cubic_moments_on_very_uneven_steps(spread):
    """Steps a factor 100 (10,000) apart in random order: the fixed point
    and the doubling sweeps agree with scipy as closely as the collocation
    solves do (6e-13 and 2e-13 relative at 10,000)."""
    rng = np.random.default_rng(5)
    x = np.cumsum(rng.choice([spread, 1.0], size=3000) * rng.uniform(0.5, 1.0, 3000))
    y = np.cumsum(rng.normal(size=(3000, 2)), axis=0)
    assert_equal_to_scipy(natural_spline(x, y, 3), scipy_spline(x, y, 3), evaluation_points(x),
                          1e-11)


@pytest.mark.parametrize("degree", [3, 5])
def test_natural_end_conditions_hold(degree):
    """f'' = 0 (cubic), f''' = f'''' = 0 (quintic) at both ends, and not
    inside (the conditions are where they belong)."""
    x, y = random_data(300, columns=4)
    spline = natural_spline(x, y, degree)
    orders = (2,) if degree == 3 else (3, 4)
    for nu in orders:
        inside = np.abs(spline(x[1:-1], nu)).max(axis=0)
        ends = np.abs(spline(x[[0, -1]], nu)).max(axis=0)
        assert np.all(ends < 1e-9 * inside), (nu, ends / inside)
    assert np.all(spline(x, degree + 1) == 0.0)


def test_uniform_steps_and_value_shapes():
    """Uniform time steps (a motion file's), a single column as a 1-D array,
    values of any trailing shape, and a scalar argument."""
    x = np.linspace(0.0, 2.5, 301)
    y = np.sin(3.0 * x)[:, None, None] * np.arange(1.0, 7.0).reshape(1, 2, 3)
    ours = natural_spline(x, y, 5)
    theirs = scipy_spline(x, y, 5)
    points = evaluation_points(x)[:-2]
    assert ours(points, 1).shape == (points.size, 2, 3)
    np.testing.assert_allclose(ours(points), theirs(points), rtol=0, atol=1e-13)
    for nu in (1, 2):
        # Rounding of the coefficients (1e-15 here) grows by ~(degree / step)
        # with each derivative, in scipy's spline as in ours.
        bound = 1e-14 * np.abs(y).max() * (5 / (x[1] - x[0])) ** nu
        np.testing.assert_allclose(ours(points, nu), theirs(points, nu), rtol=0, atol=bound)
    column = natural_spline(x, y[:, 1, 2], 3)
    assert column(points).shape == points.shape and column(0.7).shape == ()
    np.testing.assert_allclose(column(0.7, 1), scipy_spline(x, y[:, 1, 2], 3)(0.7, 1),
                               rtol=1e-12)


@pytest.mark.parametrize("degree", [3, 5])
def test_natural_spline_equals_opensim_gcv_spline(degree):
    """OpenSim's GCVSpline without smoothing (what GCVSplineSet fits through
    motions and loads), between the knots and beyond both ends."""
    opensim = opensim_or_skip()
    x, y = random_data(40, columns=1, seed=7)
    theirs = opensim.GCVSpline()
    theirs.setDegree(degree)
    for xi, yi in zip(x, y[:, 0]):
        theirs.addPoint(float(xi), float(yi))
    points = evaluation_points(x)
    expected = np.array([theirs.calcValue(opensim.Vector(1, float(p))) for p in points])
    ours = natural_spline(x, y[:, 0], degree)
    np.testing.assert_allclose(ours(points), expected, rtol=0, atol=1e-9 * np.abs(y).max())


@pytest.mark.parametrize("solve", [splines._banded_solve, splines._lapack_banded_solve],
                         ids=["banded", "lapack"])
@pytest.mark.parametrize("half_width", [1, 2])
def test_banded_solvers_exchange_rows(solve, half_width):
    """Both banded solvers on systems that need row exchanges (zeros on
    the diagonal; the splines' own systems rarely do), as LAPACK's dense
    solve; and a row outside the band is refused."""
    rng = np.random.default_rng(half_width)
    size, count = 60, 2 * half_width + 1
    matrix = np.zeros((size, size))
    for offset in range(-half_width, half_width + 1):
        matrix += np.diag(rng.normal(size=size - abs(offset)), offset)
    matrix[np.arange(0, size, 3), np.arange(0, size, 3)] = 0.0
    first = np.clip(np.arange(size) - half_width, 0, None)
    values = np.zeros((size, count))
    for row in range(size):
        part = matrix[row, first[row]:first[row] + count]
        values[row, :part.size] = part
    rhs = rng.normal(size=(size, 4))
    expected = np.linalg.solve(matrix, rhs)
    np.testing.assert_allclose(solve(first, values, half_width, rhs), expected,
                               rtol=0, atol=1e-10 * np.abs(expected).max())
    first[3] += 1  # its last value now lies half_width + 1 right of the diagonal
    values[3, -1] = 1.0
    with pytest.raises(ValueError, match="outside the band"):
        solve(first, values, half_width, rhs)


def test_few_points():
    """The fewest points that make each spline unique: m for degree 2m - 1
    (a line through 2 for the cubic, a parabola through 3 for the quintic)."""
    x = np.array([0.0, 0.4, 1.0])
    line = natural_spline(x[[0, 2]], np.array([1.0, 3.0]), 3)
    np.testing.assert_allclose(line(np.array([-1.0, 0.25, 2.0])), [-1.0, 1.5, 5.0], atol=1e-14)
    parabola = natural_spline(x, 2.0 * x**2 - x + 0.5, 5)
    points = np.array([-0.5, 0.2, 0.7, 1.5])
    np.testing.assert_allclose(parabola(points), 2.0 * points**2 - points + 0.5, atol=1e-12)
    np.testing.assert_allclose(parabola(points, 2), 4.0, atol=1e-10)


@pytest.mark.parametrize("x, y, degree, words", [
    ([0.0, 1.0, 1.0, 2.0], [0.0, 1.0, 2.0, 3.0], 3, "strictly increasing"),
    ([0.0, 2.0, 1.0, 3.0], [0.0, 1.0, 2.0, 3.0], 3, "strictly increasing"),
    ([0.0, 1.0, 2.0], [0.0, 1.0, 2.0], 4, "odd degree"),
    ([0.0, 1.0], [0.0, 1.0], 5, "at least 3 points"),
    ([0.0], [1.0], 3, "n >= 2"),
    ([0.0, 1.0, 2.0], [0.0, 1.0], 3, "y (n, ...)"),
])
def test_bad_input_is_refused(x, y, degree, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)")
                       .replace(".", r"\.")):
        natural_spline(np.array(x), np.array(y), degree)


def test_natural_cubic_spline_function_equals_scipy():
    """model.functions.NaturalCubicSpline (OpenSim's NaturalCubicSpline, not
    in its Python bindings) as the scipy CubicSpline it was built from
    before, continued linearly with the end slopes."""
    x = np.array([-2.0944, -1.5708, -1.0472, -0.5236, 0.0, 0.1745, 0.7, 1.2, 2.0944])
    y = np.array([0.0155, 0.0275, 0.0366, 0.0422, 0.0618, 0.0733, 0.05, 0.06, 0.0573])
    ours = fn.NaturalCubicSpline.fit(x, y)
    points = np.concatenate([np.linspace(x[0] - 1, x[-1] + 1, 201), x])
    theirs = CubicSpline(x, y, bc_type="natural")
    slopes = theirs(x[[0, -1]], 1)
    expected = np.where(points < x[0], y[0] + slopes[0] * (points - x[0]),
                        np.where(points > x[-1], y[-1] + slopes[1] * (points - x[-1]),
                                 theirs(points)))
    np.testing.assert_allclose(ours(points), expected, rtol=0, atol=1e-15)
    for nu in (1, 2):
        step = 1e-6
        inside = np.linspace(x[0] + step, x[-1] - step, 97)
        derivative = (ours(inside + step) - ours(inside - step)) / (2 * step)
        if nu == 2:
            derivative = (ours(inside + step) - 2 * ours(inside) + ours(inside - step)) / step**2
        np.testing.assert_allclose(derivative, theirs(inside, nu), rtol=0,
                                   atol=1e-8 if nu == 1 else 2e-3)


def test_the_motion_and_load_paths_import_no_scipy():
    """Trajectories and external loads of a gait-like motion, in a fresh
    process: scipy is not imported (its interpolate package costs ~0.8 s)."""
    code = """
import sys
import numpy as np
from muscleopt.model.motion import Motion
from muscleopt.model.external_loads import interpolate
from muscleopt.kinematics.motion import filter_motion, quintic_spline
time = np.round(np.linspace(0.0, 1.2, 121), 4)
values = np.sin(np.outer(time, np.arange(1.0, 11.0)))
time_f, values_f = filter_motion(time, values, 6.0)
spline = quintic_spline(time_f, values_f)
spline(time, 2)
load_time = np.linspace(0.0, 1.2, 1201)
loads = Motion("grf", load_time, tuple(f"f{i}" for i in range(10)),
               np.cos(np.outer(load_time, np.arange(1.0, 11.0))))
interpolate(loads, (0, 1, 2), time)
print(sorted(m for m in sys.modules if m == "scipy" or m.startswith("scipy.")))
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == "[]", done.stdout


def test_an_unknown_solver_or_moments_for_a_quintic_is_refused():
    x, y = random_data(8)
    for degree, solver in ((3, "cholesky"), (5, "moments")):
        with pytest.raises(ValueError, match="solver"):
            natural_spline(x, y, degree, solver=solver)
