"""The fit: passive force-length parameters of the muscles that span the
data's coordinates, so that the model's passive joint moments
(muscleopt.calibrate.passive) reproduce measured ones.

Parameters per muscle type (PARAMETERS):
  Millard2012EquilibriumMuscle  FiberForceLengthCurve strain_at_zero_force
                                (bounds -0.2, 0.2) and strain_at_one_norm_force
                                (0.5, 0.9): Uhlrich et al. 2022's paramRange;
  Thelen2003Muscle              FmaxMuscleStrain (0.3, 1.2);
  DeGrooteFregly2016Muscle      passive_fiber_strain_at_one_norm_force (0.3, 1.2);
and with ``fit_tendon_slack`` also tendon_slack_length (0.9 to 1.1 times its
start). A bound that excludes the start value is widened to it. Other types
are refused by name, and so is a Millard curve that gives its optional
stiffnesses and curviness (changing the strains would leave them invalid).

The unknowns are changes d from the start values, one per muscle or per
group (every member moves by the same d). The cost is

    mean over measured samples of (M_model - M_data)^2            [N^2 m^2]
    + regularization * mean over unknowns of (d / scale)^2

with scale 0.1 for strains and 0.02 (2 %) of the start for the tendon slack
length; ``scipy.optimize.least_squares`` (trust-region reflective, bounds)
minimizes it, with an analytic Jacobian: each muscle's passive force depends
on its own parameters only, through the curve and through the fiber-tendon
balance (implicit function theorem at the equilibrium, OpenSim's own
iteration), vectorized over poses. At most ``max_evaluations`` (80).

Units: metres, radians, newtons, newton-metres.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from muscleopt.calibrate.data import PassiveMomentData
from muscleopt.calibrate.passive import (PassiveGeometry, muscle_mechanics, passive_activation,
                                         passive_geometry, passive_moments)
from muscleopt.mechanics import equilibrate_mechanics
from muscleopt.errors import UserError
from muscleopt.model.description import Model


@dataclass(frozen=True)
class PassiveParameter:
    """One fitted property: ``curve`` the nested curve element holding
    ``tag`` (None: a child of the muscle; ``tendon_slack_length`` is the
    muscle's field); ``default`` OpenSim's value when the file has none;
    ``bounds`` absolute, or relative to the start when ``relative``."""

    tag: str
    curve: str | None
    default: float
    bounds: tuple[float, float]
    scale: float
    relative: bool = False

    @property
    def name(self) -> str:
        return self.tag


_MILLARD_CURVE = "FiberForceLengthCurve"
_MILLARD_OPTIONAL = ("stiffness_at_low_force", "stiffness_at_one_norm_force", "curviness")
PARAMETERS: Mapping[str, tuple[PassiveParameter, ...]] = {
    "Millard2012EquilibriumMuscle": (
        PassiveParameter("strain_at_zero_force", _MILLARD_CURVE, 0.0, (-0.2, 0.2), 0.1),
        PassiveParameter("strain_at_one_norm_force", _MILLARD_CURVE, 0.7, (0.5, 0.9), 0.1)),
    "Thelen2003Muscle": (PassiveParameter("FmaxMuscleStrain", None, 0.6, (0.3, 1.2), 0.1),),
    "DeGrooteFregly2016Muscle": (
        PassiveParameter("passive_fiber_strain_at_one_norm_force", None, 0.6, (0.3, 1.2), 0.1),),
}
TENDON_SLACK = PassiveParameter("tendon_slack_length", None, np.nan, (0.9, 1.1), 0.02,
                                relative=True)
DEFAULT_REGULARIZATION = 1.0
DEFAULT_HOLDOUT = 4
_STEP = 1e-6  # forward-difference step in the parameters' own units (relative for l_s)


@dataclass(frozen=True)
class CalibrationSettings:
    """``groups`` muscle -> group name (members share one change);
    ``holdout`` K keeps every K-th measured sample out of the fit (0: none)."""

    rigid_tendon: bool = False
    fit_tendon_slack: bool = False
    regularization: float = DEFAULT_REGULARIZATION
    holdout: int = DEFAULT_HOLDOUT
    groups: Mapping[str, str] = field(default_factory=dict)
    max_evaluations: int = 80

    def __post_init__(self):
        if not (np.isfinite(self.regularization) and self.regularization >= 0):
            raise UserError(f"--regularization must be a finite number >= 0, got {self.regularization:g}")
        if self.holdout < 0 or self.holdout == 1:
            raise UserError(f"--holdout must be 0 (none) or at least 2, got {self.holdout}")


@dataclass(frozen=True)
class CalibrationResult:
    """``start``/``final`` muscle -> {parameter: value}; ``before``/``after``
    (S, C) model moments at every sample; ``fit_rows``/``holdout_rows``
    indices of the measured samples used and held out."""

    model: Model
    data: PassiveMomentData
    settings: CalibrationSettings
    muscles: tuple[str, ...]
    groups: Mapping[str, str]
    start: Mapping[str, Mapping[str, float]]
    final: Mapping[str, Mapping[str, float]]
    before: np.ndarray
    after: np.ndarray
    fit_rows: np.ndarray
    holdout_rows: np.ndarray
    evaluations: int
    optimizer_status: str
    cpu_seconds: float
    warnings: tuple[str, ...] = ()

    def rmse(self, moments: np.ndarray, rows: np.ndarray, coordinate: str | None = None) -> float:
        """RMSE (N m) of ``moments`` against the data at ``rows``, over every
        measured value, or about one coordinate."""
        error = moments[rows] - self.data.moments[rows]
        if coordinate is not None:
            error = error[:, self.data.moment_coordinates.index(coordinate)]
        error = error[np.isfinite(error)]
        return float(np.sqrt(np.mean(error ** 2))) if error.size else float("nan")

    def changes(self) -> dict[str, float]:
        """Mean absolute change of each parameter over the fitted muscles."""
        found: dict[str, list[float]] = {}
        for muscle in self.muscles:
            for tag, value in self.final[muscle].items():
                found.setdefault(tag, []).append(abs(value - self.start[muscle][tag]))
        return {tag: float(np.mean(v)) for tag, v in found.items()}


def parameters_of(muscle, fit_tendon_slack: bool) -> tuple[PassiveParameter, ...]:
    found = PARAMETERS.get(muscle.type)
    if found is None:
        raise UserError(f"{muscle.source.file}: muscle {muscle.name} is a {muscle.type}, which has "
                        f"no fitted passive curve (supported: {', '.join(PARAMETERS)})")
    if muscle.type == "Millard2012EquilibriumMuscle":
        curve = muscle.properties.get(_MILLARD_CURVE)
        given = [t for t in _MILLARD_OPTIONAL
                 if isinstance(curve, Mapping) and curve.get(t) not in (None, "")]
        if given:
            raise UserError(f"{muscle.source.file}: muscle {muscle.name}: its FiberForceLengthCurve "
                            f"gives {', '.join(given)}; fitting the strains needs the defaults "
                            "that follow them")
    return found + ((TENDON_SLACK,) if fit_tendon_slack else ())


def start_value(muscle, parameter: PassiveParameter) -> float:
    if parameter is TENDON_SLACK:
        return float(muscle.tendon_slack_length)
    owner = muscle.properties if parameter.curve is None else muscle.properties.get(parameter.curve)
    value = owner.get(parameter.tag) if isinstance(owner, Mapping) else None
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.ravel()[0]
    if isinstance(value, (int, float, np.floating)) and not isinstance(value, bool):
        return float(value)
    return parameter.default


def overrides_for(values: Mapping[str, float], parameters) -> dict:
    """mechanics_of overrides that give a muscle these parameter values."""
    override: dict = {}
    properties: dict = {}
    for parameter in parameters:
        value = values[parameter.tag]
        if parameter is TENDON_SLACK:
            override["tendon_slack_length"] = value
        elif parameter.curve is None:
            properties[parameter.tag] = value
        else:
            properties.setdefault(parameter.curve, {})[parameter.tag] = value
    if properties:
        override["properties"] = properties
    return override


def holdout_rows(data: PassiveMomentData, holdout: int) -> tuple[np.ndarray, np.ndarray]:
    """(fit rows, held-out rows) among the samples with a measured moment:
    every ``holdout``-th of them (the K-th, 2K-th, ...) is held out."""
    measured = np.flatnonzero(np.any(np.isfinite(data.moments), axis=1))
    if holdout == 0:
        return measured, measured[:0]
    held = (np.arange(measured.size) + 1) % holdout == 0
    return measured[~held], measured[held]


class _Problem:
    """The least-squares problem over the unknown changes d (one row of
    ``units`` per unit and parameter)."""

    def __init__(self, model, geometry, data, rows, muscles, parameters, start, groups,
                 settings):
        self.model, self.geometry, self.settings = model, geometry, settings
        self.muscles, self.parameters, self.start = muscles, parameters, start
        self.rows = rows
        self.column = {name: m for m, name in enumerate(geometry.muscles)}
        # Forces of muscles not fitted stay as they are.
        self.fitted_columns = np.array([self.column[m] for m in muscles], dtype=int)
        index = data.moment_coordinates
        about = [geometry.coordinates.index(c) for c in index]
        self.arms = geometry.moment_arms[rows][:, :, about]  # (R, M, C)
        self.lengths = geometry.lengths[rows]
        self.target = data.moments[rows]
        self.measured = np.isfinite(self.target)
        self.count = int(self.measured.sum())
        # Units: a group or a muscle alone; each unit has the parameters of its type.
        unit_of = {m: groups.get(m, m) for m in muscles}
        names = list(dict.fromkeys(unit_of[m] for m in muscles))
        self.units = []  # (unit name, parameter tag, member muscles)
        for name in names:
            members = [m for m in muscles if unit_of[m] == name]
            tags = [p.tag for p in parameters[members[0]]]
            for member in members:
                if [p.tag for p in parameters[member]] != tags:
                    raise UserError(f"group {name}: its muscles have different parameters "
                                    f"({members[0]}: {', '.join(tags)}; {member}: "
                                    f"{', '.join(p.tag for p in parameters[member])})")
            for parameter in parameters[members[0]]:
                self.units.append((name, parameter, members))
        self.lower, self.upper, self.scales = self._bounds()
        self.activation = {m: passive_activation(model.muscles[m]) for m in muscles}

    def _bounds(self):
        lower, upper, scales = [], [], []
        for _, parameter, members in self.units:
            low, high = -np.inf, np.inf
            for m in members:
                s = self.start[m][parameter.tag]
                lo, hi = parameter.bounds
                if parameter.relative:
                    lo, hi = (lo - 1.0), (hi - 1.0)  # relative change
                else:
                    lo, hi = min(lo, s) - s, max(hi, s) - s
                low, high = max(low, lo), min(high, hi)
            if not low <= 0.0 <= high:  # members' bounds do not overlap at their starts
                low, high = min(low, 0.0), max(high, 0.0)
            lower.append(low)
            upper.append(high)
            scales.append(parameter.scale)
        return np.array(lower), np.array(upper), np.array(scales)

    def values(self, changes: np.ndarray) -> dict[str, dict[str, float]]:
        values = {m: dict(self.start[m]) for m in self.muscles}
        for (_, parameter, members), d in zip(self.units, changes):
            for m in members:
                s = self.start[m][parameter.tag]
                values[m][parameter.tag] = float(s * (1.0 + d) if parameter.relative else s + d)
        return values

    def mechanics(self, name: str, values) -> object:
        mechanics = muscle_mechanics(self.model.muscles[name],
                                     overrides_for(values[name], self.parameters[name]),
                                     self.settings.rigid_tendon)
        # OpenSim's own iteration (Millard, Thelen): its 1e-8 F_iso stop moves the
        # moments by ~1e-5 N m, and it costs 60 % of the exact bracketed solver.
        return mechanics

    def evaluate(self, values) -> tuple[np.ndarray, list]:
        """(R, M) passive forces of the fitted muscles at ``values``, and per
        muscle (mechanics, equilibrium) for the Jacobian."""
        columns, states = [], []
        for name in self.muscles:
            mechanics = self.mechanics(name, values)
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                state = equilibrate_mechanics(mechanics, self.lengths[:, self.column[name]],
                                              self.activation[name])
                passive = mechanics.passive_force_length(state.normalized_fiber_length)
            columns.append(passive * mechanics.max_isometric_force * np.cos(state.pennation_angle))
            states.append((mechanics, state))
        return np.column_stack(columns), states

    def moments(self, forces: np.ndarray) -> np.ndarray:
        return np.einsum("rm,rmc->rc", forces, self.arms[:, self.fitted_columns])

    def residuals(self, changes, forces) -> np.ndarray:
        error = (self.moments(forces) - self.target)[self.measured] / np.sqrt(self.count)
        weight = np.sqrt(self.settings.regularization / max(1, len(changes)))
        return np.concatenate([error, weight * changes / self.scales])

    def force_slopes(self, values, states) -> dict[str, np.ndarray]:
        """muscle -> (R, K) d(passive force along the tendon)/d(parameter k),
        by the implicit function theorem on the force balance g(x, p) = 0
        (x the fiber length along the tendon): dP/dp = dP/dp|x + dP/dx dx/dp,
        dx/dp = -(dg/dp)/(dg/dx). The curve's own dependence on a strain is
        a forward difference of the curve alone at the fixed fiber length."""
        slopes = {}
        for name, (mechanics, state) in zip(self.muscles, states):
            force = mechanics.max_isometric_force
            along = state.fiber_length_along_tendon
            normalized = state.normalized_fiber_length
            cos_pennation = np.cos(state.pennation_angle)
            passive, passive_slope = mechanics.passive_force_length.value_and_derivative(normalized)
            width, optimal = mechanics.fiber_width, mechanics.optimal_fiber_length
            fiber = state.fiber_length
            # d(f_PE cos(alpha))/dx, with dl_m/dx = cos(alpha), dcos/dx = w^2/l_m^3.
            passive_along_slope = (passive_slope * cos_pennation ** 2 / optimal
                                   + (passive * width * width / fiber ** 3 if width else 0.0))
            ok = state.status == 0
            if mechanics.rigid_tendon:
                balance_slope = None
            else:
                fiber_slope = mechanics.fiber_force_along_tendon(
                    along, mechanics.clamp_activation(self.activation[name]))[1]
                slack = mechanics.tendon_slack_length
                tendon_slope = mechanics.tendon_force_length.derivative(state.tendon_length / slack)
                balance_slope = fiber_slope + tendon_slope / slack  # dg/dx / F_iso
                ok &= np.abs(balance_slope) > 0
            columns = []
            for parameter in self.parameters[name]:
                if parameter is TENDON_SLACK:
                    if mechanics.rigid_tendon:
                        moved = np.where(ok & (along > mechanics.minimum_fiber_length_along_tendon),
                                         -1.0, 0.0)
                    else:
                        slack = mechanics.tendon_slack_length
                        dg_dp = tendon_slope * state.tendon_length / slack ** 2
                        moved = np.where(ok, -dg_dp / np.where(ok, balance_slope, 1.0), 0.0)
                    direct = 0.0
                else:
                    shifted = dict(values[name])
                    shifted[parameter.tag] += _STEP
                    curve = self.mechanics(name, {name: shifted}).passive_force_length
                    direct = (curve(normalized) - passive) / _STEP * cos_pennation
                    if mechanics.rigid_tendon:
                        moved = 0.0
                    else:
                        moved = np.where(ok, -direct / np.where(ok, balance_slope, 1.0), 0.0)
                columns.append(force * (direct + passive_along_slope * moved))
            slopes[name] = np.column_stack(columns)
        return slopes

    def jacobian(self, changes, values, states) -> np.ndarray:
        n = len(changes)
        jac = np.zeros((self.count + n, n))
        slopes = self.force_slopes(values, states)
        position = {m: i for i, m in enumerate(self.muscles)}
        for i, (_, parameter, members) in enumerate(self.units):
            total = np.zeros(self.target.shape)
            for m in members:
                k = [p.tag for p in self.parameters[m]].index(parameter.tag)
                # d value / d change: 1, or the start for a relative change.
                scale = self.start[m][parameter.tag] if parameter.relative else 1.0
                total += (slopes[m][:, k] * scale)[:, None] * \
                    self.arms[:, self.fitted_columns[position[m]]]
            jac[:self.count, i] = total[self.measured] / np.sqrt(self.count)
        weight = np.sqrt(self.settings.regularization / max(1, n))
        jac[self.count:, :] = np.diag(weight / self.scales)
        return jac


def calibrate(model: Model, data: PassiveMomentData,
              settings: CalibrationSettings = CalibrationSettings(),
              geometry: PassiveGeometry | None = None) -> CalibrationResult:
    """Fit the passive parameters of the muscles spanning the data's moment
    coordinates (see the module's docstring)."""
    from scipy.optimize import least_squares

    started = time.process_time()
    if geometry is None:
        geometry = passive_geometry(model, data.poses, data.moment_coordinates)
    muscles = geometry.muscles
    if not muscles:
        raise UserError(f"{model.file}: no muscle spans {', '.join(data.moment_coordinates)}")
    unknown = sorted(set(settings.groups) - set(model.muscles))
    if unknown:
        raise UserError(f"--groups: {model.name} has no muscle {', '.join(unknown)}")
    parameters = {m: parameters_of(model.muscles[m], settings.fit_tendon_slack) for m in muscles}
    start = {m: {p.tag: start_value(model.muscles[m], p) for p in parameters[m]} for m in muscles}
    fit_rows, held_rows = holdout_rows(data, settings.holdout)
    if fit_rows.size == 0:
        raise UserError(f"{data.source}: no measured sample left to fit")
    problem = _Problem(model, geometry, data, fit_rows, muscles, parameters, start,
                       settings.groups, settings)
    cache: dict = {}

    def evaluated(changes):
        key = changes.tobytes()
        if key not in cache:
            cache.clear()
            values = problem.values(changes)
            cache[key] = (values,) + problem.evaluate(values)
        return cache[key]

    solution = least_squares(
        lambda d: problem.residuals(d, evaluated(d)[1]),
        np.zeros(len(problem.units)),
        jac=lambda d: problem.jacobian(d, evaluated(d)[0], evaluated(d)[2]),
        bounds=(problem.lower, problem.upper), method="trf", x_scale=problem.scales,
        max_nfev=settings.max_evaluations, xtol=1e-6, ftol=1e-6, gtol=1e-8)
    final = problem.values(np.clip(solution.x, problem.lower, problem.upper))
    # Before and after as OpenSim computes them (its own equilibrium iteration).
    before = passive_moments(geometry, _all_forces(model, geometry, {}, settings.rigid_tendon))
    after_overrides = {m: overrides_for(final[m], parameters[m]) for m in muscles}
    after = passive_moments(geometry, _all_forces(model, geometry, after_overrides,
                                                  settings.rigid_tendon))
    index = [geometry.coordinates.index(c) for c in data.moment_coordinates]
    return CalibrationResult(model, data, settings, muscles, dict(settings.groups), start, final,
                             before[:, index], after[:, index], fit_rows, held_rows,
                             int(solution.nfev), solution.message,
                             time.process_time() - started)


def _all_forces(model, geometry, overrides, rigid_tendon):
    from muscleopt.calibrate.passive import passive_fiber_forces

    return passive_fiber_forces(model, geometry, overrides, rigid_tendon)
