"""The least-squares estimate of optimal fiber length and tendon slack length.

In every used pose i, the target's musculotendon length must be made of the
reference's normalized fiber and tendon lengths (Modenese et al. 2016, eq. 6):

    l_mt_target[i] = (l~m cos(alpha))_ref[i] * l_o + l~t_ref[i] * l_s

solved for (l_o, l_s) with an SVD least squares. If a value is not positive,
non-negative least squares; if still not positive, the reference's tendon
fraction of l_mt is kept to fit l_o, then l_s is refitted (the published
tool's fallback). Units: metres.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LSTSQ, NNLS, TENDON_FRACTION = "lstsq", "nnls", "tendon_fraction"


@dataclass(frozen=True)
class LinearFit:
    """The least-squares fit of (l_o, l_s) to a muscle's rows, with its diagnostics."""

    optimal_fiber_length: float
    tendon_slack_length: float
    method: str  # lstsq | nnls | tendon_fraction
    reason: str  # why a fallback was needed ("" for lstsq)
    sum_of_squares: float
    rmse: float
    condition_number: float
    attempts: tuple[tuple[str, float, float], ...]  # (method, l_o, l_s) tried in order


def nonnegative_least_squares(matrix: np.ndarray, target: np.ndarray) -> np.ndarray:
    """min |matrix x - target| over x >= 0, for a matrix of two columns.

    The exact optimum by its two faces (what scipy.optimize.nnls converges to,
    without its ~0.5 s import): the unconstrained least squares when both of its
    values are non-negative, else the better of x = (c, 0) and x = (0, c), each
    c the one-column least squares clipped at 0. The problem is convex, so the
    optimum over the quadrant lies inside it or on one of these faces."""
    solution, *_ = np.linalg.lstsq(matrix, target, rcond=None)
    if np.min(solution) >= 0:
        return solution
    best, best_sum = np.zeros(2), float(target @ target)
    for column in range(2):
        a = matrix[:, column]
        square = float(a @ a)
        value = max(0.0, float(a @ target) / square) if square > 0 else 0.0
        candidate = np.zeros(2)
        candidate[column] = value
        residual = a * value - target
        if float(residual @ residual) < best_sum:
            best, best_sum = candidate, float(residual @ residual)
    return best


def fit_parameters(fiber_on_tendon: np.ndarray, normalized_tendon_length: np.ndarray,
                   target_length: np.ndarray, reference_tendon_length: np.ndarray,
                   reference_length: np.ndarray, signed_tendon: bool = False) -> LinearFit:
    """Solve the n x 2 system. ``fiber_on_tendon`` is l~m cos(alpha) of the
    reference, ``normalized_tendon_length`` l~t of the reference,
    ``target_length`` the target's l_mt in the same poses; the reference's
    tendon and musculotendon lengths feed the tendon-fraction fallback.
    ``signed_tendon``: the tendon slack length is an offset that may be <= 0
    (MuJoCo's muscle); only l_o <= 0 calls for a fallback."""

    def invalid(solution) -> bool:
        return solution[0] <= 0 if signed_tendon else np.min(solution) <= 0

    matrix = np.column_stack([fiber_on_tendon, normalized_tendon_length])
    # lstsq is an SVD solver: its singular values give the condition number.
    solution, _, _, singular = np.linalg.lstsq(matrix, target_length, rcond=None)
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else float("inf")
    attempts = [(LSTSQ, float(solution[0]), float(solution[1]))]
    method, reason = LSTSQ, ""
    if invalid(solution):
        reason = f"least squares gave l_o={solution[0]:.6g} m, l_s={solution[1]:.6g} m"
        solution = nonnegative_least_squares(matrix, target_length)
        attempts.append((NNLS, float(solution[0]), float(solution[1])))
        method = NNLS
        if invalid(solution):
            reason += f"; non-negative least squares gave l_o={solution[0]:.6g} m, l_s={solution[1]:.6g} m"
            tendon_fraction = reference_tendon_length / reference_length
            fiber_part = target_length - tendon_fraction * target_length
            optimal = float(np.dot(fiber_on_tendon, fiber_part) / np.dot(fiber_on_tendon, fiber_on_tendon))
            remainder = target_length - fiber_on_tendon * optimal
            slack = float(np.dot(normalized_tendon_length, remainder)
                          / np.dot(normalized_tendon_length, normalized_tendon_length))
            solution = np.array([optimal, slack])
            attempts.append((TENDON_FRACTION, optimal, slack))
            method = TENDON_FRACTION
            if np.ptp(reference_tendon_length) < 1e-4:
                reason += "; the reference tendon length hardly changes over the range of motion"
    residual = matrix @ solution - target_length
    sum_of_squares = float(residual @ residual)
    return LinearFit(float(solution[0]), float(solution[1]), method, reason, sum_of_squares,
                     float(np.sqrt(sum_of_squares / residual.size)), condition, tuple(attempts))


# A few poses dominate a residual when the largest 1 % of them (at least one)
# carry so much of it that the RMS without them is below this fraction.
DOMINANT_FRACTION = 0.01
DOMINATED_BELOW = 0.5
# Residuals this small (m) are exact fits: nothing to point at.
NEGLIGIBLE_RMSE = 1e-6


@dataclass(frozen=True)
class DominantPoses:
    """The largest ``count`` of ``poses`` residuals, ``rmse`` with them and
    ``rmse_without`` them (m); ``indices`` into the residual, largest first."""
    count: int
    poses: int
    rmse: float
    rmse_without: float
    indices: tuple[int, ...]


def dominant_poses(residual: np.ndarray) -> DominantPoses | None:
    """Whether a few poses (the largest 1 %) dominate the residual: the RMS
    without them is under half the RMS (Rajagopal's glmax1: 5 of 1000 poses
    round the far side of a wrap, 11 mm against 2.4 mm). None otherwise, or
    for fewer than 100 poses."""
    residual = np.asarray(residual, dtype=float)
    poses = residual.size
    if poses < 100:
        return None
    squares = residual ** 2
    rmse = float(np.sqrt(squares.mean()))
    if not rmse > NEGLIGIBLE_RMSE:
        return None
    count = max(1, int(np.ceil(DOMINANT_FRACTION * poses)))
    # Most muscles are not dominated: the largest squares by partition (O(n),
    # no sort) say so when the rest's mean clears the bound by far more than
    # its round-off (relative ~n eps); the figures of a warning come from the sort.
    top = np.partition(squares, poses - count)[poses - count:]
    with np.errstate(invalid="ignore"):  # inf - inf: NaN, which takes the sort
        rest_mean = (squares.sum() - top.sum()) / (poses - count)
    if rest_mean > (DOMINATED_BELOW * rmse) ** 2 * (1 + 1e-6):
        return None
    order = np.argsort(squares, kind="stable")[::-1]
    rest = squares[order[count:]]
    without = float(np.sqrt(rest.mean()))
    if without >= DOMINATED_BELOW * rmse:
        return None
    return DominantPoses(count, poses, rmse, without, tuple(int(i) for i in order[:count]))
