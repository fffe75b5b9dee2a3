"""OpenSim's one-dimensional functions, vectorized over arrays of arguments.

Each function is immutable and callable: ``f(x)`` takes an array of argument
values (any shape) and returns an array of the same shape. Multi-argument
functions (``arity > 1``) take a sequence of arrays. Evaluation follows
OpenSim/Common/<Name>.cpp: splines and piecewise-linear functions extrapolate
linearly with the slope at the end knot.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from muscleopt.model.splines import natural_spline

# OpenSim/Common/SimmMacros.h: knot spacings are floored at TINY_NUMBER.
_TINY_NUMBER = 1e-7


class Function:
    arity: int = 1

    def __call__(self, x):  # pragma: no cover - interface
        raise NotImplementedError

    def is_constant(self) -> bool:
        return False


@dataclass(frozen=True, eq=False)
class Constant(Function):
    value: float = 0.0
    arity: int = 0

    def __call__(self, x=None):
        if x is None:
            return np.float64(self.value)
        return np.full(np.shape(_first(x)), self.value)

    def is_constant(self) -> bool:
        return True


@dataclass(frozen=True, eq=False)
class LinearFunction(Function):
    slope: float = 1.0
    intercept: float = 0.0

    def __call__(self, x):
        return self.slope * np.asarray(x, dtype=float) + self.intercept


@dataclass(frozen=True, eq=False)
class PolynomialFunction(Function):
    coefficients: tuple[float, ...] = (1.0,)  # highest power first

    def __call__(self, x):
        return np.polyval(np.asarray(self.coefficients), np.asarray(x, dtype=float))


@dataclass(frozen=True, eq=False)
class MultiplierFunction(Function):
    function: Function = field(default_factory=Constant)
    scale: float = 1.0

    @property
    def arity(self) -> int:  # type: ignore[override]
        return self.function.arity

    def __call__(self, x=None):
        return self.function(x) * self.scale

    def is_constant(self) -> bool:
        return self.function.is_constant()


@dataclass(frozen=True, eq=False)
class _Knotted(Function):
    """Shared evaluation of piecewise cubics y + dx (b + dx (c + dx d))."""

    x: np.ndarray
    y: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray

    def __post_init__(self):
        # One piece table, pieces found by one searchsorted: row 0 continues
        # below the first knot (linear), rows 1..n-1 are the cubics, row n
        # continues above the last knot. The last break is just above the last
        # knot, so a value equal to it stays on the last cubic, as before.
        x, n = np.asarray(self.x, dtype=float), np.size(self.x)
        zero = np.zeros(1)
        inner = slice(0, max(n - 1, 0))
        table = (np.concatenate([x[:1], x[inner], x[-1:]]),
                 np.concatenate([self.y[:1], self.y[inner], self.y[-1:]]),
                 np.concatenate([self.b[:1], self.b[inner], self.b[-1:]]),
                 np.concatenate([zero, self.c[inner], zero]),
                 np.concatenate([zero, self.d[inner], zero]))
        breaks = np.append(x[:max(n - 1, 0)], np.nextafter(x[-1], np.inf))
        object.__setattr__(self, "_table", table)
        object.__setattr__(self, "_breaks", breaks)

    def __call__(self, x):
        x = np.asarray(x, dtype=float)
        if not np.isfinite(x).all():  # infinities (NaN too): the two-sided form
            return self._evaluate(x)
        piece = np.searchsorted(self._breaks, x, side="right")
        knot, y, b, c, d = (t.take(piece) for t in self._table)
        dx = x - knot
        # In the linear rows c = d = 0 adds exact zeros: y + dx b, as _evaluate.
        return y + dx * (b + dx * (c + dx * d))

    def _evaluate(self, x):
        knots, n = self.x, self.x.size
        k = np.clip(np.searchsorted(knots, x, side="right") - 1, 0, max(n - 2, 0))
        dx = x - knots[k]
        inside = self.y[k] + dx * (self.b[k] + dx * (self.c[k] + dx * self.d[k]))
        below = self.y[0] + (x - knots[0]) * self.b[0]
        above = self.y[-1] + (x - knots[-1]) * self.b[-1]
        return np.where(x < knots[0], below, np.where(x > knots[-1], above, inside))


class SimmSpline(_Knotted):
    """SIMM's cubic spline (OpenSim/Common/SimmSpline.cpp, after Forsythe,
    Malcolm & Moler): end conditions from third-derivative divided differences."""

    @classmethod
    def fit(cls, x: Sequence[float], y: Sequence[float]) -> "SimmSpline":
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        n = x.size
        if n < 2:
            raise ValueError("a spline needs at least 2 points")
        if n == 2:
            slope = (y[1] - y[0]) / max(_TINY_NUMBER, x[1] - x[0])
            zeros = np.zeros(2)
            return cls(x, y, np.full(2, slope), zeros, zeros)
        h = np.maximum(_TINY_NUMBER, np.diff(x))
        diag = np.empty(n)
        rhs = np.empty(n)
        off = np.empty(n)
        off[:-1] = h
        secant = np.diff(y) / h
        diag[1:-1] = 2.0 * (h[:-1] + h[1:])
        rhs[1:-1] = np.diff(secant)
        diag[0] = -h[0]
        diag[-1] = -h[-1]
        rhs[0] = rhs[-1] = 0.0
        if n > 3:
            d31 = max(_TINY_NUMBER, x[3] - x[1])
            d20 = max(_TINY_NUMBER, x[2] - x[0])
            d1 = max(_TINY_NUMBER, x[-1] - x[-3])
            d2 = max(_TINY_NUMBER, x[-2] - x[-4])
            d30 = max(_TINY_NUMBER, x[3] - x[0])
            d3 = max(_TINY_NUMBER, x[-1] - x[-4])
            rhs[0] = (rhs[2] / d31 - rhs[1] / d20) * h[0] * h[0] / d30
            rhs[-1] = -(rhs[-2] / d1 - rhs[-3] / d2) * h[-1] * h[-1] / d3
        # Symmetric tridiagonal solve, in the same order as SIMM (the system is
        # tiny; a Python loop over knots is fine).
        for i in range(1, n):
            t = off[i - 1] / diag[i - 1]
            diag[i] -= t * off[i - 1]
            rhs[i] -= t * rhs[i - 1]
        c = np.empty(n)
        c[-1] = rhs[-1] / diag[-1]
        for i in range(n - 2, -1, -1):
            c[i] = (rhs[i] - off[i] * c[i + 1]) / diag[i]
        b = np.empty(n)
        d = np.empty(n)
        b[-1] = secant[-1] + h[-1] * (c[-2] + 2.0 * c[-1])
        b[:-1] = secant - h * (c[1:] + 2.0 * c[:-1])
        d[:-1] = (c[1:] - c[:-1]) / h
        d[-1] = d[-2]
        return cls(x, y, b, 3.0 * c, d)


class NaturalCubicSpline(_Knotted):
    """Natural cubic spline (zero second derivative at both ends)."""

    @classmethod
    def fit(cls, x: Sequence[float], y: Sequence[float]) -> "NaturalCubicSpline":
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if x.size < 2:
            raise ValueError("a spline needs at least 2 points")
        spline = natural_spline(x, y, 3)
        # Taylor coefficients of each piece at its left knot; none past the last.
        b = spline(x, 1)
        c = np.append(spline(x[:-1], 2) / 2.0, 0.0)
        d = np.append(spline(x[:-1], 3) / 6.0, 0.0)
        return cls(x, y, b, c, d)


class PiecewiseLinearFunction(_Knotted):
    @classmethod
    def fit(cls, x: Sequence[float], y: Sequence[float]) -> "PiecewiseLinearFunction":
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if x.size == 1:
            zeros = np.zeros(1)
            return cls(x, y, zeros, zeros, zeros)
        slopes = np.diff(y) / np.maximum(_TINY_NUMBER, np.diff(x))
        b = np.append(slopes, slopes[-1])
        zeros = np.zeros_like(b)
        return cls(x, y, b, zeros, zeros)


@dataclass(frozen=True, eq=False)
class GCVSpline(Function):
    """OpenSim's GCVSpline without smoothing (error_variance 0): the natural
    interpolating spline of odd degree 2m-1 (m = half_order) that SimTK's
    SplineFitter computes. Written in its equivalent polyharmonic form,
    f(t) = sum_i c_i |t - x_i|^(2m-1) + polynomial of degree m-1, with
    sum_i c_i x_i^k = 0 for k < m; outside the knots it continues as that
    polynomial, as SimTK's spline does (a test compares with OpenSim)."""

    x: np.ndarray
    coefficients: np.ndarray
    polynomial: np.ndarray  # increasing powers of the scaled argument
    half_order: int
    center: float
    scale: float

    @classmethod
    def fit(cls, x: Sequence[float], y: Sequence[float], half_order: int) -> "GCVSpline":
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if half_order < 1 or x.size < half_order:
            raise ValueError(f"a GCVSpline of half order {half_order} needs at least {half_order} points")
        center, scale = float(x.mean()), float(np.ptp(x)) or 1.0
        u = (x - center) / scale  # scaled for conditioning
        degree = 2 * half_order - 1
        kernel = np.abs(u[:, None] - u[None, :]) ** degree
        powers = np.vander(u, half_order, increasing=True)
        system = np.block([[kernel, powers], [powers.T, np.zeros((half_order, half_order))]])
        solution = np.linalg.solve(system, np.concatenate([y, np.zeros(half_order)]))
        return cls(u, solution[:x.size], solution[x.size:], half_order, center, scale)

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        u = (t.reshape(-1) - self.center) / self.scale
        degree = 2 * self.half_order - 1
        value = (np.abs(u[:, None] - self.x[None, :]) ** degree) @ self.coefficients
        value += np.vander(u, self.half_order, increasing=True) @ self.polynomial
        return value.reshape(t.shape)


@dataclass(frozen=True, eq=False)
class PiecewiseConstantFunction(Function):
    x: np.ndarray
    y: np.ndarray

    def __call__(self, x):
        x = np.asarray(x, dtype=float)
        k = np.clip(np.searchsorted(self.x, x, side="right") - 1, 0, self.x.size - 1)
        return self.y[k]


def _first(x):
    if isinstance(x, (list, tuple)):
        return x[0] if x else np.float64(0.0)
    return x
