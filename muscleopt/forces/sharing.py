"""Muscle forces by minimal activation, per frame of a motion.

As OpenSim 4.6's StaticOptimization with use_muscle_physiology
(StaticOptimization.cpp, StaticOptimizationTarget.cpp):

* Each muscle's force is linear in its activation, F_i = a_i * F1_i, with
  F1_i its force per unit activation along the tendon
  (Muscle.calcInextensibleTendonActiveFiberForce(s, 1.0), computed once per
  frame in prepareToOptimize): rigid tendon at its slack length, each type's
  rule registered with the muscle type (muscleopt.mechanics.
  inextensible_tendon). With use_muscle_physiology false, F1_i = F_iso.
* Passive fiber force is excluded: StaticOptimization overrides each
  muscle's whole actuation with a_i * F1_i (overrideActuation), so the
  passive curve never acts; the force reported is that override, a_i * F1_i.
  ``passive=True`` adds it as Kaufman et al. (1991) do: a known force per
  frame, its moments taken off the right-hand side, reported in the force.
* The constraint is on the accelerations of the unconstrained coordinates
  (neither locked nor a coupler's dependent); with every actuation linear in
  a (USE_LINEAR_CONSTRAINT_MATRIX) that is the moment balance
  sum_i r_ij F1_i a_i = tau_j with tau the inverse-dynamics moments.
* Bounds: each actuator's control limits, min_control..max_control
  (defaults 0..1; Thelen2003 and Millard2012 construct min_control at their
  default minimum_activation, 0.01, whatever the file's minimum_activation).
* Couplers: a dependent coordinate moves as its constraint makes it
  (q_d = f(q), qdot_d = f' qdot, qddot_d = f' qddot + f'' qdot^2), and the
  moment balance of an independent coordinate j carries the dependent ones'
  inverse-dynamics forces through the coupling, tau_j + sum_d (dq_d/dq_j)
  tau_d, as the constraint forces transmit them (coupled_motion,
  unconstrained_moments).
* Objective: sum |a_i|^p (activation_exponent, default 2).

Units: metres, seconds, newtons, N m for moments.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muscleopt.errors import UnsupportedError
from muscleopt.kinematics.motion import CoordinateTrajectories
from muscleopt.kinematics.skeleton import Skeleton
from muscleopt.mechanics.inextensible_tendon import thelen_force_velocity  # noqa: F401 (API)
from muscleopt.mechanics.muscles import MUSCLE_TYPE_REGISTRY, mechanics_of, muscle_type
from muscleopt.mechanics.properties import number
from muscleopt.paths.moment_arms import (apply_couplers, coordinate_coupling,
                                        independent_coordinates, moment_arms)

CRITERIA = ("activation-squared", "activation")
# A frame whose moments the bounded muscles cannot reach by more than this
# (N m, or N for a translational coordinate) is reported infeasible.
FEASIBILITY_TOLERANCE = 1e-6
# Muscle types force sharing computes (each registers its rigid-tendon forces).
SHARING_TYPES = tuple(t.name for t in MUSCLE_TYPE_REGISTRY
                      if t.build is not None and t.inextensible_tendon is not None)


@dataclass(frozen=True)
class MuscleCapacities:
    """What the optimizer needs per frame, for all frames at once.

    ``moment_arms`` (F, M, C) about the unconstrained ``coordinates``;
    ``force_per_activation`` (F, M) the tendon force at activation 1 (N;
    F_iso without ``use_muscle_physiology``); ``passive_force`` (F, M) the
    passive fiber force along the rigid tendon (N);
    ``minimum_activation``/``maximum_activation`` (M,) the control limits;
    ``lengthening_speed`` (F, M) of the path (m/s)."""

    time: np.ndarray
    muscles: tuple[str, ...]
    coordinates: tuple[str, ...]
    moment_arms: np.ndarray
    force_per_activation: np.ndarray
    passive_force: np.ndarray
    lengthening_speed: np.ndarray
    minimum_activation: np.ndarray
    maximum_activation: np.ndarray
    use_muscle_physiology: bool = True

    def moment_matrix(self) -> np.ndarray:
        """(F, C, M): the moment about each coordinate per unit activation."""
        return np.einsum("fmc,fm->fcm", self.moment_arms, self.force_per_activation)

    def passive_moments(self) -> np.ndarray:
        """(F, C): the moments of the passive forces."""
        return np.einsum("fmc,fm->fc", self.moment_arms, self.passive_force)


@dataclass(frozen=True)
class ForceSharing:
    """Per frame: ``activations`` and ``forces`` (F, M) of ``muscles`` (the
    tendon force: a F1, plus the passive force when ``passive``), the
    ``moments`` (F, C) required and the ``missing_moment`` (F, C) the bounded
    muscles could not produce (0 where feasible); ``passive_forces`` (F, M)
    the passive part of ``forces`` (zero without ``passive``); ``status``
    (F,) is the solver's word per frame ("optimal", or HiGHS's status
    message); ``feasible`` (F,) bool; ``moment_arms`` (F, M, C) of the
    muscles about ``coordinates`` (m); ``actuators``: the names of
    ``muscles`` that are actuators (their "activations" are controls, their
    forces control · optimal force)."""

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
    passive_forces: np.ndarray | None = None
    passive: bool = False
    moment_arms: np.ndarray | None = None
    actuators: tuple[str, ...] = ()  # the names among ``muscles`` that are actuators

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


def unconstrained_coordinates(skeleton: Skeleton) -> tuple[str, ...]:
    """The coordinates StaticOptimization constrains: independent, not locked."""
    model = skeleton.model
    return tuple(c for c in independent_coordinates(skeleton) if not model.coordinates[c].locked)


# Coupler derivatives by central differences: first-order step (rad or m),
# and the displacement of the second-order (directional) difference.
_COUPLING_STEP = 1e-6
_CURVATURE_STEP = 1e-4


def _coupling(skeleton: Skeleton, values: np.ndarray) -> np.ndarray:
    """(F, n, n): d q_k / d q_j of the couplers at each frame (identity on
    the independent coordinates, zero columns for dependent ones)."""
    names = skeleton.coordinate_names
    frames, n = values.shape
    jacobian = np.zeros((frames, n, n))
    independent = independent_coordinates(skeleton)
    columns = [names.index(c) for c in independent]
    jacobian[:, :, columns] = np.moveaxis(
        coordinate_coupling(skeleton, values, independent, _COUPLING_STEP), 0, 2)
    return jacobian


def coupled_motion(skeleton: Skeleton, values, speeds, accelerations):
    """Values, speeds and accelerations (F, n, skeleton order) with every
    coupler's dependent coordinate as the constraint moves it."""
    values, speeds, accelerations = (np.asarray(x, dtype=float) for x in
                                     (values, speeds, accelerations))
    if not skeleton.model.couplers:
        return values, speeds, accelerations
    dependent = [skeleton.coordinate_names.index(c.dependent) for c in skeleton.model.couplers]
    free = np.ones(values.shape[1], dtype=bool)
    free[dependent] = False
    u = np.where(free, speeds, 0.0)
    q = apply_couplers(skeleton, values)
    jacobian = _coupling(skeleton, q)
    # d^2/ds^2 of the couplers along the speeds: the f'' qdot^2 term.
    size = np.maximum(np.abs(u).max(axis=1, keepdims=True), 1e-300)
    h = _CURVATURE_STEP / size
    curvature = (apply_couplers(skeleton, q + h * u) - 2.0 * q
                 + apply_couplers(skeleton, q - h * u)) / (h * h)
    curvature = np.where(np.abs(u).max(axis=1, keepdims=True) > 0, curvature, 0.0)
    qdot = np.einsum("fkj,fj->fk", jacobian, u)
    qddot = np.einsum("fkj,fj->fk", jacobian, np.where(free, accelerations, 0.0))
    qddot[:, dependent] += curvature[:, dependent]
    qdot[:, free] = speeds[:, free]
    qddot[:, free] = accelerations[:, free]
    return q, qdot, qddot


