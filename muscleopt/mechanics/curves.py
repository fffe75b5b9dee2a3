"""Analytic muscle curves: Thelen 2003, De Groote-Fregly 2016, the generic
Zajac-style Hill model, and wrappers for curves given as OpenSim functions.

Every curve is an immutable callable over arrays of a dimensionless argument
(normalized fiber length l/l_o, normalized tendon length l_t/l_s, or
normalized fiber velocity v/(v_max l_o)); ``value_and_derivative(x)`` also
returns the slope, which the equilibrium solver uses.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from math import exp, log

import numpy as np

from muscleopt.model.functions import GCVSpline, MultiplierFunction

# The ufunc np.clip calls for float arrays (numpy._core.umath.clip), when numpy has it.
_clip = getattr(getattr(getattr(np, "_core", None), "umath", None), "clip", np.clip)


class Curve:
    def value_and_derivative(self, x) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
        raise NotImplementedError

    def __call__(self, x) -> np.ndarray:
        return self.value_and_derivative(x)[0]

    def derivative(self, x) -> np.ndarray:
        return self.value_and_derivative(x)[1]


# ---------------------------------------------------------------------------
# Thelen 2003 (OpenSim/Actuators/Thelen2003Muscle.cpp: calcfal, calcfpe, calcfse)

@dataclass(frozen=True)
class ThelenActiveForceLength(Curve):
    """exp(-(l - 1)^2 / KshapeActive)."""

    shape_active: float = 0.45  # KshapeActive

    def value_and_derivative(self, x):
        x = np.asarray(x, dtype=float)
        value = np.exp(-(x - 1.0) ** 2 / self.shape_active)
        return value, -2.0 * (x - 1.0) / self.shape_active * value


@dataclass(frozen=True)
class ThelenPassiveForceLength(Curve):
    """(exp(kPE (l - 1)/e0) - 1) / (exp(kPE) - 1) for l > 1, else 0."""

    strain_at_one_norm_force: float = 0.6  # FmaxMuscleStrain
    shape_passive: float = 5.0  # KshapePassive

    def value_and_derivative(self, x):
        x = np.asarray(x, dtype=float)
        k, e0 = self.shape_passive, self.strain_at_one_norm_force
        stretched = x > 1.0
        grow = np.exp(k * np.where(stretched, x - 1.0, 0.0) / e0)
        denominator = exp(k) - 1.0
        value = np.where(stretched, (grow - 1.0) / denominator, 0.0)
        slope = np.where(stretched, k / e0 * grow / denominator, 0.0)
        return value, slope


@dataclass(frozen=True)
class ThelenTendonForceLength(Curve):
    """Exponential toe up to force 0.33, then linear, through force 1 at
    strain FmaxTendonStrain; zero when slack. The toe strain and linear
    stiffness are OpenSim's exact forms (not the rounded 0.609 e0 of the paper)."""

    strain_at_one_norm_force: float = 0.04  # FmaxTendonStrain

    @property
    def toe_strain(self) -> float:
        e3 = exp(3.0)
        return 99.0 * self.strain_at_one_norm_force * e3 / (166.0 * e3 - 67.0)

    @property
    def linear_stiffness(self) -> float:
        return 0.67 / (self.strain_at_one_norm_force - self.toe_strain)

    def value_and_derivative(self, x):
        strain = np.asarray(x, dtype=float) - 1.0
        k_toe, force_toe = 3.0, 0.33
        e_toe, k_lin = self.toe_strain, self.linear_stiffness
        toe_scale = force_toe / (exp(k_toe) - 1.0)
        toe_grow = np.exp(k_toe * np.clip(strain, 0.0, e_toe) / e_toe)
        value = np.where(strain > e_toe, k_lin * (strain - e_toe) + force_toe,
                         np.where(strain > 0.0, toe_scale * (toe_grow - 1.0), 0.0))
        slope = np.where(strain > e_toe, k_lin,
                         np.where(strain > 0.0, toe_scale * k_toe / e_toe * toe_grow, 0.0))
        return value, slope


# ---------------------------------------------------------------------------
# De Groote, Kinney, Rao & Fregly 2016 (OpenSim/Actuators/DeGrooteFregly2016Muscle.h)

_DEGROOTE_ACTIVE = ((0.8150671134243542, 1.055033428970575, 0.162384573599574, 0.063303448465465),
                    (0.433004984392647, 0.716775413397760, -0.029947116970696, 0.200356847296188),
                    (0.1, 1.0, 0.353553390593274, 0.0))
