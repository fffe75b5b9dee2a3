"""Smooth segmented curves made of quintic Bézier 'corner' sections.

This is the curve family behind Millard2012EquilibriumMuscle's muscle curves
(OpenSim/Common/SmoothSegmentedFunction.cpp and
SegmentedQuinticBezierToolkit.cpp): a chain of quintic Bézier sections, each a
parametric pair (x(u), y(u)), u in [0, 1], with linear extrapolation outside
the first and last knot. Evaluating y at a given x means inverting the
monotonic x(u) of the section that holds x; OpenSim does this with a spline
guess and Newton iterations to 100 machine epsilons. We do the same inversion
vectorized: a cubic Hermite guess from a table of u(x), then Newton steps that
never leave the table interval, to machine precision.

Everything here is dimensionless (normalized lengths, velocities, forces).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from math import comb

import numpy as np

# OpenSim/Common/SmoothSegmentedFunctionFactory.cpp: scaleCurviness.
def scale_curviness(curviness: float) -> float:
    return 0.1 + 0.8 * curviness


def corner_control_points(x0, y0, dydx0, x1, y1, dydx1, curviness):
    """Control points (x (6,), y (6,)) of one C-shaped quintic Bézier corner
    joining (x0, y0) with slope dydx0 to (x1, y1) with slope dydx1
    (SegmentedQuinticBezierToolkit::calcQuinticBezierCornerControlPoints).
    ``curviness`` is the already scaled value in [0, 1]."""
    if not 0.0 <= curviness <= 1.0:
        raise ValueError(f"curviness must be in [0, 1], got {curviness}")
    root_eps = np.sqrt(np.finfo(float).eps)
    # Intersection of the two end tangents (their midpoint if parallel).
    if abs(dydx0 - dydx1) > root_eps:
        x_corner = (y1 - y0 - x1 * dydx1 + x0 * dydx0) / (dydx0 - dydx1)
    else:
        x_corner = 0.5 * (x1 + x0)
    y_corner = (x_corner - x1) * dydx1 + y1
    # The corner must make a 'C', not an 'S': the chord is the longest side.
    side0 = (x_corner - x0) ** 2 + (y_corner - y0) ** 2
    side1 = (x_corner - x1) ** 2 + (y_corner - y1) ** 2
    chord = (x1 - x0) ** 2 + (y1 - y0) ** 2
    if not (chord > side0 and chord > side1):
        raise ValueError("the end points and slopes do not form a C-shaped corner")
    x0_mid = x0 + curviness * (x_corner - x0)
    y0_mid = y0 + curviness * (y_corner - y0)
    x1_mid = x1 + curviness * (x_corner - x1)
    y1_mid = y1 + curviness * (y_corner - y1)
    return (np.array([x0, x0_mid, x0_mid, x1_mid, x1_mid, x1]),
            np.array([y0, y0_mid, y0_mid, y1_mid, y1_mid, y1]))


def _bernstein_to_power() -> np.ndarray:
    """M with power-basis coefficients a = M @ p for a quintic Bézier with
    control points p: B(u) = sum_j a_j u^j."""
    m = np.zeros((6, 6))
    for j in range(6):
        for k in range(j + 1):
            m[j, k] = comb(5, k) * comb(5 - k, j - k) * (-1.0) ** (j - k)
    return m


_TO_POWER = _bernstein_to_power()
# Table resolution for the initial guess of u(x), per Bézier section.
_TABLE_INTERVALS = 128
_NEWTON_STEPS = 1  # the Hermite guess is ~1e-8 off in u; one step reaches ~1e-15


def _horner(coefficients, u: np.ndarray) -> np.ndarray:
    """sum_j coefficients[j] u^j, coefficients a list of per-point arrays."""
    value = coefficients[-1] * u
    for c in coefficients[-2:0:-1]:
        value += c
        value *= u
    value += coefficients[0]
    return value


@dataclass(frozen=True, eq=False)
class SmoothSegmentedCurve:
    """y(x) through quintic Bézier sections; linear outside [x0, x1].

    ``control_x``/``control_y`` have shape (sections, 6). ``x0, x1, y0, y1,
    dydx0, dydx1`` are the domain ends, the values there and the slopes used
    for extrapolation, as passed to OpenSim's SmoothSegmentedFunction."""

    control_x: np.ndarray
    control_y: np.ndarray
    x0: float
    x1: float
    y0: float
    y1: float
    dydx0: float
    dydx1: float
    _coefficients: np.ndarray = field(init=False, repr=False)
    _table_x: np.ndarray = field(init=False, repr=False)
    _table: tuple = field(init=False, repr=False)
    _grid: tuple = field(init=False, repr=False)

    def __post_init__(self):
        control_x = np.atleast_2d(np.asarray(self.control_x, dtype=float))
        control_y = np.atleast_2d(np.asarray(self.control_y, dtype=float))
        object.__setattr__(self, "control_x", control_x)
        object.__setattr__(self, "control_y", control_y)
        x_power = control_x @ _TO_POWER.T
        y_power = control_y @ _TO_POWER.T
        powers = np.arange(1, 6)
        dx_power = x_power[:, 1:] * powers
        dy_power = y_power[:, 1:] * powers
        sections = control_x.shape[0]
        u_nodes = np.linspace(0.0, 1.0, _TABLE_INTERVALS + 1)
        table_x, table_u, dudx_left, dudx_right = [], [], [], []
        for s in range(sections):
            x_nodes = np.polyval(x_power[s, ::-1], u_nodes)
            dxdu = np.polyval(dx_power[s, ::-1], u_nodes)
            # Exact section ends, so that the table and the section index agree.
            x_nodes[0], x_nodes[-1] = control_x[s, 0], control_x[s, 5]
            keep = slice(None) if s == sections - 1 else slice(None, -1)
            table_x.append(x_nodes[keep])
            table_u.append(u_nodes[keep])
            with np.errstate(divide="ignore"):
                dudx = np.where(dxdu > 0, 1.0 / dxdu, np.inf)
            # Slopes per table interval, both from this section's x(u).
            dudx_left.append(dudx[:-1])
            dudx_right.append(dudx[1:])
        table_x = np.concatenate(table_x)
        intervals = table_x.size - 1
        section = np.repeat(np.arange(sections), _TABLE_INTERVALS)[:intervals]
        u_left = np.concatenate(table_u)[:intervals]
        width = np.diff(table_x)
        dudx_left = np.concatenate(dudx_left)
        dudx_right = np.concatenate(dudx_right)
        # Hermite end slopes in units of the interval (fallback: chord).
        du = 1.0 / _TABLE_INTERVALS
        slope_left = np.where(np.isfinite(dudx_left), dudx_left * width, du)
        slope_right = np.where(np.isfinite(dudx_right), dudx_right * width, du)
        # All power-basis coefficients, one row per coefficient, one column per
        # section: x (6), x' (5), y (6), y' (5).
        object.__setattr__(self, "_coefficients", np.ascontiguousarray(
            np.hstack([x_power, dx_power, y_power, dy_power]).T))
        object.__setattr__(self, "_table_x", table_x)
        # A uniform grid over the domain, its cells no wider than the narrowest
        # table interval, to find the interval of x without a binary search:
        # each cell holds at most one table node.
        span = table_x[-1] - table_x[0]
        cells = int(min(max(np.ceil(span / max(width.min(), span * 1e-6)), 1), 1 << 20))
        cell_width = span / cells
        edges = table_x[0] + cell_width * np.arange(cells + 1)
        first = np.clip(np.searchsorted(table_x, edges, side="right") - 1, 0, intervals - 1)
        object.__setattr__(self, "_grid", (table_x[0], 1.0 / cell_width, cells, first.astype(np.intp)))
        object.__setattr__(self, "_table", (section, u_left, width, slope_left, slope_right))

    @property
    def domain(self) -> tuple[float, float]:
        return (self.x0, self.x1)

    def __call__(self, x) -> np.ndarray:
        return self.value_and_derivative(x)[0]

    def derivative(self, x) -> np.ndarray:
        return self.value_and_derivative(x)[1]

    def value_and_derivative(self, x) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=float)
        shape = x.shape
        x = x.ravel()
        low, high = self.x0, self.x1
        inside_x = np.clip(x, low, high)  # NaN stays NaN
        value, slope = self._inside(inside_x)
        below, above = x < low, x > high
        if below.any() or above.any():
            value = np.where(below, self.y0 + self.dydx0 * (x - low),
                             np.where(above, self.y1 + self.dydx1 * (x - high), value))
            slope = np.where(below, self.dydx0, np.where(above, self.dydx1, slope))
        return value.reshape(shape), slope.reshape(shape)

    def _inside(self, x: np.ndarray):
        table_x = self._table_x
        section_of, u_left, width_of, slope_left, slope_right = self._table
        # Table interval j holds x: table_x[j] <= x < table_x[j + 1]; the
        # last knot belongs to the last interval (SegmentedQuinticBezierToolkit::calcIndex).
        grid_start, grid_scale, cells, first = self._grid
        cell = ((x - grid_start) * grid_scale).astype(np.intp)
        np.clip(cell, 0, cells, out=cell)
        j = first[cell]
        j += (x >= table_x[np.minimum(j + 1, table_x.size - 1)]) & (j < table_x.size - 2)
        j -= (x < table_x[j]) & (j > 0)  # rounding of the cell index at its edge
        section = section_of[j]
        ua = u_left[j]
        du = 1.0 / _TABLE_INTERVALS
        width = width_of[j]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (x - table_x[j]) / width
        t = np.where(width > 0, t, 0.0)
        # Cubic Hermite guess of u(x) from du/dx at both ends of the interval.
        t2 = t * t
        t3 = t2 * t
        u = ua + (-2 * t3 + 3 * t2) * du + (t3 - 2 * t2 + t) * slope_left[j] + (t3 - t2) * slope_right[j]
        ub = ua + du
        np.clip(u, ua, ub, out=u)
        if self._coefficients.shape[1] == 1:
            coefficients = np.broadcast_to(self._coefficients, (self._coefficients.shape[0], x.size))
        else:
            coefficients = np.take(self._coefficients, section, axis=1)
        x_power, dx_power = coefficients[0:6], coefficients[6:11]
        y_power, dy_power = coefficients[11:17], coefficients[17:22]
        for _ in range(_NEWTON_STEPS):
            dxdu = _horner(dx_power, u)
            with np.errstate(divide="ignore", invalid="ignore"):
                step = (_horner(x_power, u) - x) / dxdu
            u -= np.where(dxdu > 0, step, 0.0)
            np.clip(u, ua, ub, out=u)
        value = _horner(y_power, u)
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = _horner(dy_power, u) / _horner(dx_power, u)
        return value, slope
