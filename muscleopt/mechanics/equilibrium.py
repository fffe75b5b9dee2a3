"""Static fiber-tendon equilibrium, vectorized over poses.

At activation a and zero velocity a musculotendon of length l_mt is in
equilibrium when the tendon force equals the fiber force along the tendon:

    F_iso f_T(l_t / l_s) = F_iso (a f_L(l_m / l_o) f_V(0) + f_PE(l_m / l_o)) cos(alpha)
    l_mt = l_m cos(alpha) + l_t,    l_m sin(alpha) = l_o sin(alpha_o)

(fiber damping contributes nothing at zero velocity). The unknown is the
fiber length along the tendon x = l_m cos(alpha) in [x_min, l_mt - l_s]:
x_min is where the fiber reaches its minimum length; at l_mt - l_s the tendon
is at its slack length and carries no force. The residual
r(x) = fiber force along tendon - tendon force is solved with a bracketed
Newton method (muscleopt.mechanics.solver) for all poses at once.

Thelen2003Muscle and Millard2012EquilibriumMuscle instead run OpenSim's own
iteration (muscleopt.mechanics.opensim_iteration), which stops at OpenSim's
tolerance: where the balance is flat (near the minimum fiber length) only
that reproduces OpenSim's state. Where OpenSim's iteration would throw, the
bracketed method's equilibrium is returned.

Units: metres, radians, newtons. Residuals are reported in newtons.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from muscleopt.mechanics.curves import Curve
from muscleopt.mechanics.opensim_iteration import IterationRules, opensim_iteration
from muscleopt.mechanics.pennation import (SIGNIFICANT_REAL, SQRT_EPS, EPS, fiber_geometry,
                                           fiber_length_and_cosine,
                                           fiber_width, fixed_width_minimum_fiber_length)
from muscleopt.mechanics.solver import bracketed_newton

# Force-balance tolerance, as a fraction of the maximum isometric force.
FORCE_TOLERANCE = 1e-13
# Poses solved exactly on a grid of musculotendon lengths to warm-start the rest.
_WARM_START_POSES = 256
_WARM_START_GRID = 128


class Status(IntEnum):
    """Why a pose has, or lacks, an equilibrium.

    FIBER_AT_MINIMUM: the fiber force at the minimum fiber length exceeds the
    tendon force; for Thelen2003/Millard2012, OpenSim's iteration ended at the
    minimum fiber length without balance (its "at its minimum fiber length"
    warning), which can happen although a balance exists above it.
    Schutte1993/Delp1990: OpenSim's iteration (computeIsometricForce) has no
    lower bound and returns a negative fiber length where the fiber at its
    minimum (its width, zero when unpennate) pulls harder than the tendon;
    muscleopt reports the fiber at its minimum with this status, not
    converged."""

    OK = 0  # equilibrium (Thelen2003/Millard2012: OpenSim's converged state)
    SLACK_TENDON = 1  # too short to stretch the tendon even with the fiber at its minimum
    FIBER_AT_MINIMUM = 2  # see above
    NO_SOLUTION = 3  # none in the admissible range: compressive fiber at tendon slack, or
    # (DeGrooteFregly2016) a tendon force beyond OpenSim's 5 F_iso search range


@dataclass(frozen=True)
class EquilibriumResult:
    """Equilibrium state per pose (arrays of shape (P,)). Lengths in metres,
    angles in radians, forces and residuals in newtons.

    ``residual`` is fiber force along the tendon minus tendon force;
    ``converged`` says whether it is within the solver tolerance (OpenSim's,
    max(1e-8 F_iso, 10 SignificantReal), for Thelen2003/Millard2012; poses
    with status FIBER_AT_MINIMUM or NO_SOLUTION have no equilibrium and are
    not converged; SLACK_TENDON poses are converged only if the fiber at its
    minimum length carries no force)."""

    normalized_fiber_length: np.ndarray
    fiber_length: np.ndarray
    pennation_angle: np.ndarray
    tendon_length: np.ndarray
    normalized_tendon_length: np.ndarray
    tendon_force: np.ndarray
    converged: np.ndarray
    status: np.ndarray
    residual: np.ndarray

    @property
    def fiber_length_along_tendon(self) -> np.ndarray:
        return self.fiber_length * np.cos(self.pennation_angle)


@dataclass(frozen=True, eq=False)
class MuscleMechanics:
    """Everything the equilibrium needs about one muscle, with the curves
    and conventions of its OpenSim type already resolved (see
    muscleopt.mechanics.muscles.mechanics_of).

    ``pennation`` selects the pennation rule:
      "fixed_width"  MuscleFixedWidthPennationModel with its minimum fiber
                     length (Thelen2003, Millard2012);
      "width"        constant width, fiber no shorter than the width
                     (deprecated muscles, DeGrooteFregly2016, Hill);
      "rigid_tendon_muscle"  RigidTendonMuscle's own rule.
    """

    type: str
    name: str
    max_isometric_force: float
    optimal_fiber_length: float
    tendon_slack_length: float
    pennation_angle_at_optimal: float
    active_force_length: Curve
    passive_force_length: Curve
    tendon_force_length: Curve | None  # None: rigid tendon
    force_velocity_at_rest: float = 1.0
    pennation: str = "fixed_width"
    maximum_pennation_angle: float = float(np.arccos(0.1))
    minimum_norm_active_fiber_length: float = 0.0  # Millard's active curve floor
    significant_minimum: bool = False  # Millard: minimum fiber length >= SignificantReal
    activation_bounds: tuple[float, float] = (-np.inf, np.inf)
    maximum_norm_tendon_force: float = np.inf  # DeGrooteFregly2016 solves within [0, 5]
    fiber_force_can_be_negative: bool = False  # DeGrooteFregly2016's passive curve below 0.2
    # Thelen2003/Millard2012: solve with OpenSim's own iteration (see
    # muscleopt.mechanics.opensim_iteration); None: the bracketed Newton method.
    opensim_iteration: IterationRules | None = None

    @property
    def rigid_tendon(self) -> bool:
        return self.tendon_force_length is None

    @property
    def fiber_width(self) -> float:
        if self.pennation == "fixed_width":
            # MuscleFixedWidthPennationModel::calcPennationAngle: unpennate below Eps.
            return fiber_width(self.optimal_fiber_length, self.pennation_angle_at_optimal, EPS)
        if self.pennation == "rigid_tendon_muscle":
            width = fiber_width(self.optimal_fiber_length, self.pennation_angle_at_optimal)
            return width if width > SQRT_EPS else 0.0
        return fiber_width(self.optimal_fiber_length, self.pennation_angle_at_optimal)

    @property
    def minimum_fiber_length(self) -> float:
        width = self.fiber_width
        if self.pennation != "fixed_width":
            return width
        shortest = fixed_width_minimum_fiber_length(
            self.optimal_fiber_length, self.pennation_angle_at_optimal, self.maximum_pennation_angle)
        shortest = max(shortest, self.minimum_norm_active_fiber_length * self.optimal_fiber_length)
        if self.significant_minimum:
            shortest = max(shortest, SIGNIFICANT_REAL)
        return max(shortest, width)

    @property
    def minimum_fiber_length_along_tendon(self) -> float:
        width, shortest = self.fiber_width, self.minimum_fiber_length
        return float(np.sqrt(max(shortest * shortest - width * width, 0.0)))

    def clamp_activation(self, activation) -> np.ndarray:
        low, high = self.activation_bounds
        return np.clip(np.asarray(activation, dtype=float), low, high)

    def fiber_force_along_tendon(self, along_tendon, activation):
        """Normalized fiber force along the tendon and its derivative with
        respect to x (1/m), at fiber length along tendon x."""
        width, optimal = self.fiber_width, self.optimal_fiber_length
        fiber_length, cos_pennation = fiber_length_and_cosine(along_tendon, width)
        normalized = fiber_length / optimal
        active, active_slope = self.active_force_length.value_and_derivative(normalized)
        passive, passive_slope = self.passive_force_length.value_and_derivative(normalized)
        scale = activation * self.force_velocity_at_rest
        force = scale * active + passive
        # d l_m / dx = cos(alpha);  d cos(alpha) / dx = w^2 / l_m^3.
        force_slope = (scale * active_slope + passive_slope) * cos_pennation / optimal
        if width == 0:
            cos_slope = 0.0
        else:
            cos_slope = width * width / (fiber_length * fiber_length * fiber_length)
        return force * cos_pennation, force_slope * cos_pennation + force * cos_slope


def _result(mechanics: MuscleMechanics, along_tendon, tendon_length,
            tendon_force, residual, status, tolerance, converged=None) -> EquilibriumResult:
    fiber_length, _, pennation = fiber_geometry(along_tendon, mechanics.fiber_width)
    force = mechanics.max_isometric_force
    residual = residual * force
    return EquilibriumResult(
        normalized_fiber_length=fiber_length / mechanics.optimal_fiber_length,
        fiber_length=fiber_length,
        pennation_angle=pennation,
        tendon_length=tendon_length,
        normalized_tendon_length=tendon_length / mechanics.tendon_slack_length,
        tendon_force=tendon_force * force,
        converged=(np.abs(residual) <= tolerance * force) if converged is None else converged,
        status=status.astype(np.int8),
        residual=residual,
    )


def equilibrate_mechanics(mechanics: MuscleMechanics, musculotendon_length, activation=1.0,
                          tolerance: float = FORCE_TOLERANCE) -> EquilibriumResult:
    """Static equilibrium of ``mechanics`` at each musculotendon length (m).
    ``tolerance`` (fraction of F_iso) is the bracketed solver's; OpenSim's
    iteration (Thelen2003/Millard2012) stops at OpenSim's own tolerance."""
    length = np.atleast_1d(np.asarray(musculotendon_length, dtype=float)).ravel()
    activation = np.broadcast_to(mechanics.clamp_activation(activation), length.shape).astype(float)
    if mechanics.rigid_tendon:
        return _rigid(mechanics, length, activation)
    if mechanics.opensim_iteration is not None:
        return _as_opensim(mechanics, length, activation, tolerance)
    return _compliant(mechanics, length, activation, tolerance)


