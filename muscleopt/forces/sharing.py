"""Muscle forces by minimal activation, per frame of a motion.

As OpenSim 4.6's StaticOptimization with use_muscle_physiology
(StaticOptimization.cpp, StaticOptimizationTarget.cpp):

* Each muscle's force is linear in its activation, F_i = a_i * F1_i, with
  F1_i its force per unit activation along the tendon
  (Muscle.calcInextensibleTendonActiveFiberForce(s, 1.0), computed once per
  frame in prepareToOptimize): rigid tendon at its slack length, fiber length
  from the fixed-width pennation model, fiber velocity = path lengthening
  speed * cos(alpha), F1 = F_iso * f_L(l~m) * f_V(v~m) * cos(alpha) with
  Thelen's force-velocity multiplier at activation 1.
* Passive fiber force is excluded: StaticOptimization overrides each
  muscle's whole actuation with a_i * F1_i (overrideActuation), so the
  passive curve never acts; the force reported is that override, a_i * F1_i.
* The constraint is on the accelerations of the unconstrained coordinates
  (neither locked nor a coupler's dependent); with every actuation linear in
  a (USE_LINEAR_CONSTRAINT_MATRIX) that is the moment balance
  sum_i r_ij F1_i a_i = tau_j with tau the inverse-dynamics moments.
* Bounds: each actuator's control limits, min_control..max_control (for
  Thelen2003Muscle min_control defaults to minimum_activation, 0.01).
* Objective: sum |a_i|^p (activation_exponent, default 2).

Units: metres, seconds, newtons, N m for moments.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muscleopt.errors import UnsupportedError
from muscleopt.kinematics.motion import CoordinateTrajectories
from muscleopt.kinematics.skeleton import Skeleton
from muscleopt.mechanics.muscles import mechanics_of
from muscleopt.mechanics.pennation import fiber_length_and_cosine
from muscleopt.mechanics.properties import number
from muscleopt.paths.length import musculotendon_lengths
from muscleopt.paths.moment_arms import independent_coordinates, moment_arms

CRITERIA = ("activation-squared", "activation")
# A frame whose moments the bounded muscles cannot reach by more than this
# (N m, or N for a translational coordinate) is reported infeasible.
FEASIBILITY_TOLERANCE = 1e-6


@dataclass(frozen=True)
class MuscleCapacities:
    """What the optimizer needs per frame, for all frames at once.

    ``moment_arms`` (F, M, C) about the unconstrained ``coordinates``;
    ``force_per_activation`` (F, M) the tendon force at activation 1 (N);
    ``minimum_activation``/``maximum_activation`` (M,) the control limits;
    ``lengthening_speed`` (F, M) of the path (m/s)."""

    time: np.ndarray
    muscles: tuple[str, ...]
    coordinates: tuple[str, ...]
    moment_arms: np.ndarray
    force_per_activation: np.ndarray
    lengthening_speed: np.ndarray
    minimum_activation: np.ndarray
    maximum_activation: np.ndarray

    def moment_matrix(self) -> np.ndarray:
        """(F, C, M): the moment about each coordinate per unit activation."""
        return np.einsum("fmc,fm->fcm", self.moment_arms, self.force_per_activation)


@dataclass(frozen=True)
class ForceSharing:
    """Per frame: ``activations`` and ``forces`` (F, M) of ``muscles``, the
    ``moments`` (F, C) required and the ``missing_moment`` (F, C) the bounded
    muscles could not produce (0 where feasible); ``status`` (F,) is the
    solver's word per frame ("optimal", or HiGHS's status message);
    ``feasible`` (F,) bool; ``moment_arms`` (F, M, C) of the muscles about
    ``coordinates`` (m)."""

    time: np.ndarray
    muscles: tuple[str, ...]
    coordinates: tuple[str, ...]
    criterion: str
    exponent: float
    activations: np.ndarray
    forces: np.ndarray
    moments: np.ndarray
    missing_moment: np.ndarray
    status: tuple[str, ...]
    feasible: np.ndarray
    moment_arms: np.ndarray | None = None

    @property
    def infeasible_frames(self) -> np.ndarray:
        return np.flatnonzero(~self.feasible)

    def missing_mask(self) -> np.ndarray:
        """(F, C) bool: where a frame misses a moment beyond the feasibility
        tolerance (the bounded least-squares round-off elsewhere is not a
        missing moment)."""
        scale = np.maximum(1.0, np.abs(self.moments).max(axis=1, initial=0.0))[:, None]
        return ~self.feasible[:, None] & (np.abs(self.missing_moment)
                                           > FEASIBILITY_TOLERANCE * scale)


def thelen_force_velocity(normalized_velocity, activation=1.0, af: float = 0.25,
                          flen: float = 1.4, threshold: float = 0.95) -> np.ndarray:
    """Thelen2003Muscle's force-velocity multiplier f_V for a normalized fiber
    velocity v / (l_o v_max) (lengthening positive): the exact inverse of its
    calcdlceN (Thelen 2003 eq. 6-7 with OpenSim's linear extrapolation past
    fv_linear_extrap_threshold * Flen and below 0), which calcfvInv solves by
    Newton's method to 1e-6. f_V does not depend on f_L: calcdlceN's
    a f_L factors cancel."""
    v = np.asarray(normalized_velocity, dtype=float)
    k = 0.25 + 0.75 * np.asarray(activation, dtype=float)
    c = (2.0 + 2.0 / af) / (flen - 1.0)
    f0 = threshold * flen
    v0 = k * (f0 - 1.0) / (c * (flen - f0))  # last velocity on Thelen's eccentric curve
    slope = k * (flen - 1.0) / (c * (flen - f0) ** 2)  # dv/df there
    with np.errstate(divide="ignore", invalid="ignore"):
        concentric = (k + v) / (k - v / af)
        eccentric = (k + c * flen * v) / (k + c * v)
        extrapolated = f0 + (v - v0) / slope
    return np.select([v <= -k, v <= 0.0, v < v0], [np.zeros_like(v), concentric, eccentric],
                     extrapolated)


def unconstrained_coordinates(skeleton: Skeleton) -> tuple[str, ...]:
    """The coordinates StaticOptimization constrains: independent, not locked."""
    model = skeleton.model
    return tuple(c for c in independent_coordinates(skeleton) if not model.coordinates[c].locked)


def muscle_capacities(skeleton: Skeleton, trajectories: CoordinateTrajectories,
                      muscles=None) -> MuscleCapacities:
    """Moment arms, lengthening speeds and force per unit activation of
    ``muscles`` (default all) at every frame of ``trajectories``."""
    model = skeleton.model
    names = tuple(model.muscles if muscles is None else muscles)
    for name in names:
        if model.muscles[name].type != "Thelen2003Muscle":
            raise UnsupportedError(f"muscle {name}: force sharing supports Thelen2003Muscle only "
                                   f"for now, not {model.muscles[name].type}")
    order = [trajectories.coordinates.index(c) for c in skeleton.coordinate_names]
    values = trajectories.values[:, order]
    speeds = trajectories.speeds[:, order]
    about = independent_coordinates(skeleton)
    arms = moment_arms(skeleton, values, names, about)
    # dl/dt = sum_j (dl/dq_j) qdot_j = -sum_j r_j qdot_j over independent
    # coordinates (couplers are inside r).
    independent_speeds = speeds[:, [skeleton.coordinate_names.index(c) for c in about]]
    lengthening = -np.einsum("fmc,fc->fm", arms.values, independent_speeds)
    lengths = musculotendon_lengths(skeleton, values, names)
    force = np.empty_like(lengthening)
    minimum = np.empty(len(names))
    maximum = np.empty(len(names))
    for m, name in enumerate(names):
        muscle = model.muscles[name]
        p = muscle.properties
        mechanics = mechanics_of(muscle)
        fiber, cos_pennation = fiber_length_and_cosine(lengths[name] - muscle.tendon_slack_length,
                                                       mechanics.fiber_width)
        shortest = mechanics.minimum_fiber_length
        normalized_length = np.maximum(fiber, shortest) / muscle.optimal_fiber_length
        normalized_velocity = (lengthening[:, m] * cos_pennation
                               / (muscle.optimal_fiber_length * muscle.max_contraction_velocity))
        velocity_factor = thelen_force_velocity(normalized_velocity, 1.0, number(p, "Af", 0.25),
                                                number(p, "Flen", 1.4),
                                                number(p, "fv_linear_extrap_threshold", 0.95))
        active = muscle.max_isometric_force * mechanics.active_force_length(normalized_length)
        force[:, m] = np.where(fiber > shortest, active * velocity_factor * cos_pennation, 0.0)
        minimum[m] = number(p, "min_control", number(p, "minimum_activation", 0.01))
        maximum[m] = number(p, "max_control", 1.0)
    columns = [about.index(c) for c in unconstrained_coordinates(skeleton)]
    return MuscleCapacities(trajectories.time, names, tuple(about[c] for c in columns),
                            arms.values[:, :, columns], force, lengthening, minimum, maximum)


def share_forces(capacities: MuscleCapacities, moments: np.ndarray,
                 criterion: str = "activation-squared", exponent: float = 2.0) -> ForceSharing:
    """Activations and forces at every frame. ``moments`` (F, C): the
    inverse-dynamics moments of ``capacities.coordinates``. ``criterion``
    "activation-squared" minimizes sum a^exponent (a QP for 2, solved exactly
    by an active-set refinement of SLSQP's answer), "activation" sum a (an
    LP, HiGHS). A frame the muscles cannot balance is solved in the
    bounded least-squares sense and reported with its missing moment."""
    from scipy.optimize import linprog, lsq_linear, minimize  # slow import, kept off start-up

    if criterion not in CRITERIA:
        raise ValueError(f"criterion {criterion!r}: one of {', '.join(CRITERIA)}")
    matrix = capacities.moment_matrix()
    moments = np.asarray(moments, dtype=float)
    frames, muscles = capacities.force_per_activation.shape
    low, high = capacities.minimum_activation, capacities.maximum_activation
    bounds = list(zip(low, high))
    activations = np.empty((frames, muscles))
    missing = np.zeros_like(moments)
    status: list[str] = []
    feasible = np.ones(frames, dtype=bool)
    guess = np.clip(np.zeros(muscles), low, high)
    for f in range(frames):
        A, tau = matrix[f], moments[f]
        scale = max(1.0, np.abs(tau).max())
        reachable = lsq_linear(A, tau, bounds=(low, high), method="bvls", tol=1e-14)
        gap = tau - A @ reachable.x
        if np.abs(gap).max() > FEASIBILITY_TOLERANCE * scale:
            feasible[f] = False
            missing[f] = gap
            activations[f] = reachable.x
            status.append("infeasible")
            continue
        if criterion == "activation":
            result = linprog(np.ones(muscles), A_eq=A, b_eq=tau, bounds=bounds, method="highs")
            status.append(result.message if result.status else "optimal")
            if result.status != 0:
                feasible[f] = False
                activations[f] = reachable.x
                missing[f] = gap
                continue
            activations[f] = result.x
        else:
            result = minimize(lambda a: np.sum(np.abs(a) ** exponent), guess,
                              jac=lambda a: exponent * np.sign(a) * np.abs(a) ** (exponent - 1.0),
                              method="SLSQP", bounds=bounds,
                              constraints=[{"type": "eq", "fun": lambda a: A @ a - tau,
                                            "jac": lambda a: A}],
                              options={"ftol": 1e-15, "maxiter": 500})
            solution = result.x
            if exponent == 2.0:
                solution = _least_norm_active_set(A, tau, low, high, solution)
            activations[f] = solution
            status.append("optimal" if result.success else str(result.message))
            guess = solution
    forces = activations * capacities.force_per_activation
    return ForceSharing(capacities.time, capacities.muscles, capacities.coordinates, criterion,
                        1.0 if criterion == "activation" else exponent, activations, forces,
                        moments, missing, tuple(status), feasible,
                        moment_arms=capacities.moment_arms)


def _least_norm_active_set(A, tau, low, high, start, iterations: int = 50) -> np.ndarray:
    """min |a|^2 subject to A a = tau, low <= a <= high, exactly (KKT of the
    free muscles solved directly), from an approximate solution ``start``:
    a primal-dual active-set method whose first guess of the bound set is
    ``start``'s."""
    tolerance = 1e-9
    at_low = start <= low + tolerance
    at_high = start >= high - tolerance
    for _ in range(iterations):
        fixed = at_low | at_high
        a = np.where(at_low, low, np.where(at_high, high, 0.0))
        free = ~fixed
        Af = A[:, free]
        rhs = tau - A[:, fixed] @ a[fixed]
        # a_free = Af^T lambda with Af Af^T lambda = rhs (least norm).
        multipliers, *_ = np.linalg.lstsq(Af @ Af.T, rhs, rcond=None)
        a[free] = Af.T @ multipliers
        # Bound multipliers of the fixed ones: gradient 2a - A^T lambda' ...
        # with objective |a|^2/2, stationarity a = A^T lambda + mu.
        mu = a - A.T @ multipliers
        release = (at_low & (mu < -tolerance)) | (at_high & (mu > tolerance))
        violate_low = free & (a < low - tolerance)
        violate_high = free & (a > high + tolerance)
        if not (release.any() or violate_low.any() or violate_high.any()):
            return np.clip(a, low, high)
        at_low = (at_low & ~release) | violate_low
        at_high = (at_high & ~release) | violate_high
    return start