def unconstrained_moments(skeleton: Skeleton, values, generalized_forces: np.ndarray,
                          coordinates) -> np.ndarray:
    """(..., F, C): the moments ``coordinates`` (independent ones) must
    balance, tau_j + sum_d (dq_d/dq_j) tau_d, from the inverse-dynamics
    generalized forces (..., F, n, skeleton order) at ``values`` (F, n)."""
    columns = [skeleton.coordinate_names.index(c) for c in coordinates]
    forces = np.asarray(generalized_forces, dtype=float)
    if not skeleton.model.couplers:
        return forces[..., columns]
    jacobian = _coupling(skeleton, apply_couplers(skeleton, np.asarray(values, dtype=float)))
    return np.einsum("fkj,...fk->...fj", jacobian, forces)[..., columns]


def control_limits(model, names) -> tuple[np.ndarray, np.ndarray]:
    """(M,) min_control and max_control of the muscles ``names`` as OpenSim
    4.6 loads them: the file's, else the class's default (Muscle: 0 and 1;
    Thelen2003, Millard2012: min 0.01). Muscle::updateFromXMLNode drops an
    old .osim file's (version < 30513) min_control of 0 and max_control of 1
    (mistakes of earlier versions), so the defaults apply there."""
    minimum = np.empty(len(names))
    maximum = np.empty(len(names))
    old = model.format.startswith("osim") and model.version < 30513
    for m, name in enumerate(names):
        muscle = model.muscles[name]
        default = muscle_type(muscle.type).minimum_control
        minimum[m] = number(muscle.properties, "min_control", default)
        if old and minimum[m] == 0.0:
            minimum[m] = default
        maximum[m] = number(muscle.properties, "max_control", 1.0)
    return minimum, maximum


