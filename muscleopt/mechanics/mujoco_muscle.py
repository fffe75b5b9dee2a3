"""MuJoCo's muscle (``<muscle>``, or ``<general>`` with gaintype and biastype
muscle), after ``mju_muscleGain``/``mju_muscleBias`` in MuJoCo's
engine_util_misc.c.

MuJoCo's muscle has a rigid tendon and no pennation. With ``range`` = [r0,
r1] (normalized operating range) and ``lengthrange`` = [lr0, lr1] (actuator
lengths), the optimal length is L0 = (lr1 - lr0) / (r1 - r0) and an actuator
length l has the normalized length r0 + (l - lr0) / L0 = (l - LT) / L0, with
LT = lr0 - r0 L0. The reader stores L0 as ``optimal_fiber_length`` and LT as
``tendon_slack_length``: the "equilibrium" is then a rigid tendon of length
LT and an unpennate fiber of length l - LT, so the fit's system
[l~, 1] [L0, LT] = l_target holds as for any muscle (normalized tendon length
LT / LT = 1). LT is an offset, not a physical tendon: it may be zero or
negative (the type's ``signed_tendon_length``).

Forces: F = force (or scale / acc0 when force < 0, as the file says), active
F a FL(l~) FV(0) with FV(0) = 1, passive F FP(l~). For force sharing
(:func:`inextensible_tendon`): MuJoCo's actuator force is gain(l, v) act +
bias(l), both negative (a pull shortens the actuator); here they are the
tension per unit activation F FL(l~) FV(v~) and the passive tension F FP(l~),
with v~ = v / (L0 vmax) and v the actuator's lengthening speed.

The pose filter applies as to every muscle: poses with l~ <= 0.5 are left
out of the fit (and --fiber-range narrows further). It rarely bites: the
lengthrange spans the joint ranges, so l~ stays near [range0, range1]
(typically [0.75, 1.05]); and where it does, MuJoCo's default lmin = 0.5 is
exactly where its active force vanishes, the paper's reason for the filter.

Units: metres, newtons.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muscleopt.mechanics.curves import Curve
from muscleopt.mechanics.equilibrium import MuscleMechanics
from muscleopt.mechanics.inextensible_tendon import InextensibleTendonForces
from muscleopt.mechanics.properties import common_parameters, number

# mjMINVAL: MuJoCo's floor on divisors.
MINIMUM_VALUE = 1e-15


@dataclass(frozen=True)
class MujocoActiveForceLength(Curve):
    """mju_muscleGainLength: two half-quadratics each side of 1, zero outside [lmin, lmax]."""

    lmin: float = 0.5
    lmax: float = 1.6

    def value_and_derivative(self, x):
        x = np.asarray(x, dtype=float)
        low, high = self.lmin, self.lmax
        a, b = 0.5 * (low + 1.0), 0.5 * (1.0 + high)
        pieces = [
            (x < low, 0.0 * x, 0.0 * x),
            (x <= a, *_half_square(x - low, max(MINIMUM_VALUE, a - low), 1.0)),
            (x <= 1.0, *_one_minus_half_square(1.0 - x, max(MINIMUM_VALUE, 1.0 - a), -1.0)),
            (x <= b, *_one_minus_half_square(x - 1.0, max(MINIMUM_VALUE, b - 1.0), 1.0)),
            (x <= high, *_half_square(high - x, max(MINIMUM_VALUE, high - b), -1.0)),
        ]
        value = np.select([p[0] for p in pieces], [p[1] for p in pieces], 0.0)
        slope = np.select([p[0] for p in pieces], [p[2] for p in pieces], 0.0)
        return value, slope


def _half_square(offset, width, sign):
    t = offset / width
    return 0.5 * t * t, sign * t / width


def _one_minus_half_square(offset, width, sign):
    t = offset / width
    return 1.0 - 0.5 * t * t, -sign * t / width


@dataclass(frozen=True)
class MujocoPassiveForceLength(Curve):
    """mju_muscleBias: zero up to 1, half-quadratic to b = (1 + lmax) / 2, then linear; times fpmax."""

    lmax: float = 1.6
    fpmax: float = 1.3

    def value_and_derivative(self, x):
        x = np.asarray(x, dtype=float)
        b = 0.5 * (1.0 + self.lmax)
        width = max(MINIMUM_VALUE, b - 1.0)
        t = (x - 1.0) / width
        value = np.where(x <= 1.0, 0.0, np.where(x <= b, 0.5 * t * t, 0.5 + (x - b) / width))
        slope = np.where(x <= 1.0, 0.0, np.where(x <= b, t / width, 1.0 / width))
        return self.fpmax * value, self.fpmax * slope


def operating_bounds(muscle) -> tuple[float, float]:
    """[lmin, lmax]: the normalized lengths outside which MuJoCo's muscle
    produces no active force (mju_muscleGain)."""
    p = muscle.properties
    return number(p, "lmin", 0.5), number(p, "lmax", 1.6)


def build(muscle) -> MuscleMechanics:
    p = muscle.properties
    return MuscleMechanics(
        **common_parameters(muscle),
        active_force_length=MujocoActiveForceLength(number(p, "lmin", 0.5), number(p, "lmax", 1.6)),
        passive_force_length=MujocoPassiveForceLength(number(p, "lmax", 1.6),
                                                      number(p, "fpmax", 1.3)),
        tendon_force_length=None,
        # Fiber length = l - LT, tendon length LT always, as RigidTendonMuscle's rule
        # (without pennation); the fiber length is floored at zero.
        pennation="rigid_tendon_muscle",
    )


def force_velocity(normalized_velocity, fvmax: float) -> np.ndarray:
    """mju_muscleGain's velocity curve: 0 at v~ <= -1, (v~ + 1)^2 up to 0,
    then fvmax - (y - v~)^2 / y up to y = fvmax - 1, fvmax beyond."""
    v = np.asarray(normalized_velocity, dtype=float)
    y = fvmax - 1.0
    return np.select([v <= -1.0, v <= 0.0, v <= y],
                     [0.0 * v, (v + 1.0) * (v + 1.0),
                      fvmax - (y - v) * (y - v) / max(MINIMUM_VALUE, y)], fvmax)


def inextensible_tendon(muscle, mechanics, length, speed) -> InextensibleTendonForces:
    """MuJoCo's muscle force at actuator length ``length`` and lengthening
    speed ``speed`` (actuator units, gear included): ``active`` = -gain =
    F FL FV per unit activation, ``passive`` = -bias = F FP, in MuJoCo's
    arithmetic (mju_muscleGain, mju_muscleBias: normalized length
    range0 + (l - lr0) / L0)."""
    p = muscle.properties
    range0, range1 = p["range"]
    low, high = p["lengthrange"]
    optimal = (high - low) / max(MINIMUM_VALUE, range1 - range0)
    normalized = range0 + (np.asarray(length, dtype=float) - low) / max(MINIMUM_VALUE, optimal)
    velocity = np.asarray(speed, dtype=float) / max(MINIMUM_VALUE, optimal * p["vmax"])
    force = muscle.max_isometric_force
    active = force * mechanics.active_force_length(normalized) * force_velocity(velocity,
                                                                                p["fvmax"])
    passive = force * mechanics.passive_force_length(normalized)
    return InextensibleTendonForces(np.asarray(active, dtype=float),
                                    np.asarray(passive, dtype=float))
