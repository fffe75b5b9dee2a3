"""Natural interpolating splines of odd degree in numpy: the B-splines that
scipy.interpolate.make_interp_spline(x, y, k, bc_type=(natural, natural))
builds, without importing scipy (its import costs ~0.8 s of CPU, most of a
short `muscleopt forces` run).

Degree k = 2m - 1 through n points x_0 < ... < x_{n-1}: the knots are
x_0 (k + 1 times), x_1 ... x_{n-2}, x_{n-1} (k + 1 times), scipy's choice
for end conditions given as derivatives; the n + k - 1 coefficients solve
the n interpolation conditions and f^(j) = 0 at both ends for
j = m ... 2m - 2 (the second derivative for a cubic, the third and fourth
for a quintic): the spline that minimizes the integral of (f^(m))^2, as
SimTK's gcvspl at zero error variance. Outside [x_0, x_{n-1}] it continues
as its Taylor polynomial of degree m - 1 at the nearer end, as SimTK's
spline (OpenSim's GCVSpline) does — a line for the cubic —, where scipy's
BSpline continues the end pieces.

A cubic's coefficients come from the classic moment equations (a
diagonally dominant tridiagonal system, solved with no loop over rows).
For other degrees the conditions are ordered x_0, the left derivative
rows, x_1 ... x_{n-2}, the right derivative rows (in reverse), x_{n-1}: the
matrix then has m - 1 diagonals on each side of its main one
(pentadiagonal for a quintic). Small systems go to LAPACK through
numpy.linalg.solve, larger ones to Gaussian elimination with partial
pivoting in band storage (one Python step per row, vectorized over the
columns of the data), and the largest (over 20,000 coefficients) to
LAPACK's banded dgbsv through scipy.linalg.lapack, imported only then.

Units: whatever x and y carry; derivatives are per unit of x.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# How the collocation system is solved, by its number of coefficients N
# (a whole build, CPU on one core, quintic, 10 columns): up to
# DENSE_SOLVE_LIMIT by numpy.linalg.solve (1.7 ms at 300, where the banded
# loop takes 2.1 ms); up to BANDED_SOLVE_LIMIT by the banded elimination
# here (~7 us a row: 3.9 ms at 600 where dense takes 8 ms, 0.13 s at
# 10,000); above it by LAPACK's dgbsv, the routine make_interp_spline calls,
# from scipy.linalg.lapack imported then (~0.17 s of CPU once, then 26 ms at
# 20,000, 0.18 s at 100,000 where the loop takes 1.4 s): Storage
# resampling can make MAX_RESAMPLE_SIZE = 100,000 rows.
DENSE_SOLVE_LIMIT = 350
BANDED_SOLVE_LIMIT = 20_000
# natural_spline's solver: "auto" (cubics by the moment equations below,
# whatever their size; other degrees by size, as above), or one named.
SOLVERS = ("auto", "moments", "dense", "banded", "lapack")


@dataclass(frozen=True, eq=False)
class BSpline:
    """sum_j coefficients[j] B_j(x) with B_j the B-splines of ``degree`` on
    ``knots`` (K,); ``coefficients`` (K - degree - 1, ...) — the trailing
    shape is the shape of one value. Beyond the first and last knots it
    continues as its Taylor polynomial of degree ``end_degree`` at the
    nearer one, or, when that is None, as its end pieces (scipy's
    extrapolate=True)."""

    knots: np.ndarray
    coefficients: np.ndarray
    degree: int
    end_degree: int | None = None

    def __call__(self, x, nu: int = 0) -> np.ndarray:
        """The spline's ``nu``-th derivative at ``x``: shape x.shape + the
        trailing shape of the coefficients (0 for nu > degree)."""
        x = np.asarray(x, dtype=float)
        trailing = self.coefficients.shape[1:]
        flat = self.coefficients.reshape(self.coefficients.shape[0], -1)
        points = x.ravel()
        values = _evaluate(self.knots, flat, self.degree, points, nu)
        if self.end_degree is not None:
            for end, beyond in ((self.knots[0], points < self.knots[0]),
                                (self.knots[-1], points > self.knots[-1])):
                if np.any(beyond):
                    values[beyond] = self._continued(flat, end, points[beyond], nu)
        return values.reshape(x.shape + trailing)

    def _continued(self, flat, end, points, nu):
        """The nu-th derivative of the Taylor polynomial at ``end``."""
        distance = (points - end)[:, None]
        total = np.zeros((points.size, flat.shape[1]))
        term = np.ones_like(distance)
        for power, order in enumerate(range(nu, self.end_degree + 1)):
            derivative = _evaluate(self.knots, flat, self.degree, np.array([end]), order)
            total += term * derivative
            term = term * distance / (power + 1)
        return total


def natural_spline(x, y, degree: int, solver: str = "auto") -> BSpline:
    """The natural interpolating spline of odd ``degree`` = 2m - 1 through
    (x_i, y_i) along axis 0 of ``y`` (n, ...). ``x`` strictly increasing,
    n >= max(2, m); ValueError otherwise. ``solver`` (one of SOLVERS) picks
    how the coefficients are solved for: every one gives the same spline to
    rounding ("moments" is for cubics only)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if degree < 1 or degree % 2 == 0:
        raise ValueError(f"a natural spline has odd degree, not {degree}")
    if solver not in SOLVERS or (solver == "moments" and degree != 3):
        raise ValueError(f"natural_spline: solver {solver!r} is not one of {SOLVERS} "
                         "(moments for cubics only)")
    if x.ndim != 1 or x.size < 2 or y.shape[:1] != x.shape:
        raise ValueError(f"natural_spline needs x (n,), n >= 2, and y (n, ...); got x "
                         f"{x.shape}, y {y.shape}")
    if not np.all(np.diff(x) > 0):
        raise ValueError("natural_spline: x must be strictly increasing")
    n, k = x.size, degree
    half = (k + 1) // 2  # m
    if n < half:
        # Fewer leave polynomials of degree < m that vanish at every point.
        raise ValueError(f"a natural spline of degree {k} needs at least {half} points, not {n}")
    orders = list(range(half, k))  # the derivatives that vanish at each end
    knots = np.concatenate([np.full(k + 1, x[0]), x[1:-1], np.full(k + 1, x[-1])])
    if k == 3 and solver in ("auto", "moments"):
        coefficients = _natural_cubic_coefficients(x, y.reshape(n, -1))
        return BSpline(knots, coefficients.reshape((n + 2,) + y.shape[1:]), 3, 1)
    size = n + k - 1
    trailing = y.shape[1:]
    rhs = np.zeros((size, int(np.prod(trailing, dtype=int))))
    flat = y.reshape(n, -1)
    # Row order: x_0, left derivatives, interior points, right derivatives
    # (reversed), x_{n-1}; only the interpolation rows have nonzero data.
    lead = 1 + len(orders)
    rhs[0] = flat[0]
    rhs[lead:lead + n - 2] = flat[1:-1]
    rhs[-1] = flat[-1]
    first, values = _conditions(knots, k, x, orders)
    if solver == "auto":
        solver = ("dense" if size <= DENSE_SOLVE_LIMIT else
                  "banded" if size <= BANDED_SOLVE_LIMIT else "lapack")
    if solver == "dense":
        matrix = np.zeros((size, size))
        matrix[np.arange(size)[:, None], first[:, None] + np.arange(k + 1)] = values
        coefficients = np.linalg.solve(matrix, rhs)
    elif solver == "banded":
        coefficients = _banded_solve(first, values, half - 1, rhs)
    else:
        coefficients = _lapack_banded_solve(first, values, half - 1, rhs)
    return BSpline(knots, coefficients.reshape((size,) + trailing), k, half - 1)