def muscle_capacities(skeleton: Skeleton, trajectories: CoordinateTrajectories,
                      muscles=None, use_muscle_physiology: bool = True) -> MuscleCapacities:
    """Moment arms, lengthening speeds, force per unit activation and passive
    force of ``muscles`` (default all) at every frame of ``trajectories``.
    Without ``use_muscle_physiology`` a muscle is an ideal force generator,
    F1 = F_iso (OpenSim's use_muscle_physiology false)."""
    model = skeleton.model
    names = tuple(model.muscles if muscles is None else muscles)
    rules = []
    for name in names:
        muscle = model.muscles[name]
        registered = muscle_type(muscle.type)
        if registered is None or registered.inextensible_tendon is None:
            source = muscle.source
            raise UnsupportedError(f"muscle {name}: force sharing does not support "
                                   f"{muscle.type} (supported: {', '.join(SHARING_TYPES)})",
                                   source.file, source.line, source.element)
        rules.append(registered)
    order = [trajectories.coordinates.index(c) for c in skeleton.coordinate_names]
    values = trajectories.values[:, order]
    speeds = trajectories.speeds[:, order]
    about = independent_coordinates(skeleton)
    arms = moment_arms(skeleton, values, names, about)
    # dl/dt = sum_j (dl/dq_j) qdot_j = -sum_j r_j qdot_j over independent
    # coordinates (couplers are inside r).
    independent_speeds = speeds[:, [skeleton.coordinate_names.index(c) for c in about]]
    lengthening = -np.einsum("fmc,fc->fm", arms.values, independent_speeds)
    lengths = dict(zip(names, arms.lengths.T))  # the moment arms' paths give them
    force = np.empty_like(lengthening)
    passive = np.empty_like(lengthening)
    minimum, maximum = control_limits(model, names)
    for m, (name, registered) in enumerate(zip(names, rules)):
        muscle = model.muscles[name]
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            forces = registered.inextensible_tendon(muscle, mechanics_of(muscle), lengths[name],
                                                    lengthening[:, m])
        force[:, m] = forces.active if use_muscle_physiology else muscle.max_isometric_force
        passive[:, m] = forces.passive
    columns = [about.index(c) for c in unconstrained_coordinates(skeleton)]
    return MuscleCapacities(trajectories.time, names, tuple(about[c] for c in columns),
                            arms.values[:, :, columns], force, passive, lengthening, minimum,
                            maximum, use_muscle_physiology)


def share_forces(capacities: MuscleCapacities, moments: np.ndarray,
                 criterion: str = "activation-squared", exponent: float = 2.0,
                 passive: bool = False) -> ForceSharing:
    """Activations and forces at every frame. ``moments`` (F, C): the
    inverse-dynamics moments of ``capacities.coordinates``. ``criterion``
    "activation-squared" minimizes sum a^exponent (a QP for 2, solved exactly
    for all frames at once by an active-set method; SLSQP for a frame where
    that does not settle and for other exponents), "activation" sum a (an
    LP, HiGHS). A frame the muscles cannot balance is solved in the
    bounded least-squares sense and reported with its missing moment.
    ``passive`` (Kaufman et al. 1991): each muscle's passive force acts too,
    a known force per frame whose moments leave the active part less to
    produce; OpenSim never includes it."""
    if criterion not in CRITERIA:
        raise ValueError(f"criterion {criterion!r}: one of {', '.join(CRITERIA)}")
    matrix = capacities.moment_matrix()
    moments = np.asarray(moments, dtype=float)
    passive_forces = (capacities.passive_force if passive
                      else np.zeros_like(capacities.passive_force))
    active_moments = moments - capacities.passive_moments() if passive else moments
    frames, muscles = capacities.force_per_activation.shape
    low, high = capacities.minimum_activation, capacities.maximum_activation
    activations = np.empty((frames, muscles))
    missing = np.zeros_like(moments)
    status = ["optimal"] * frames
    feasible = np.ones(frames, dtype=bool)
    solved = np.zeros(frames, dtype=bool)
    if criterion == "activation-squared" and exponent == 2.0:
        activations, solved = least_norm_activations(matrix, active_moments, low, high)
        if not solved.all() and solved.any():
            # A second try from the nearest earlier settled frame's bound set.
            earlier = np.maximum.accumulate(np.where(solved, np.arange(frames), 0))
            retry = np.flatnonzero(~solved)
            again, settled = least_norm_activations(matrix[retry], active_moments[retry],
                                                    low, high, activations[earlier[retry]])
            activations[retry[settled]] = again[settled]
            solved[retry[settled]] = True
    for f, solution, gap, word in _share_per_frame(matrix, active_moments, low, high, criterion,
                                                   exponent, np.flatnonzero(~solved)):
        activations[f], status[f] = solution, word
        if gap is not None:  # the bounded muscles cannot produce the moments
            feasible[f], missing[f] = False, gap
    forces = activations * capacities.force_per_activation + passive_forces
    return ForceSharing(capacities.time, capacities.muscles, capacities.coordinates, criterion,
                        1.0 if criterion == "activation" else exponent, activations, forces,
                        moments, missing, tuple(status), feasible, passive_forces, passive,
                        moment_arms=capacities.moment_arms)