def _as_opensim(mechanics: MuscleMechanics, length, activation, tolerance) -> EquilibriumResult:
    """OpenSim's iteration; where OpenSim would throw (no convergence away
    from the minimum fiber length) the bracketed solver's equilibrium."""
    finite = np.isfinite(length) & np.isfinite(activation)
    result = opensim_iteration(mechanics, np.where(finite, length, 1.0),
                               np.where(finite, activation, 1.0), mechanics.opensim_iteration)
    fiber_length = result.fiber_length
    along = fiber_length * np.cos(result.pennation_angle)
    tendon_length = length - along
    slack = mechanics.tendon_slack_length
    tendon_force = mechanics.tendon_force_length(tendon_length / slack)
    converged = result.converged & finite
    status = np.full(length.size, Status.OK, dtype=np.int8)
    status[result.at_minimum] = Status.FIBER_AT_MINIMUM
    status[length - slack <= mechanics.minimum_fiber_length_along_tendon] = Status.SLACK_TENDON
    status[~finite] = Status.NO_SOLUTION
    out = EquilibriumResult(
        normalized_fiber_length=np.where(finite, fiber_length / mechanics.optimal_fiber_length, np.nan),
        fiber_length=np.where(finite, fiber_length, np.nan),
        pennation_angle=np.where(finite, result.pennation_angle, np.nan),
        tendon_length=tendon_length,
        normalized_tendon_length=tendon_length / slack,
        tendon_force=tendon_force * mechanics.max_isometric_force,
        converged=converged,
        status=status,
        residual=result.force_error,
    )
    failed = np.flatnonzero(finite & ~result.converged & ~result.at_minimum)
    if failed.size == 0:
        return out
    fallback = _compliant(mechanics, length[failed], activation[failed], tolerance)
    fields = {}
    for field in dataclasses.fields(EquilibriumResult):
        values = np.array(getattr(out, field.name))
        values[failed] = getattr(fallback, field.name)
        fields[field.name] = values
    return EquilibriumResult(**fields)