def _natural_cubic_coefficients(x, y):
    """B-spline coefficients (n + 2, C) of the natural cubic through
    (x, y (n, C)), by the classic moment equations: the second derivatives
    M_i at the points solve h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i +
    h_i M_{i+1} = 6 (s_i - s_{i-1}) (s_i the secants, M_0 = M_{n-1} = 0), a
    strictly diagonally dominant tridiagonal system, solved by the Thomas
    algorithm with no loop over rows: its pivots as a contracting fixed
    point, its two sweeps over the data (linear recurrences whose factors
    stay below 2/3 in size) by recursive doubling, log2 n numpy steps."""
    n = x.size
    h = np.diff(x)
    secants = np.diff(y, axis=0) / h[:, None]
    moments = np.zeros_like(y)
    if n > 2:
        # Unknown u is M_{u+1}: row u holds h_u, 2 (h_u + h_{u+1}), h_{u+1}.
        coupling = h[1:-1]  # between unknowns u - 1 and u
        diagonal = 2.0 * (h[:-1] + h[1:])
        # The elimination's pivots p_u = diagonal_u - coupling_u^2 / p_{u-1}
        # as a fixed point over all rows at once: p_u moves at most 1/4 of
        # any change in p_{u-1} (p_{u-1} >= 2 h_u), so each pass cuts the
        # error 4 times (and makes one more row exact).
        pivots = diagonal.copy()
        for _ in range(64):
            updated = diagonal.copy()
            updated[1:] -= coupling ** 2 / pivots[:-1]
            if np.array_equal(updated, pivots):
                break
            pivots = updated
        ratio = np.append(coupling / pivots[:-1], 0.0)  # c'_u
        rhs = 6.0 * np.diff(secants, axis=0)
        # Forward: d'_i = rhs_i / den_i - (a_i / den_i) d'_{i-1}.
        factor = np.zeros(n - 2)
        factor[1:] = -coupling / pivots[1:]
        forward = _linear_recurrence(factor, rhs / pivots[:, None])
        # Back: M_i = d'_i - c'_i M_{i+1}, run from the end.
        moments[1:-1] = _linear_recurrence(-ratio[::-1], forward[::-1])[::-1]
    # Each piece's Taylor coefficients at its left point, and the blossom
    # (polar form) of the piece under each B-spline: its coefficient.
    piece = np.clip(np.arange(n + 2) - 1, 0, n - 2)
    slope = secants - h[:, None] * (2.0 * moments[:-1] + moments[1:]) / 6.0
    third = (moments[1:] - moments[:-1]) / (6.0 * h[:, None])
    knots = np.concatenate([np.full(3, x[0]), x, np.full(3, x[-1])])
    start = x[piece]
    d = [knots[np.arange(n + 2) + r] - start for r in (1, 2, 3)]  # t_{j+1..j+3} - x_p
    first_sum = ((d[0] + d[1] + d[2]) / 3.0)[:, None]
    second_sum = ((d[0] * d[1] + d[0] * d[2] + d[1] * d[2]) / 3.0)[:, None]
    product = (d[0] * d[1] * d[2])[:, None]
    return (y[piece] + slope[piece] * first_sum + 0.5 * moments[piece] * second_sum
            + third[piece] * product)