DEGROOTE_MIN_NORM_FIBER_LENGTH = 0.2
DEGROOTE_MAX_NORM_TENDON_FORCE = 5.0
_DEGROOTE_TENDON = (0.200, 1.0, 0.200)  # c1, c2, c3
_DEGROOTE_VELOCITY = (-0.3211346127989808, -8.149, -0.374, 0.8825327733249912)  # d1..d4


@dataclass(frozen=True)
class DeGrooteActiveForceLength(Curve):
    """Sum of three Gaussian-like terms b1 exp(-(x-b2)^2 / (2 (b3 + b4 x)^2)),
    stretched about l = 1 by active_force_width_scale."""

    width_scale: float = 1.0  # active_force_width_scale

    def value_and_derivative(self, x):
        x = (np.asarray(x, dtype=float) - 1.0) / self.width_scale + 1.0
        value = np.zeros_like(x)
        slope = np.zeros_like(x)
        for b1, b2, b3, b4 in _DEGROOTE_ACTIVE:
            spread = b3 + b4 * x
            term = b1 * np.exp(-0.5 * (x - b2) ** 2 / spread ** 2)
            value += term
            slope += term * (b2 - x) * (b3 + b2 * b4) / spread ** 3
        return value, slope / self.width_scale


@dataclass(frozen=True)
class DeGrootePassiveForceLength(Curve):
    """(exp(kPE (l-1)/e0) - offset) / (exp(kPE) - offset), kPE = 4, zero at
    l = 0.2 and negative below (OpenSim's modification of the paper's form)."""

    strain_at_one_norm_force: float = 0.6  # passive_fiber_strain_at_one_norm_force
    ignore: bool = False  # ignore_passive_fiber_force

    def value_and_derivative(self, x):
        x = np.asarray(x, dtype=float)
        if self.ignore:
            return np.zeros_like(x), np.zeros_like(x)
        k, e0 = 4.0, self.strain_at_one_norm_force
        offset = exp(k * (DEGROOTE_MIN_NORM_FIBER_LENGTH - 1.0) / e0)
        denominator = exp(k) - offset
        grow = np.exp(k * (x - 1.0) / e0)
        return (grow - offset) / denominator, k / e0 * grow / denominator


@dataclass(frozen=True)
class DeGrooteTendonForceLength(Curve):
    """c1 exp(kT (l_t - c2)) - c3, with kT from tendon_strain_at_one_norm_force."""

    strain_at_one_norm_force: float = 0.049  # tendon_strain_at_one_norm_force

    @property
    def stiffness(self) -> float:
        c1, c2, c3 = _DEGROOTE_TENDON
        return log((1.0 + c3) / c1) / (1.0 + self.strain_at_one_norm_force - c2)

    def value_and_derivative(self, x):
        c1, c2, c3 = _DEGROOTE_TENDON
        k = self.stiffness
        grow = c1 * np.exp(k * (np.asarray(x, dtype=float) - c2))
        return grow - c3, k * grow

    def inverse(self, force) -> np.ndarray:
        """Normalized tendon length at a normalized force (calcTendonForceLengthInverseCurve)."""
        c1, c2, c3 = _DEGROOTE_TENDON
        return np.log((np.asarray(force, dtype=float) + c3) / c1) / self.stiffness + c2


@dataclass(frozen=True)
class DeGrooteForceVelocity(Curve):
    """d1 log(d2 v + d3 + sqrt((d2 v + d3)^2 + 1)) + d4; note f(0) ~ 1.00003, not 1."""

    def value_and_derivative(self, x):
        d1, d2, d3, d4 = _DEGROOTE_VELOCITY
        t = d2 * np.asarray(x, dtype=float) + d3
        root = np.sqrt(t * t + 1.0)
        return d1 * np.log(t + root) + d4, d1 * d2 / root


# ---------------------------------------------------------------------------
# The generic dimensionless Hill model (muscle type "Hill": models that name no
# type). Curves after Zajac (1989) as given in the BioE215 lecture notes
# (Anderson, Delp & Mitiguy 2007; /work/shared/seeds/000):
#   active   f_L(l) = exp(-17.33 |l - 1|^3)   (the notes print the exponent
#            without its minus sign; OpenSim's
#            ActivationFiberLengthMuscle_Deprecated::evaluateForceLengthVelocityCurve
#            has the same curve with the sign)
#   passive  f_PE(l) = 3e4 exp(6 (l - 3.2))   (= 1 at l ~ 1.48)
#   velocity f_V(v) = 1.8 - 1.8 / (1 + exp((0.04 - v) / 0.18)), v normalized
#            lengthening velocity; f_V(0) = 0.99956 is used as is
#   tendon   linear, stiffness k_T = 37.5 F_iso / l_s: f_T(l_t) = 37.5 (l_t - 1)
#            for l_t > 1, zero when slack.