def equilibrium_fiber_length(mechanics: MuscleMechanics, musculotendon_length, activation=1.0,
                             tolerance: float = FORCE_TOLERANCE):
    """(normalized fiber length, converged) of ``equilibrate_mechanics``, the
    same values, without the forces where they are not needed: a rigid
    tendon's fiber length is geometry (the forces are most of its cost)."""
    if not mechanics.rigid_tendon:
        result = equilibrate_mechanics(mechanics, musculotendon_length, activation, tolerance)
        return result.normalized_fiber_length, result.converged
    length = np.atleast_1d(np.asarray(musculotendon_length, dtype=float)).ravel()
    along, _, _ = _rigid_along(mechanics, length)
    fiber_length, _ = fiber_length_and_cosine(along, mechanics.fiber_width)
    force = mechanics.max_isometric_force
    # _result's test on _rigid's zero residual.
    converged = np.abs(np.zeros_like(length) * force) <= FORCE_TOLERANCE * force
    return fiber_length / mechanics.optimal_fiber_length, converged


def _rigid_along(mechanics: MuscleMechanics, length):
    """A rigid tendon's (fiber length along the tendon, tendon length,
    length beyond the slack length)."""
    slack = mechanics.tendon_slack_length
    raw = length - slack
    if mechanics.pennation == "rigid_tendon_muscle":
        # RigidTendonMuscle::calcMuscleLengthInfo: the tendon is always at its
        # slack length; the fiber length along the tendon is floored at zero.
        along = np.maximum(raw, 0.0)
        tendon_length = np.full_like(length, slack)
    else:
        # Millard2012 (pennation model + minimum fiber length clamp) and
        # DeGrooteFregly2016 (floored at zero here; OpenSim lets cos(alpha) < 0).
        along = np.maximum(raw, mechanics.minimum_fiber_length_along_tendon)
        tendon_length = length - along
    return along, tendon_length, raw