def _linear_recurrence(factor, offset):
    """z_i = factor_i z_{i-1} + offset_i (z_{-1} = 0) along axis 0 of
    ``offset`` (N, C), by recursive doubling: after the step of span s each
    z holds the sum of its last 2s terms and factor the product of its 2s
    factors."""
    factor = factor.astype(float).copy()
    total = offset.astype(float).copy()
    span = 1
    while span < factor.size:
        total[span:] += factor[span:, None] * total[:-span]
        factor[span:] *= factor[:-span]
        span *= 2
    return total


def _conditions(knots, k, x, orders):
    """The collocation system in the module's row order: each row's first
    nonzero column (N,) and its k + 1 values from there (N, k + 1)."""
    start, values = _basis(knots, k, x)
    count = knots.size - k - 1
    left = _end_derivatives(knots[:2 * k + 2], k, orders, 0)
    right = _end_derivatives(knots[-2 * k - 2:], k, orders[::-1], -1)
    first = np.concatenate([start[:1], np.zeros(len(orders), int), start[1:-1],
                            np.full(len(orders), count - k - 1), start[-1:]])
    rows = np.concatenate([values[:1], left, values[1:-1], right, values[-1:]])
    return first, rows


def _end_derivatives(knots, k, orders, end):
    """The nu-th derivatives (one row per order) at the first (end 0) or last
    (end -1) knot of the k + 1 B-splines on ``knots`` (2 k + 2, clamped at
    that end). There only the first (last) B-spline of each derivative's
    lower degree is nonzero, and it is 1: the derivative is that entry of
    the coefficients differenced nu times — here of the identity."""
    rows = []
    for nu in orders:
        coefficients, t, degree = np.eye(k + 1), knots, k
        for _ in range(nu):
            span = t[degree + 1:-1] - t[1:-degree - 1]
            coefficients = degree * np.diff(coefficients, axis=0) / span[:, None]
            t, degree = t[1:-1], degree - 1
        rows.append(coefficients[end])
    return np.array(rows).reshape(len(orders), k + 1)