@dataclass(frozen=True)
class ZajacActiveForceLength(Curve):
    """Zajac (1989)'s active force-length curve."""

    def value_and_derivative(self, x):
        d = np.asarray(x, dtype=float) - 1.0
        value = np.exp(-17.33 * np.abs(d) ** 3)
        return value, -17.33 * 3.0 * d * np.abs(d) * value


@dataclass(frozen=True)
class ZajacPassiveForceLength(Curve):
    """Zajac (1989)'s passive force-length curve."""

    def value_and_derivative(self, x):
        value = 3.0e4 * np.exp(6.0 * (np.asarray(x, dtype=float) - 3.2))
        return value, 6.0 * value


@dataclass(frozen=True)
class ZajacForceVelocity(Curve):
    """The Hill model's force-velocity curve after Zajac (1989)."""

    def value_and_derivative(self, x):
        grow = np.exp((0.04 - np.asarray(x, dtype=float)) / 0.18)
        value = 1.8 - 1.8 / (1.0 + grow)
        return value, -1.8 * grow / (0.18 * (1.0 + grow) ** 2)


@dataclass(frozen=True)
class LinearTendon(Curve):
    """A linear tendon: ``stiffness`` times the strain, none when slack."""

    stiffness: float = 37.5  # normalized force per unit strain

    def value_and_derivative(self, x):
        strain = np.asarray(x, dtype=float) - 1.0
        return (np.where(strain > 0, self.stiffness * strain, 0.0),
                np.where(strain > 0, self.stiffness, 0.0))


# ---------------------------------------------------------------------------
# Curves given as OpenSim functions (SimmSpline etc.) in the model file.

@dataclass(frozen=True, eq=False)
class FunctionCurve(Curve):
    """A vectorized ``muscleopt.model.functions.Function`` of one argument,
    optionally shifted (argument x - shift), clamped in value, and zero for
    x < zero_below. The slope is a central difference (the solver only uses
    it for its Newton steps, inside a bracket)."""

    function: object
    shift: float = 0.0
    lower: float = -np.inf
    upper: float = np.inf
    zero_below: float = -np.inf
    _step: float = field(default=1e-7, repr=False)

    def _value(self, x):
        value = np.asarray(self.function(x - self.shift), dtype=float)
        # np.clip's own ufunc (np.clip itself adds ~6 us of checks a call),
        # and neither it nor the zero where they cannot act: the same values.
        if self.lower != -np.inf or self.upper != np.inf:
            value = _clip(value, self.lower, self.upper)
        if self.zero_below == -np.inf:
            return value
        return np.where(x < self.zero_below, 0.0, value)

    def __call__(self, x):
        return self._value(np.asarray(x, dtype=float))

    def value_and_derivative(self, x):
        x = np.asarray(x, dtype=float)
        h = self._step
        if not _elementwise(self.function):
            return self._value(x), (self._value(x + h) - self._value(x - h)) / (2 * h)
        # x, x + h and x - h in one evaluation (a third of the calls: the
        # equilibrium's cost on small arrays is per call); element by element
        # the same arithmetic, so the same bits.
        stacked = np.empty((3,) + x.shape)
        stacked[0] = x
        np.add(x, h, out=stacked[1, ...])
        np.subtract(x, h, out=stacked[2, ...])
        value, ahead, behind = self._value(stacked)
        return value, (ahead - behind) / (2 * h)


def _elementwise(function) -> bool:
    """Whether ``function`` evaluates each element on its own: all but
    GCVSpline, whose matrix product (BLAS) may sum in another order for
    another number of rows."""
    while isinstance(function, MultiplierFunction):
        function = function.function
    return not isinstance(function, GCVSpline)


@dataclass(frozen=True)
class SchutteExponentialPassive(Curve):
    """Schutte1993Muscle_Deprecated's passive force when the file gives no
    passive curve: exp(8 (l - 1)) / exp(4) (calcNonzeroPassiveForce)."""

    def value_and_derivative(self, x):
        value = np.exp(8.0 * (np.asarray(x, dtype=float) - 1.0)) / exp(4.0)
        return value, 8.0 * value