def _share_per_frame(matrix, moments, low, high, criterion, exponent, frames):
    """The frames the batched QP left (every frame of the LP and of p != 2),
    one at a time: (frame, activations, missing moment or None, status). A
    bounded least squares decides whether the moments are reachable, then
    HiGHS or SLSQP (warm-started at the previous frame's answer, refined to
    the exact QP optimum when p = 2)."""
    if len(frames) == 0:
        return
    from scipy.optimize import linprog, lsq_linear, minimize  # slow import, kept off start-up

    muscles = matrix.shape[2]
    bounds = list(zip(low, high))
    guess = None
    for f in frames:
        A, tau = matrix[f], moments[f]
        scale = max(1.0, np.abs(tau).max())
        reachable = lsq_linear(A, tau, bounds=(low, high), method="bvls", tol=1e-14)
        gap = tau - A @ reachable.x
        if np.abs(gap).max() > FEASIBILITY_TOLERANCE * scale:
            yield f, reachable.x, gap, "infeasible"
            continue
        if criterion == "activation":
            result = linprog(np.ones(muscles), A_eq=A, b_eq=tau, bounds=bounds, method="highs")
            if result.status != 0:
                yield f, reachable.x, gap, result.message
            else:
                yield f, result.x, None, "optimal"
            continue
        if guess is None:  # the least-norm activations, clipped
            guess = np.clip(np.linalg.lstsq(A, tau, rcond=None)[0], low, high)
        result = minimize(lambda a: np.sum(np.abs(a) ** exponent), guess,
                          jac=lambda a: exponent * np.sign(a) * np.abs(a) ** (exponent - 1.0),
                          method="SLSQP", bounds=bounds,
                          constraints=[{"type": "eq", "fun": lambda a: A @ a - tau,
                                        "jac": lambda a: A}],
                          options={"ftol": 1e-15, "maxiter": 500})
        solution = result.x
        if exponent == 2.0:
            exact, settled = least_norm_activations(A[None], tau[None], low, high,
                                                    solution[None])
            solution = exact[0] if settled[0] else solution
        message = "optimal" if result.success else str(result.message)
        # SLSQP often ends on "Positive directional derivative for
        # linesearch" at ftol 1e-15 although it is at the optimum: the
        # KKT conditions decide.
        optimal = _first_order_optimal(A, tau, low, high, solution, exponent)
        yield f, solution, None, ("optimal" if optimal else
                                  (message if message != "optimal" else "not optimal"))
        guess = solution


def _first_order_optimal(A, tau, low, high, a, exponent, tolerance: float = 1e-6) -> bool:
    """The KKT conditions of min sum |a|^p, A a = tau, low <= a <= high at
    ``a``: moments met, the gradient of the free activations in the row space
    of A, and no bound activation that would gain by leaving its bound
    (relative to the largest gradient)."""
    scale = max(1.0, np.abs(tau).max())
    if np.abs(A @ a - tau).max() > FEASIBILITY_TOLERANCE * scale:
        return False
    gradient = exponent * np.sign(a) * np.abs(a) ** (exponent - 1.0)
    size = max(np.abs(gradient).max(), 1e-12)
    at_low, at_high = a <= low + 1e-9, a >= high - 1e-9
    free = ~(at_low | at_high)
    multipliers, *_ = np.linalg.lstsq(A[:, free].T, gradient[free], rcond=None)
    bound = gradient - A.T @ multipliers  # the bound multipliers
    return bool(np.all(np.abs(bound[free]) <= tolerance * size)
                and np.all(bound[at_low & ~at_high] >= -tolerance * size)
                and np.all(bound[at_high & ~at_low] <= tolerance * size))