def _basis(knots, k, x):
    """For each x (M,): the index of the first B-spline not vanishing on its
    knot interval (M,) and the values of the k + 1 that do not (M, k + 1).
    The interval is the last with knots[i] <= x, kept within the spline's
    domain so that points outside continue the end pieces (Cox-de Boor)."""
    count = knots.size - k - 1
    interval = np.clip(np.searchsorted(knots, x, side="right") - 1, k, count - 1)
    values = np.zeros((x.size, k + 1))
    values[:, 0] = 1.0
    for j in range(1, k + 1):
        previous = values[:, :j].copy()
        values[:, 0] = 0.0
        for n in range(1, j + 1):
            right = knots[interval + n]
            left = knots[interval + n - j]
            weight = previous[:, n - 1] / (right - left)
            values[:, n - 1] += weight * (right - x)
            values[:, n] = weight * (x - left)
    return interval - k, values


def _evaluate(knots, coefficients, k, x, nu):
    """The nu-th derivative (M, C) at x (M,) of the spline with coefficients
    (N, C): differentiated by differencing the coefficients (the derivative
    of a degree-k spline is a degree-(k-1) spline on the inner knots)."""
    if nu < 0:
        raise ValueError(f"derivative order must be >= 0, not {nu}")
    if nu > k:
        return np.zeros((x.size, coefficients.shape[1]))
    for _ in range(nu):
        span = knots[k + 1:-1] - knots[1:-k - 1]
        coefficients = k * np.diff(coefficients, axis=0) / span[:, None]
        knots = knots[1:-1]
        k -= 1
    start, values = _basis(knots, k, x)
    result = values[:, :1] * coefficients[start]
    for j in range(1, k + 1):
        result += values[:, j:j + 1] * coefficients[start + j]
    return result


def _band_entries(first, values, half_width):
    """The nonzero entries (rows, columns, values) of the system whose row r
    holds values[r] from column first[r]; ValueError if one lies more than
    ``half_width`` from the diagonal or outside the matrix."""
    size = values.shape[0]
    rows, place = np.nonzero(values)
    columns = first[rows] + place
    if np.any(np.abs(columns - rows) > half_width) or np.any((columns < 0) | (columns >= size)):
        raise ValueError("a collocation row lies outside the band")
    return rows, columns, values[rows, place]


