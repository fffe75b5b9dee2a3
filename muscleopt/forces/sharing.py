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
* Objective: sum |x_i|^p over every unknown, muscle activations and
  actuator controls alike, |x| for a control that may be negative
  (StaticOptimizationTarget::objectiveFunc; activation_exponent p,
  default 2, any p > 0). Each frame carries a certificate: the
  objective, the duality gap at its multipliers and the KKT residual.

Units: metres, seconds, newtons, N m for moments.
"""
from __future__ import annotations

import math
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
    # The certificate per frame (ActivationSolution): sum |x|^p, duality gap,
    # KKT residual, max |A x - tau|.
    objective: np.ndarray | None = None
    duality_gap: np.ndarray | None = None
    kkt_residual: np.ndarray | None = None
    moment_residual: np.ndarray | None = None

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


def check_exponent(exponent) -> float:
    """The activation exponent p as a float: finite and positive (OpenSim's
    objective sum |x|^p is defined for any such p)."""
    value = float(exponent)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"activation exponent {exponent!r}: must be a finite number above 0")
    return value


@dataclass(frozen=True)
class ActivationSolution:
    """Per frame (F frames, M unknowns, C coordinates): ``activations`` (F, M);
    ``missing_moment`` (F, C), 0 where feasible; ``status`` (F,) "optimal",
    "infeasible" or the solver's word; ``feasible`` (F,) bool; and the
    certificate: ``objective`` (F,) sum |x|^p, ``duality_gap`` (F,) the
    objective minus the Lagrangian dual bound at the frame's multipliers
    (>= 0 up to round-off; 0 proves the optimum for p >= 1), ``kkt_residual``
    (F,) the largest violation of the optimality conditions relative to the
    largest gradient, ``moment_residual`` (F,) max |A x - tau| (N m or N).
    Gap and KKT residual are NaN on infeasible frames."""

    activations: np.ndarray
    missing_moment: np.ndarray
    status: tuple[str, ...]
    feasible: np.ndarray
    objective: np.ndarray
    duality_gap: np.ndarray
    kkt_residual: np.ndarray
    moment_residual: np.ndarray


def optimal_activations(force_per_activation: np.ndarray, moment_arms: np.ndarray,
                        moments: np.ndarray, low: np.ndarray, high: np.ndarray,
                        exponent: float = 2.0,
                        fixed_forces: np.ndarray | None = None) -> ActivationSolution:
    """The force-sharing problem of every frame, OpenSim's
    StaticOptimizationTarget: min sum_i |x_i|^p over every unknown (muscle
    activations and actuator controls alike) subject to
    sum_i r_ij (F1_i x_i + fixed_i) = tau_j and low_i <= x_i <= high_i.

    ``force_per_activation`` (F, M) F1 (N, or the actuator's optimal force),
    ``moment_arms`` (F, M, C) (m, or N m per N), ``moments`` (F, C) tau,
    ``low``/``high`` (M,) control bounds (may be infinite), ``exponent`` p
    > 0, ``fixed_forces`` (F, M) forces that act whatever x (passive fiber
    forces, a MuJoCo muscle's bias; N). p = 2: one batched exact active-set
    solve over all frames; p = 1: an LP in split variables x = x+ - x-
    (HiGHS); other p (and frames the batched solve leaves): SLSQP per frame,
    each checked by its certificate."""
    exponent = check_exponent(exponent)
    force_per_activation = np.asarray(force_per_activation, dtype=float)
    moment_arms = np.asarray(moment_arms, dtype=float)
    moments = np.asarray(moments, dtype=float)
    if fixed_forces is not None:
        moments = moments - np.einsum("fmc,fm->fc", moment_arms, fixed_forces)
    matrix = np.einsum("fmc,fm->fcm", moment_arms, force_per_activation)
    return solve_sharing(matrix, moments, np.asarray(low, float), np.asarray(high, float),
                         exponent)


def solve_sharing(matrix: np.ndarray, moments: np.ndarray, low: np.ndarray, high: np.ndarray,
                  exponent: float) -> ActivationSolution:
    """:func:`optimal_activations` on the moment matrix A (F, C, M) per unit
    x and the moments tau (F, C) the unknowns must produce."""
    exponent = check_exponent(exponent)
    frames, _, muscles = matrix.shape
    activations = np.zeros((frames, muscles))
    multipliers = np.full(moments.shape, np.nan)
    missing = np.zeros_like(moments)
    status = ["optimal"] * frames
    feasible = np.ones(frames, dtype=bool)
    solved = np.zeros(frames, dtype=bool)
    if exponent == 2.0:
        activations, solved = least_norm_activations(matrix, moments, low, high)
        if not solved.all() and solved.any():
            # A second try from the nearest earlier settled frame's bound set.
            earlier = np.maximum.accumulate(np.where(solved, np.arange(frames), 0))
            retry = np.flatnonzero(~solved)
            again, settled = least_norm_activations(matrix[retry], moments[retry],
                                                    low, high, activations[earlier[retry]])
            activations[retry[settled]] = again[settled]
            solved[retry[settled]] = True
    if exponent == 1.0:
        activations, multipliers, solved = _linear_programs(matrix, moments, low, high)
    elif exponent > 1.0 and exponent != 2.0:
        activations, multipliers, solved = _dual_newton(matrix, moments, low, high, exponent)
    for f, solution, gap, word, duals in _share_per_frame(matrix, moments, low, high, exponent,
                                                          np.flatnonzero(~solved)):
        activations[f], status[f] = solution, word
        if duals is not None:
            multipliers[f] = duals
        if gap is not None:  # the bounded unknowns cannot produce the moments
            feasible[f], missing[f] = False, gap
    objective, duality_gap, kkt, residual = certificate(matrix, moments, low, high, activations,
                                                        exponent, multipliers)
    # Where the free unknowns do not determine the multipliers (a degenerate
    # optimum, or one at capacity), fit them with the bound multipliers' signs.
    doubtful = np.flatnonzero(feasible & ~_certified_frames(objective, duality_gap, kkt))
    if doubtful.size:
        refit = np.full((doubtful.size, moments.shape[1]), np.nan)
        for k, f in enumerate(doubtful):
            refit[k] = _signed_multipliers(matrix[f], low, high, activations[f], exponent)
        again = certificate(matrix[doubtful], moments[doubtful], low, high,
                            activations[doubtful], exponent, refit)
        better = again[1] < duality_gap[doubtful]
        duality_gap[doubtful[better]] = again[1][better]
        kkt[doubtful[better]] = again[2][better]
    duality_gap[~feasible] = np.nan
    kkt[~feasible] = np.nan
    for f in np.flatnonzero(feasible):
        # The certificate decides (SLSQP ends on "Iteration limit reached" or
        # "Positive directional derivative" at optima it cannot improve).
        if _certified(objective[f], duality_gap[f], kkt[f]):
            status[f] = "optimal"
        elif status[f] == "optimal":
            status[f] = "not optimal"
    return ActivationSolution(activations, missing, tuple(status), feasible, objective,
                              duality_gap, kkt, residual)


def share_forces(capacities: MuscleCapacities, moments: np.ndarray,
                 criterion: str = "activation-squared", exponent: float = 2.0,
                 passive: bool = False) -> ForceSharing:
    """Activations and forces at every frame (:func:`optimal_activations`
    on the capacities). ``moments`` (F, C): the inverse-dynamics moments of
    ``capacities.coordinates``. ``criterion`` "activation-squared" minimizes
    sum |x|^exponent, "activation" sum |x| (exponent 1, an LP). A frame the
    unknowns cannot balance is solved in the bounded least-squares sense and
    reported with its missing moment. ``passive`` (Kaufman et al. 1991):
    each muscle's passive force acts too, a known force per frame whose
    moments leave the active part less to produce; OpenSim never includes
    it."""
    if criterion not in CRITERIA:
        raise ValueError(f"criterion {criterion!r}: one of {', '.join(CRITERIA)}")
    exponent = 1.0 if criterion == "activation" else check_exponent(exponent)
    moments = np.asarray(moments, dtype=float)
    passive_forces = (capacities.passive_force if passive
                      else np.zeros_like(capacities.passive_force))
    solution = optimal_activations(capacities.force_per_activation, capacities.moment_arms,
                                   moments, capacities.minimum_activation,
                                   capacities.maximum_activation, exponent,
                                   passive_forces if passive else None)
    forces = solution.activations * capacities.force_per_activation + passive_forces
    return ForceSharing(capacities.time, capacities.muscles, capacities.coordinates, criterion,
                        exponent, solution.activations, forces, moments,
                        solution.missing_moment, solution.status, solution.feasible,
                        passive_forces, passive, moment_arms=capacities.moment_arms,
                        objective=solution.objective, duality_gap=solution.duality_gap,
                        kkt_residual=solution.kkt_residual,
                        moment_residual=solution.moment_residual)


# A frame is certified optimal when its duality gap is within this fraction of
# max(1, objective), or (p < 1, where the dual bound is loose) its KKT
# residual within KKT_TOLERANCE.
GAP_TOLERANCE = 1e-8
KKT_TOLERANCE = 1e-6


def _certified(objective: float, gap: float, kkt: float) -> bool:
    return bool(gap <= GAP_TOLERANCE * max(1.0, abs(objective)) or kkt <= KKT_TOLERANCE)


def _certified_frames(objective, gap, kkt) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return (gap <= GAP_TOLERANCE * np.maximum(1.0, np.abs(objective))) | (kkt <= KKT_TOLERANCE)


def _signed_multipliers(A, low, high, a, exponent) -> np.ndarray:
    """lambda (C,) of one frame by bounded least squares: A^T lambda equals
    the gradient on the free unknowns, and lies below it at a lower bound
    (above at an upper one) by a multiplier >= 0."""
    from scipy.optimize import lsq_linear

    coordinates, muscles = A.shape
    width = np.maximum(1.0, np.abs(a))
    at_low, at_high = a <= low + 1e-9 * width, a >= high - 1e-9 * width
    gradient = _gradient(a, exponent)
    if exponent == 1.0:  # one-sided slopes at 0: +1 going up, -1 going down
        gradient = np.where(a == 0, np.where(at_low, 1.0, np.where(at_high, -1.0, 0.0)),
                            gradient)
    rows = ~(at_low & at_high) & ~((a == 0) & (exponent <= 1.0) & ~(at_low | at_high))
    bound = np.flatnonzero(rows & (at_low | at_high))
    system = np.zeros((muscles, coordinates + bound.size))
    system[:, :coordinates] = A.T
    system[bound, coordinates + np.arange(bound.size)] = np.where(at_low[bound], 1.0, -1.0)
    lower = np.concatenate([np.full(coordinates, -np.inf), np.zeros(bound.size)])
    fit = lsq_linear(system[rows], gradient[rows], bounds=(lower, np.inf), method="bvls",
                     tol=1e-14)
    return fit.x[:coordinates]


def _share_per_frame(matrix, moments, low, high, exponent, frames):
    """The frames the batched QP left (every frame of p != 2), one at a
    time: (frame, activations, missing moment or None, status, multipliers
    or None). A bounded least squares decides whether the moments are
    reachable (within FEASIBILITY_TOLERANCE); then HiGHS (p = 1) or SLSQP
    (warm-started at the previous frame's answer, refined to the exact QP
    optimum when p = 2) meets them; a frame reachable only within the
    tolerance is solved for the nearest reachable moments."""
    if len(frames) == 0:
        return
    from scipy.optimize import lsq_linear  # slow import, kept off start-up

    guess = None
    for f in frames:
        A, tau = matrix[f], moments[f]
        scale = max(1.0, np.abs(tau).max(initial=0.0))
        reachable = lsq_linear(A, tau, bounds=(low, high), method="bvls", tol=1e-14)
        gap = tau - A @ reachable.x
        if np.abs(gap).max(initial=0.0) > FEASIBILITY_TOLERANCE * scale:
            yield f, reachable.x, gap, "infeasible", None
            continue
        # Beyond round-off (at capacity, within the tolerance): solve for the
        # nearest moments the bounded unknowns produce.
        exact = np.abs(gap).max(initial=0.0) <= 1e-12 * scale
        for target in ((tau, A @ reachable.x) if exact else (A @ reachable.x,)):
            solution, duals, word = (_linear_program(A, target, low, high) if exponent == 1.0
                                     else _smooth_program(A, target, low, high, exponent,
                                                          guess))
            if word != "infeasible":
                break
        if word == "infeasible" or solution is None or np.abs(
                A @ solution - tau).max(initial=0.0) > FEASIBILITY_TOLERANCE * scale:
            # The solver failed or left the moments: the reachable answer stays.
            yield f, reachable.x, None, word if word != "optimal" else "not optimal", None
            continue
        if exponent != 1.0:
            guess = solution
        yield f, solution, None, word, duals


def _linear_program(A, tau, low, high):
    """min sum |x|, A x = tau, low <= x <= high as an LP in x+ >= 0 and x- >=
    0 with x = x+ - x- (an optimum never has both non-zero): (x, the
    equality multipliers, "optimal", "infeasible" or HiGHS's message)."""
    from scipy.optimize import linprog

    muscles = A.shape[1]
    lower = np.concatenate([np.maximum(low, 0.0), np.maximum(-high, 0.0)])
    upper = np.concatenate([np.maximum(high, 0.0), np.maximum(-low, 0.0)])
    bounds = [(lo, None if math.isinf(hi) else hi) for lo, hi in zip(lower, upper)]
    result = linprog(np.ones(2 * muscles), A_eq=np.hstack([A, -A]), b_eq=tau, bounds=bounds,
                     method="highs", options={"primal_feasibility_tolerance": 1e-10,
                                              "dual_feasibility_tolerance": 1e-10})
    if result.status == 2:
        return None, None, "infeasible"
    if result.status != 0:
        return None, None, str(result.message)
    return result.x[:muscles] - result.x[muscles:], result.eqlin.marginals, "optimal"


def _linear_programs(matrix, moments, low, high):
    """Every frame's LP (min sum |x|, split variables) as one block-diagonal
    LP for HiGHS: (activations (F, M), multipliers (F, C), solved (F,)).
    If any frame is infeasible, none is solved here (the per-frame path
    finds which)."""
    from scipy.optimize import linprog
    from scipy.sparse import block_diag

    frames, coordinates, muscles = matrix.shape
    lower = np.concatenate([np.maximum(low, 0.0), np.maximum(-high, 0.0)])
    upper = np.concatenate([np.maximum(high, 0.0), np.maximum(-low, 0.0)])
    bounds = np.column_stack([np.tile(lower, frames), np.tile(upper, frames)])
    bounds[:, 1][np.isinf(bounds[:, 1])] = np.nan  # no upper bound
    system = block_diag([np.hstack([A, -A]) for A in matrix], format="csr")
    result = linprog(np.ones(2 * muscles * frames), A_eq=system, b_eq=moments.ravel(),
                     bounds=[(lo, None if np.isnan(hi) else hi) for lo, hi in bounds],
                     method="highs", options={"primal_feasibility_tolerance": 1e-10,
                                              "dual_feasibility_tolerance": 1e-10})
    if result.status != 0:
        return (np.zeros((frames, muscles)), np.full((frames, coordinates), np.nan),
                np.zeros(frames, dtype=bool))
    x = result.x.reshape(frames, 2 * muscles)
    return (x[:, :muscles] - x[:, muscles:], result.eqlin.marginals.reshape(frames, coordinates),
            np.ones(frames, dtype=bool))


def _primal_of_dual(c, low, high, exponent):
    """x minimizing |x|^p - c x on [low, high] (p > 1), elementwise, and
    dx/dc (0 where clipped; capped where p > 2 makes it infinite at c = 0)."""
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        free = np.sign(c) * (np.abs(c) / exponent) ** (1.0 / (exponent - 1.0))
        x = np.clip(free, low, high)
        slope = (np.abs(c) / exponent) ** ((2.0 - exponent) / (exponent - 1.0)) / (
            exponent * (exponent - 1.0))
        slope = np.where((free > low) & (free < high),
                         np.minimum(np.nan_to_num(slope, nan=1e12, posinf=1e12), 1e12), 0.0)
    return x, slope


def _dual_newton(matrix, moments, low, high, exponent, iterations: int = 100):
    """min sum |x|^p (p > 1, p != 2) for every frame at once through its dual,
    max over lambda of lambda.tau + sum_i min over [low_i, high_i] of
    (|x_i|^p - (A^T lambda)_i x_i): concave and smooth in the C multipliers,
    by damped Newton steps (backtracking on the dual value), started from
    the exact QP optimum's multipliers. The primal x(lambda) meets every
    optimality condition but the moments; a frame is solved when those are
    met to 1e-11 relative. Returns (activations, multipliers, solved)."""
    frames, coordinates, _ = matrix.shape
    start, settled = least_norm_activations(matrix, moments, low, high)
    width = np.maximum(1.0, np.abs(start))
    inside = (start > low + 1e-9 * width) & (start < high - 1e-9 * width)
    free_matrix = matrix * inside[:, None, :]
    lam = _least_norm_multipliers(free_matrix, np.einsum("fcm,fm->fc", free_matrix,
                                                         _gradient(start, exponent)))
    lam = np.where(settled[:, None] & np.isfinite(lam), lam, 0.0)
    scale = np.maximum(1.0, np.abs(moments).max(axis=1, initial=0.0))

    def dual(lam):
        c = np.einsum("fcm,fc->fm", matrix, lam)
        x, slope = _primal_of_dual(c, low, high, exponent)
        with np.errstate(invalid="ignore", over="ignore"):
            value = np.einsum("fc,fc->f", lam, moments) + np.sum(np.abs(x) ** exponent - c * x,
                                                                  axis=1)
        return x, slope, np.where(np.isfinite(value), value, -np.inf)

    solved = np.zeros(frames, dtype=bool)
    x, slope, value = dual(lam)
    for _ in range(iterations):
        gradient = moments - np.einsum("fcm,fm->fc", matrix, x)
        with np.errstate(invalid="ignore"):
            solved = np.abs(gradient).max(axis=1, initial=0.0) <= 1e-11 * scale
        pending = ~solved & np.isfinite(value)
        if not pending.any():
            break
        hessian = np.einsum("fcm,fm,fdm->fcd", matrix, slope, matrix)
        hessian += (1e-14 * np.trace(hessian, axis1=1, axis2=2) + 1e-300)[:, None, None] * \
            np.eye(coordinates)
        with np.errstate(invalid="ignore", over="ignore"):
            step = np.linalg.solve(hessian, gradient[..., None])[..., 0]
        step = np.where(pending[:, None] & np.isfinite(step), step, 0.0)
        rise = np.einsum("fc,fc->f", gradient, step)
        t = np.ones(frames)
        for _ in range(40):  # halve each frame's step until the dual value rises enough
            trial = lam + t[:, None] * step
            x_t, slope_t, value_t = dual(trial)
            short = pending & ~(value_t >= value + 1e-4 * t * rise - 1e-15 * np.abs(value))
            if not short.any():
                break
            t = np.where(short, 0.5 * t, t)
        lam = np.where(pending[:, None], lam + t[:, None] * step, lam)
        x, slope, value = dual(lam)
    return x, np.where(solved[:, None], lam, np.nan), solved


def _gradient(a, exponent):
    """d/dx sum |x|^p, 0 where x = 0 (the subgradient's middle for p <= 1)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(a == 0, 0.0, exponent * np.sign(a) * np.abs(a) ** (exponent - 1.0))


def _smooth_program(A, tau, low, high, exponent, guess):
    """min sum |x|^p by SLSQP from ``guess`` (default the least-norm answer,
    clipped); for p = 2 refined to the exact active-set optimum: (x, None,
    "optimal" or SLSQP's message; the certificate decides later)."""
    from scipy.optimize import minimize

    if guess is None:
        guess = np.clip(np.linalg.lstsq(A, tau, rcond=None)[0], low, high)
    bounds = [(None if math.isinf(lo) else lo, None if math.isinf(hi) else hi)
              for lo, hi in zip(low, high)]
    result = minimize(lambda a: np.sum(np.abs(a) ** exponent), guess,
                      jac=lambda a: _gradient(a, exponent), method="SLSQP", bounds=bounds,
                      constraints=[{"type": "eq", "fun": lambda a: A @ a - tau,
                                    "jac": lambda a: A}],
                      options={"ftol": 1e-15, "maxiter": 500})
    solution = result.x
    if exponent == 2.0:
        exact, settled = least_norm_activations(A[None], tau[None], low, high, solution[None])
        solution = exact[0] if settled[0] else solution
    return solution, None, "optimal" if result.success else str(result.message)


def objective_values(activations: np.ndarray, exponent: float) -> np.ndarray:
    """(F,): sum_i |x_i|^p per frame (StaticOptimizationTarget::objectiveFunc)."""
    return np.sum(np.abs(activations) ** exponent, axis=-1)


def _dual_minimum(c, low, high, exponent):
    """min over low <= x <= high of |x|^p - c x, elementwise (the Lagrangian's
    separable part; -inf where it is unbounded below)."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        if exponent > 1.0:
            x = np.clip(np.sign(c) * (np.abs(c) / exponent) ** (1.0 / (exponent - 1.0)),
                        low, high)
            value = np.abs(x) ** exponent - c * x
            return np.where(np.isfinite(value), value, -np.inf)
        # p <= 1: concave (linear for p = 1) on each side of 0, so the minimum
        # is at a bound or at 0, unless it falls without end along an unbounded
        # direction (for p = 1 only where |c| > 1).
        low_b, high_b = np.broadcast_to(low, c.shape), np.broadcast_to(high, c.shape)
        values = []
        for x in (np.clip(0.0, low_b, high_b), low_b, high_b):
            finite = np.isfinite(x)
            point = np.where(finite, x, 0.0)
            values.append(np.where(finite, np.abs(point) ** exponent - c * point, np.inf))
        value = np.minimum.reduce(values)
        steep = np.abs(c) > 1.0 if exponent == 1.0 else c != 0.0
        unbounded = steep & (((c > 0) & np.isinf(high_b)) | ((c < 0) & np.isinf(low_b)))
        return np.where(unbounded, -np.inf, value)


def certificate(matrix: np.ndarray, moments: np.ndarray, low: np.ndarray, high: np.ndarray,
                activations: np.ndarray, exponent: float,
                multipliers: np.ndarray | None = None):
    """Per frame (F,): objective sum |x|^p, duality gap, KKT residual and
    moment residual of ``activations`` (F, M) for A (F, C, M) x = tau (F, C),
    low <= x <= high. The multipliers lambda (F, C) are given (NaN rows: not
    known) or fitted by least squares to the gradient of the activations
    strictly inside their bounds. Dual bound, for the moments produced tau' = A x
    (within the moment residual of tau): lambda.tau' + sum_i min over
    [low_i, high_i] of (|x_i|^p - (A^T lambda)_i x_i) (weak duality: never
    above the optimum). KKT residual: the distance of A^T lambda from the
    objective's subdifferential plus the bounds' normal cone, the largest
    over the unknowns, divided by max(1, largest |gradient|)."""
    frames, _, muscles = matrix.shape
    a = np.asarray(activations, dtype=float)
    objective = objective_values(a, exponent)
    residual = np.abs(np.einsum("fcm,fm->fc", matrix, a) - moments).max(axis=1, initial=0.0)
    gradient = _gradient(a, exponent)
    width = np.maximum(1.0, np.abs(a))
    at_low = a <= low + 1e-9 * width
    at_high = a >= high - 1e-9 * width
    zero = a == 0.0
    inside = ~(at_low | at_high) & ~(zero & (exponent <= 1.0))
    given = (np.zeros(frames, dtype=bool) if multipliers is None
             else np.isfinite(multipliers).all(axis=1))
    fitted = _least_norm_multipliers(matrix * inside[:, None, :],
                                     np.einsum("fcm,fm->fc", matrix * inside[:, None, :],
                                               gradient))
    lam = np.where(given[:, None], np.nan_to_num(multipliers) if multipliers is not None
                   else 0.0, fitted)
    c = np.einsum("fcm,fc->fm", matrix, lam)  # A^T lambda
    if exponent == 1.0:
        # |c| a hair above 1 along an unbounded direction makes the bound -inf:
        # scale lambda into the dual's domain (any lambda gives a valid bound).
        unbounded = np.isinf(np.where(c > 0, high, low))
        steepest = np.max(np.where(unbounded, np.abs(c), 0.0), axis=1, initial=1.0)
        lam = lam / steepest[:, None]
        c = c / steepest[:, None]
    with np.errstate(invalid="ignore"):
        bound = np.sum(_dual_minimum(c, low, high, exponent), axis=1)
    # The gap of the problem whose moments are the ones produced (within the
    # moment residual of ``moments``; for a frame at capacity, its optimum).
    produced = np.einsum("fcm,fm->fc", matrix, a)
    gap = objective - (np.einsum("fc,fc->f", lam, produced) + bound)
    # One-sided derivatives: at 0, p = 1 has [-1, 1], p < 1 everything.
    kink = 1.0 if exponent == 1.0 else (np.inf if exponent < 1.0 else 0.0)
    right = np.where(zero, kink, gradient)
    left = np.where(zero, -kink, gradient)
    violation = np.where(at_low & at_high, 0.0,
                         np.where(at_low, np.maximum(0.0, c - right),
                                  np.where(at_high, np.maximum(0.0, left - c),
                                           np.maximum(0.0, np.maximum(left - c, c - right)))))
    size = np.maximum(1.0, np.abs(np.where(np.isfinite(gradient), gradient, 0.0)).max(
        axis=1, initial=0.0))
    kkt = violation.max(axis=1, initial=0.0) / size
    return objective, gap, kkt, residual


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