def least_norm_activations(matrix: np.ndarray, moments: np.ndarray, low: np.ndarray,
                           high: np.ndarray, start: np.ndarray | None = None,
                           iterations: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """min |a|^2 subject to A a = tau, low <= a <= high, exactly, for every
    frame at once: ``matrix`` (F, C, M), ``moments`` (F, C), bounds (M,).
    A primal-dual active-set method: on the free activations the KKT system
    is solved directly (a_free = A_f^T lambda, A_f A_f^T lambda = rhs, the
    least-norm answer), then bounds the answer breaks are fixed and fixed
    ones whose multiplier has the wrong sign released, until no frame
    changes. The first bound set is ``start``'s (F, M), else that of the
    unbounded least-norm activations (a start that leaves the moments
    unreachable gets one restart from there). Returns (activations (F, M), solved
    (F,) bool): solved where the set settled with the moments met; elsewhere
    (an unreachable frame, or a set that cycles) the activations are not an
    answer."""
    matrix = np.asarray(matrix, dtype=float)
    moments = np.asarray(moments, dtype=float)
    frames, _, muscles = matrix.shape
    tolerance = 1e-9
    scale = np.maximum(1.0, np.abs(moments).max(axis=1, initial=0.0))

    def unbounded_sets(rows):
        """The bounds the unbounded least-norm activations break."""
        unbounded = np.einsum("fcm,fc->fm", matrix[rows],
                              _least_norm_multipliers(matrix[rows], moments[rows]))
        return unbounded < low, unbounded > high

    if start is None:
        at_low, at_high = unbounded_sets(slice(None))
        restarted = np.ones(frames, dtype=bool)
    else:
        at_low, at_high = start <= low + tolerance, start >= high - tolerance
        restarted = np.zeros(frames, dtype=bool)
    activations = np.zeros((frames, muscles))
    solved = np.zeros(frames, dtype=bool)
    pending = np.arange(frames)
    for _ in range(iterations):
        if pending.size == 0:
            break
        A, low_set, high_set = matrix[pending], at_low[pending], at_high[pending]
        free = ~(low_set | high_set)
        fixed = np.where(low_set, low, np.where(high_set, high, 0.0))
        rhs = moments[pending] - np.einsum("fcm,fm->fc", A, fixed)
        multipliers = _least_norm_multipliers(A * free[:, None, :], rhs)
        reaction = np.einsum("fcm,fc->fm", A, multipliers)  # A^T lambda
        a = np.where(free, reaction, fixed)
        # Stationarity a = A^T lambda + mu: mu >= 0 at a lower bound, <= 0 at
        # an upper one, else that bound is released.
        mu = a - reaction
        release = (low_set & (mu < -tolerance)) | (high_set & (mu > tolerance))
        violate_low = free & (a < low - tolerance)
        violate_high = free & (a > high + tolerance)
        at_low[pending] = (low_set & ~release) | violate_low
        at_high[pending] = (high_set & ~release) | violate_high
        done = ~(release | violate_low | violate_high).any(axis=1)
        # A bound set that leaves the moments unreachable is no answer: from a
        # start whose fixed activations cannot balance the frame, the
        # multipliers say nothing; try once more from the unbounded answer.
        gap = np.abs(np.einsum("fcm,fm->fc", A, a) - moments[pending]).max(axis=1, initial=0.0)
        retry = done & (gap > FEASIBILITY_TOLERANCE * scale[pending]) & ~restarted[pending]
        if retry.any():
            rows = pending[retry]
            at_low[rows], at_high[rows] = unbounded_sets(rows)
            restarted[rows] = True
            done &= ~retry
        met = done & (gap <= FEASIBILITY_TOLERANCE * scale[pending])
        activations[pending[met]] = np.clip(a[met], low, high)
        solved[pending[met]] = True
        pending = pending[~done]
    return activations, solved


def _least_norm_multipliers(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """(F, C): lambda with (A A^T) lambda = rhs per frame, in the least-squares
    sense where A A^T is singular (a coordinate no free activation reaches)."""
    gram = matrix @ np.swapaxes(matrix, 1, 2)
    return np.einsum("fij,fj->fi", np.linalg.pinv(gram, hermitian=True), rhs)