def _rigid(mechanics: MuscleMechanics, length, activation) -> EquilibriumResult:
    along, tendon_length, raw = _rigid_along(mechanics, length)
    force, _ = mechanics.fiber_force_along_tendon(along, activation)
    status = np.where(along > raw, Status.SLACK_TENDON, Status.OK)
    return _result(mechanics, along, tendon_length, force, np.zeros_like(length),
                   status, FORCE_TOLERANCE)


def _compliant(mechanics: MuscleMechanics, length, activation, tolerance) -> EquilibriumResult:
    slack = mechanics.tendon_slack_length
    tendon = mechanics.tendon_force_length
    upper = length - slack  # tendon at its slack length: no tendon force
    lower = np.full_like(length, mechanics.minimum_fiber_length_along_tendon)
    bounded_tendon = np.isfinite(mechanics.maximum_norm_tendon_force)
    if bounded_tendon:
        # DeGrooteFregly2016 searches tendon forces in [0, 5] only.
        longest_tendon = float(tendon.inverse(mechanics.maximum_norm_tendon_force)) * slack
        lower = np.maximum(lower, length - longest_tendon)

    def residual(along, index):
        fiber, fiber_slope = mechanics.fiber_force_along_tendon(along, activation[index])
        tendon_force, tendon_slope = tendon.value_and_derivative((length[index] - along) / slack)
        return fiber - tendon_force, fiber_slope + tendon_slope / slack

    size = length.size
    status = np.full(size, Status.OK, dtype=np.int8)
    along = lower.copy()
    value = np.zeros(size)
    slack_tendon = upper <= lower
    status[slack_tendon] = Status.SLACK_TENDON
    if slack_tendon.any():  # no tendon force: the fiber force is the imbalance
        value[slack_tendon] = mechanics.fiber_force_along_tendon(
            lower[slack_tendon], activation[slack_tendon])[0]
    candidates = np.flatnonzero(~slack_tendon)
    uniform = size >= _WARM_START_POSES and np.ptp(activation) == 0
    grid = _grid_solution(mechanics, length[candidates], activation[0], tolerance) \
        if uniform and candidates.size >= _WARM_START_POSES else None
    # At the minimum fiber length: the fiber force there is fixed and the
    # tendon force grows with the musculotendon length, so (one activation,
    # fixed minimum) only poses up to the grid's last such length need a check.
    check_low = candidates
    if grid is not None and not bounded_tendon:
        check_low = candidates[length[candidates] <= grid.low_check_below]
    r_low, _ = residual(lower[check_low], check_low)
    at_minimum = check_low[r_low >= 0]
    status[at_minimum] = Status.FIBER_AT_MINIMUM
    if bounded_tendon:
        # The bound was the tendon force limit, not the fiber's minimum length.
        beyond = at_minimum[lower[at_minimum] > mechanics.minimum_fiber_length_along_tendon]
        status[beyond] = Status.NO_SOLUTION
    value[check_low] = r_low
    if mechanics.fiber_force_can_be_negative:
        r_high, _ = residual(upper[candidates], candidates)
        is_compressive = (r_high < 0) & (status[candidates] == Status.OK)
        compressive = candidates[is_compressive]
        status[compressive] = Status.NO_SOLUTION
        along[compressive] = upper[compressive]
        value[compressive] = r_high[is_compressive]
    solve = candidates[status[candidates] == Status.OK]
    if solve.size:
        if grid is not None:
            guess = grid.guess(length[solve])
        else:  # the fiber at its optimal length
            width = mechanics.fiber_width
            guess = np.full(solve.size, np.sqrt(max(mechanics.optimal_fiber_length ** 2 - width ** 2, 0.0)))
        along[solve], value[solve], solved = bracketed_newton(
            lambda x, i: residual(x, solve[i]), lower[solve], upper[solve], guess, tolerance)
    converged = (np.abs(value) <= tolerance) & (status != Status.FIBER_AT_MINIMUM) \
        & (status != Status.NO_SOLUTION)
    if solve.size:
        converged[solve] = solved
    tendon_length = length - along
    # A slack tendon carries no force (DeGrooteFregly2016's curve is negative there).
    tendon_force = np.where(tendon_length < slack, 0.0, tendon(tendon_length / slack))
    return _result(mechanics, along, tendon_length, tendon_force, value, status, tolerance,
                   converged)