def _lapack_banded_solve(first, values, half_width, rhs):
    """The same system by LAPACK's dgbsv (partial pivoting, band storage
    ab[2 half_width + i - j, j] = A[i, j] below half_width rows of fill)."""
    from scipy.linalg.lapack import dgbsv  # only here: its import costs ~0.17 s

    size = values.shape[0]
    rows, columns, entries = _band_entries(first, values, half_width)
    band = np.zeros((3 * half_width + 1, size))
    band[2 * half_width + rows - columns, columns] = entries
    _, _, solution, info = dgbsv(half_width, half_width, band, rhs)
    if info > 0:
        raise np.linalg.LinAlgError("the collocation matrix is singular")
    if info < 0:
        raise ValueError(f"dgbsv: illegal value in argument {-info}")
    return solution


def _banded_solve(first, values, half_width, rhs):
    """Gaussian elimination with partial pivoting (LAPACK gbtrf's row
    exchanges) of the system whose row r holds values[r] from column
    first[r], all nonzeros within ``half_width`` of the diagonal; rhs (N, C).

    The matrix is eliminated in plain Python floats, a few operations per
    row (2 half_width + 1 diagonals, widened to 3 half_width + 1 by the row
    exchanges), in one flat list (no object per row for the garbage
    collector to scan); the right-hand sides follow with a few numpy
    operations per row, over all their columns at once."""
    size = values.shape[0]
    width = 3 * half_width + 1
    # band[r * width + d] = A[r, r - half_width + d]
    rows, columns, entries = _band_entries(first, values, half_width)
    band_array = np.zeros((size, width))
    band_array[rows, columns - rows + half_width] = entries
    band = band_array.ravel().tolist()
    pivots = list(range(size))
    multipliers = [0.0] * (size * half_width)
    for column in range(size):
        last = min(size - 1, column + half_width)
        here = column * width
        pivot, largest = column, abs(band[here + half_width])
        for r in range(column + 1, last + 1):
            # A[r, column] sits at d = column - r + half_width of row r.
            magnitude = abs(band[r * width + column - r + half_width])
            if magnitude > largest:
                pivot, largest = r, magnitude
        if largest == 0.0:
            raise np.linalg.LinAlgError("the collocation matrix is singular")
        if pivot != column:
            # Exchange the rows, re-indexing each band to its new row.
            shift = pivot - column
            there = pivot * width
            upper = band[here:here + width]
            lower = band[there:there + width]
            band[here:here + width] = [0.0] * shift + lower[:width - shift]
            band[there:there + width] = upper[shift:] + [0.0] * shift
            pivots[column] = pivot
        diagonal = band[here + half_width]
        for offset in range(1, last - column + 1):
            below = (column + offset) * width - offset  # + d: A[row, same column as d]
            factor = band[below + half_width] / diagonal
            multipliers[column * half_width + offset - 1] = factor
            if factor != 0.0:
                band[below + half_width] = 0.0
                for d in range(half_width + 1, width):
                    band[below + d] -= factor * band[here + d]
    # The right-hand sides: the same exchanges (of indices into ``work``)
    # and eliminations, then back substitution through the upper band
    # (columns row ... row + 2 half_width).
    work = np.array(rhs, dtype=float)
    order = list(range(size))
    for column in range(size):
        pivot = pivots[column]
        if pivot != column:
            order[column], order[pivot] = order[pivot], order[column]
        source = work[order[column]]
        for offset in range(1, min(half_width, size - 1 - column) + 1):
            factor = multipliers[column * half_width + offset - 1]
            if factor != 0.0:
                work[order[column + offset]] -= factor * source
    upper = np.array(band).reshape(size, width)[:, half_width:]
    reach = 2 * half_width
    coupling = upper[:, 1:] / upper[:, :1]
    scaled = work[order] / upper[:, :1]
    solution = np.zeros((size + reach, work.shape[1]))
    for row in range(size - 1, -1, -1):
        np.subtract(scaled[row], coupling[row] @ solution[row + 1:row + 1 + reach],
                    out=solution[row])
    return solution[:size]
