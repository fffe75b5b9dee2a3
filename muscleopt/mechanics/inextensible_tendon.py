"""Muscle forces with an inextensible (rigid) tendon, given the
musculotendon length and its lengthening speed: what force sharing needs.

``active`` is OpenSim 4.6's ``calcInextensibleTendonActiveFiberForce(s, 1)``
of each type, the force per unit activation StaticOptimization uses
(StaticOptimizationTarget::prepareToOptimize), with each type's own
conventions reproduced as OpenSim has them:

* Thelen2003Muscle: fiber length from the fixed-width pennation model, the
  fiber velocity v_mt cos(alpha), F_iso f_L f_V cos(alpha); zero at or below
  the minimum fiber length. f_V is the exact inverse of calcdlceN.
* Millard2012EquilibriumMuscle (calcActiveFiberForceAlongTendon): the same
  fiber length and velocity, zero at or below the muscle's own minimum fiber
  length, F_iso f_L f_V cos(phi) with the ForceVelocityCurve; OpenSim takes
  phi from the pennation model at the *normalized* fiber length
  (calcPennationAngle(lceN)), which makes cos(phi) ~ 1: reproduced.
* DeGrooteFregly2016Muscle: mdi.activeFiberForce, F_iso f_L f_V along the
  fiber (no cos(alpha)), fiber velocity v_mt cos(alpha), no minimum length.
* RigidTendonMuscle (Muscle's base method): its fiber length rule, fiber
  velocity = path lengthening speed (no cos(alpha)), its
  force_velocity_curve, F_iso f_L f_V cos(alpha).
* Schutte1993/Delp1990 (ActivationFiberLengthMuscle_Deprecated): the
  compliant-tendon isometric force at activation 1 (computeIsometricForce,
  passive force included) times 1.8 - 1.8 / (1 + exp((0.04 - v) / 0.18)) at
  v = -cos(alpha_o) v_mt / (l_o v_max).
* Hill (muscleopt's own type): F_iso f_L f_V cos(alpha), Zajac's f_V.

``passive`` is the passive (elastic) fiber force along the tendon at the
same rigid-tendon fiber length, F_iso f_PE(l~m) cos(alpha) — Kaufman et
al.'s passive term; OpenSim's static optimization never applies it.

Velocities are lengthening positive. Units: metres, m/s, newtons.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muscleopt.mechanics import curves
from muscleopt.mechanics.pennation import EPS, SIGNIFICANT_REAL, SQRT_EPS
from muscleopt.mechanics.properties import flag, function_property, number

# RigidTendonMuscle::constructProperties: force_velocity_curve knots.
RIGID_TENDON_FORCE_VELOCITY = (
    (-1.001, -1.0, -0.95, -0.9, -0.85, -0.8, -0.75, -0.7, -0.65, -0.6, -0.55, -0.5, -0.45, -0.4,
     -0.35, -0.3, -0.25, -0.2, -0.15, -0.1, -0.05, 0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4,
     0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 1.0),
    (0.0, 0.0, 0.010417, 0.021739, 0.034091, 0.047619, 0.0625, 0.078947, 0.097222, 0.117647,
     0.140625, 0.166667, 0.196429, 0.230769, 0.270833, 0.318182, 0.375, 0.444444, 0.53125,
     0.642857, 0.791667, 1.0, 1.482014, 1.601571, 1.655791, 1.686739, 1.706751, 1.720753,
     1.731099, 1.739055, 1.745365, 1.75049, 1.754736, 1.758312, 1.761364, 1.763999, 1.766298,
     1.768321, 1.770115, 1.771717, 1.773155, 1.774455))


@dataclass(frozen=True)
class InextensibleTendonForces:
    """Per pose (P,): ``active`` the tendon force at activation 1 (N),
    ``passive`` the passive fiber force along the tendon (N)."""

    active: np.ndarray
    passive: np.ndarray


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


@dataclass(frozen=True)
class _FixedWidth:
    """MuscleFixedWidthPennationModel with its own minimum fiber length."""

    height: float  # l_o sin(alpha_o), m
    optimal_pennation: float
    maximum_pennation: float
    minimum: float  # m
    minimum_along_tendon: float

    @classmethod
    def of(cls, mechanics):
        height = mechanics.optimal_fiber_length * np.sin(mechanics.pennation_angle_at_optimal)
        maximum = mechanics.maximum_pennation_angle
        minimum = (height / np.sin(maximum) if maximum > SIGNIFICANT_REAL
                   else 0.01 * mechanics.optimal_fiber_length)
        return cls(float(height), mechanics.pennation_angle_at_optimal, maximum, float(minimum),
                   float(minimum * np.cos(maximum)))

    def fiber_length(self, musculotendon_length, tendon_length):
        along = np.asarray(musculotendon_length, dtype=float) - tendon_length
        return np.where(along >= self.minimum_along_tendon,
                        np.sqrt(self.height * self.height + along * along), self.minimum)

    def cos_pennation(self, fiber_length):
        """cos(calcPennationAngle(fiber_length)), with its clamps."""
        fiber_length = np.asarray(fiber_length, dtype=float)
        if self.optimal_pennation <= EPS:
            return np.ones_like(fiber_length)
        with np.errstate(divide="ignore"):
            sine = self.height / fiber_length
        angle = np.where((fiber_length > self.minimum) & (sine < np.sin(self.maximum_pennation)),
                         np.arcsin(np.minimum(sine, 1.0)), self.maximum_pennation)
        return np.cos(angle)


def thelen(muscle, mechanics, length, speed) -> InextensibleTendonForces:
    p = muscle.properties
    pennation = _FixedWidth.of(mechanics)
    fiber = pennation.fiber_length(length, muscle.tendon_slack_length)
    cos_pennation = pennation.cos_pennation(fiber)
    normalized = np.maximum(fiber, pennation.minimum) / muscle.optimal_fiber_length
    velocity = speed * cos_pennation / (muscle.optimal_fiber_length
                                        * muscle.max_contraction_velocity)
    factor = thelen_force_velocity(velocity, 1.0, number(p, "Af", 0.25), number(p, "Flen", 1.4),
                                   number(p, "fv_linear_extrap_threshold", 0.95))
    active = (muscle.max_isometric_force * mechanics.active_force_length(normalized) * factor
              * cos_pennation)
    passive = muscle.max_isometric_force * mechanics.passive_force_length(normalized) * cos_pennation
    return InextensibleTendonForces(np.where(fiber > pennation.minimum, active, 0.0), passive)


def millard(muscle, mechanics, length, speed) -> InextensibleTendonForces:
    from muscleopt.mechanics.millard_curves import millard_curves

    p = muscle.properties
    damped = number(p, "fiber_damping", 0.1) >= 0.001
    velocity_curve = millard_curves(p, damped=damped,
                                    rigid_tendon=flag(p, "ignore_tendon_compliance",
                                                      False)).force_velocity
    pennation = _FixedWidth.of(mechanics)
    fiber = pennation.fiber_length(length, muscle.tendon_slack_length)
    cos_pennation = pennation.cos_pennation(fiber)
    normalized = fiber / muscle.optimal_fiber_length
    velocity = speed * cos_pennation / (muscle.optimal_fiber_length
                                        * muscle.max_contraction_velocity)
    active = (muscle.max_isometric_force * mechanics.active_force_length(normalized)
              * velocity_curve(velocity) * pennation.cos_pennation(normalized))  # OpenSim's lceN
    passive = muscle.max_isometric_force * mechanics.passive_force_length(normalized) * cos_pennation
    return InextensibleTendonForces(np.where(fiber > mechanics.minimum_fiber_length, active, 0.0),
                                    passive)


def degroote(muscle, mechanics, length, speed) -> InextensibleTendonForces:
    width = muscle.optimal_fiber_length * np.sin(muscle.pennation_angle_at_optimal)
    along = np.asarray(length, dtype=float) - muscle.tendon_slack_length
    fiber = np.sqrt(along * along + width * width)
    with np.errstate(divide="ignore", invalid="ignore"):
        cos_pennation = along / fiber
    normalized = fiber / muscle.optimal_fiber_length
    velocity = speed * cos_pennation / (muscle.optimal_fiber_length
                                        * muscle.max_contraction_velocity)
    active = (muscle.max_isometric_force * mechanics.active_force_length(normalized)
              * curves.DeGrooteForceVelocity()(velocity))  # along the fiber, as OpenSim
    passive = muscle.max_isometric_force * mechanics.passive_force_length(normalized) * cos_pennation
    return InextensibleTendonForces(active, passive)


def rigid_tendon_muscle(muscle, mechanics, length, speed) -> InextensibleTendonForces:
    width = muscle.optimal_fiber_length * np.sin(muscle.pennation_angle_at_optimal)
    along = np.maximum(np.asarray(length, dtype=float) - muscle.tendon_slack_length, 0.0)
    if width > SQRT_EPS:
        fiber = np.sqrt(along * along + width * width)
        cos_pennation = along / fiber
    else:
        fiber, cos_pennation = along, np.ones_like(along)
    normalized = fiber / muscle.optimal_fiber_length
    velocity_curve = function_property(muscle.properties, "force_velocity_curve",
                                       RIGID_TENDON_FORCE_VELOCITY)
    velocity = np.asarray(speed, dtype=float) / (muscle.optimal_fiber_length
                                                 * muscle.max_contraction_velocity)
    active = (muscle.max_isometric_force * mechanics.active_force_length(normalized)
              * np.asarray(velocity_curve(velocity), dtype=float) * cos_pennation)
    passive = muscle.max_isometric_force * mechanics.passive_force_length(normalized) * cos_pennation
    return InextensibleTendonForces(active, passive)


def deprecated(muscle, mechanics, length, speed) -> InextensibleTendonForces:
    from muscleopt.mechanics.equilibrium import equilibrate_mechanics

    length = np.asarray(length, dtype=float)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        isometric = equilibrate_mechanics(mechanics, length, 1.0).tendon_force
    velocity = (-np.cos(muscle.pennation_angle_at_optimal) * np.asarray(speed, dtype=float)
                / (muscle.max_contraction_velocity * muscle.optimal_fiber_length))
    factor = 1.8 - 1.8 / (1.0 + np.exp((0.04 - velocity) / 0.18))
    return InextensibleTendonForces(isometric * factor, _width_passive(muscle, mechanics, length))


def hill(muscle, mechanics, length, speed) -> InextensibleTendonForces:
    width = mechanics.fiber_width
    along = np.maximum(np.asarray(length, dtype=float) - muscle.tendon_slack_length, 0.0)
    fiber = np.maximum(np.sqrt(along * along + width * width), mechanics.minimum_fiber_length)
    cos_pennation = np.sqrt(np.maximum(fiber * fiber - width * width, 0.0)) / fiber
    normalized = fiber / muscle.optimal_fiber_length
    velocity = speed * cos_pennation / (muscle.optimal_fiber_length
                                        * muscle.max_contraction_velocity)
    active = (muscle.max_isometric_force * mechanics.active_force_length(normalized)
              * curves.ZajacForceVelocity()(velocity) * cos_pennation)
    passive = muscle.max_isometric_force * mechanics.passive_force_length(normalized) * cos_pennation
    return InextensibleTendonForces(active, passive)


def _width_passive(muscle, mechanics, length):
    """F_iso f_PE cos(alpha) of a constant-width fiber at l_mt - l_s."""
    width = mechanics.fiber_width
    along = np.maximum(length - muscle.tendon_slack_length, 0.0)
    fiber = np.sqrt(along * along + width * width)
    with np.errstate(divide="ignore", invalid="ignore"):
        cos_pennation = np.where(fiber > 0, along / fiber, 1.0)
    normalized = fiber / muscle.optimal_fiber_length
    return muscle.max_isometric_force * mechanics.passive_force_length(normalized) * cos_pennation