@dataclass(frozen=True)
class _Grid:
    """Equilibria on a grid of musculotendon lengths (one activation), for
    starting points: cubic Hermite interpolation of x(l_mt) with the slopes
    dx/dl_mt = (f_T'/l_s) / r'(x) from the implicit function theorem."""

    length: np.ndarray
    along: np.ndarray
    slope: np.ndarray
    low_check_below: float

    def guess(self, length):
        grid, along, slope = self.length, self.along, self.slope
        k = np.clip(np.searchsorted(grid, length, side="right") - 1, 0, grid.size - 2)
        h = grid[k + 1] - grid[k]
        t = (length - grid[k]) / h
        t2 = t * t
        t3 = t2 * t
        return ((2 * t3 - 3 * t2 + 1) * along[k] + (t3 - 2 * t2 + t) * h * slope[k]
                + (-2 * t3 + 3 * t2) * along[k + 1] + (t3 - t2) * h * slope[k + 1])


def _grid_solution(mechanics, length, activation, tolerance) -> _Grid:
    grid = np.linspace(length.min(), length.max(), _WARM_START_GRID)
    if grid[-1] <= grid[0]:
        grid = np.array([grid[0], grid[0] + 1e-9])
    grid_activation = np.full(grid.size, activation)
    result = _compliant(mechanics, grid, grid_activation, tolerance)
    along = result.fiber_length_along_tendon
    slack = mechanics.tendon_slack_length
    fiber_slope = mechanics.fiber_force_along_tendon(along, grid_activation)[1]
    tendon_slope = mechanics.tendon_force_length.derivative((grid - along) / slack) / slack
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = np.where(result.status == Status.OK, tendon_slope / (fiber_slope + tendon_slope),
                         np.where(result.status == Status.NO_SOLUTION, 1.0, 0.0))
    slope = np.where(np.isfinite(slope), slope, 0.0)
    low = result.status == Status.FIBER_AT_MINIMUM
    low |= result.status == Status.SLACK_TENDON
    last = np.flatnonzero(low)
    low_check_below = grid[min(last[-1] + 1, grid.size - 1)] if last.size else grid[0]
    return _Grid(grid, along, slope, low_check_below)


def force_balance(mechanics: MuscleMechanics, musculotendon_length, fiber_length, activation=1.0):
    """Force balance of given states (e.g. another program's equilibrium):
    fiber force along the tendon minus tendon force (N), and its derivative
    with respect to the normalized fiber length (N), at fiber lengths (m)
    no shorter than the fiber width. Rigid tendons balance by construction
    (zeros)."""
    length = np.atleast_1d(np.asarray(musculotendon_length, dtype=float)).ravel()
    fiber_length = np.broadcast_to(np.asarray(fiber_length, dtype=float), length.shape)
    activation = np.broadcast_to(mechanics.clamp_activation(activation), length.shape)
    if mechanics.rigid_tendon:
        return np.zeros_like(length), np.zeros_like(length)
    width = mechanics.fiber_width
    along = np.sqrt(np.maximum(fiber_length * fiber_length - width * width, 0.0))
    fiber, fiber_slope = mechanics.fiber_force_along_tendon(along, activation)
    slack = mechanics.tendon_slack_length
    tendon, tendon_slope = mechanics.tendon_force_length.value_and_derivative((length - along) / slack)
    with np.errstate(divide="ignore", invalid="ignore"):
        # dx / d(l_m / l_o) = l_o / cos(alpha)
        to_normalized = np.where(along > 0, mechanics.optimal_fiber_length * fiber_length / along, np.inf)
    force = mechanics.max_isometric_force
    return (fiber - tendon) * force, (fiber_slope + tendon_slope / slack) * to_normalized * force
