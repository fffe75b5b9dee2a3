"""The maximum isometric force of the subject's muscles, a step after the fit.

A Hill-type muscle's maximum isometric force is its specific tension times
its physiological cross-sectional area: F_o = sigma * PCSA = sigma * V / l_o
(Zajac 1989). When the fit changes l_o and F_o stays as it was, the muscle
silently gets another volume. Two ways to give the subject its own F_o:

- ``volume``: each muscle keeps the reference's share of the total
  lower-limb muscle volume, which grows with height times mass (Handsfield
  et al. 2014, in the form used by Rajagopal et al. 2016):
  V_T = 47.05 * h * m + 1289.6, so
  F_new = F_ref * (V_T,subject / V_T,reference) * (l_o,ref / l_o,new).
- ``mass``: F_new = F_ref * (m_subject / m_reference)^(2/3) (van der Krogt
  et al. 2016, as PredSim scales its models).

``scale_forces(result, ForceSettings(...))`` returns the ``ScaleResult``
with a ``ForceScaling`` attached; its writer then also writes
``max_isometric_force``. Muscles the mapping skipped keep their force.

Units: newtons, metres, kilograms; specific tension in N/cm^2 and volumes
in cm^3, as the literature states them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from muscleopt.errors import UserError
from muscleopt.mapping.settings import SettingError, _finite

METHODS = ("none", "volume", "mass")
# Total lower-limb muscle volume (cm^3) = slope * height (m) * mass (kg) + intercept.
VOLUME_SLOPE = 47.05
VOLUME_INTERCEPT = 1289.6
MASS_EXPONENT = 2.0 / 3.0
SPECIFIC_TENSION = 60.0  # N/cm^2, as Rajagopal et al. 2016
CM_PER_M = 100.0

# What each method needs, and what each value is (for the messages).
_NEEDS = {"none": (), "volume": ("height", "mass", "reference_height", "reference_mass"),
          "mass": ("mass", "reference_mass")}
_WHAT = {"height": "the subject's height, m", "mass": "the subject's body mass, kg",
         "reference_height": "the height of the reference model's subject, m",
         "reference_mass": "the body mass of the reference model's subject, kg"}


def used_by(method: str) -> tuple[str, ...]:
    """The subject and reference values (ForceSettings fields) ``method`` uses."""
    return _NEEDS.get(method, ())


class MissingSettingError(SettingError):
    """A value the force scaling ``method`` needs was not given."""

    def __init__(self, field: str, method: str):
        self.field, self.method, self.value = field, method, None
        self.requirement = f"given for force scaling {method!r} ({_WHAT[field]})"
        UserError.__init__(self, f"{field} is required by force scaling {method!r} "
                                 f"({_WHAT[field]})")

    def say(self, name: str, value=None, method_name: str = "force scaling") -> str:
        """The message with the setting called ``name`` and the method
        setting called ``method_name`` (the CLI: --height, --force-scaling)."""
        return f"{name} is required by {method_name} {self.method} ({_WHAT[self.field]})"


def _positive(field: str, value, unit: str) -> float:
    requirement = f"a positive, finite number ({unit})"
    number = _finite(field, value, requirement)
    if number <= 0:
        raise SettingError(field, requirement, value)
    return number


@dataclass(frozen=True)
class ForceSettings:
    """How the subject's maximum isometric forces are found. Its own object,
    beside ScaleSettings: it changes nothing the reference is sampled with,
    so a reference plan (or its cache) serves every force setting."""

    method: str = "none"  # none | volume | mass
    height: float | None = None  # the subject's, m
    mass: float | None = None  # the subject's, kg
    reference_height: float | None = None  # the reference model's subject's, m
    reference_mass: float | None = None  # the reference model's subject's, kg
    specific_tension: float = SPECIFIC_TENSION  # N/cm^2; only the reported volumes use it

    def __post_init__(self):
        set_ = object.__setattr__  # frozen: normalize in place once, at construction
        if self.method not in METHODS:
            raise SettingError("method", f"one of {', '.join(METHODS)}", self.method)
        for field, unit in (("height", "m"), ("mass", "kg"), ("reference_height", "m"),
                            ("reference_mass", "kg")):
            value = getattr(self, field)
            if value is not None:
                set_(self, field, _positive(field, value, unit))
        set_(self, "specific_tension",
             _positive("specific_tension", self.specific_tension, "N/cm^2"))
        for field in _NEEDS[self.method]:
            if getattr(self, field) is None:
                raise MissingSettingError(field, self.method)

    @property
    def enabled(self) -> bool:
        return self.method != "none"

    def ratio(self) -> float:
        """The factor on the reference's force before the l_o correction:
        V_T,subject / V_T,reference (volume) or (m / m_ref)^(2/3) (mass)."""
        if self.method == "volume":
            return (total_muscle_volume(self.height, self.mass)
                    / total_muscle_volume(self.reference_height, self.reference_mass))
        if self.method == "mass":
            return (self.mass / self.reference_mass) ** MASS_EXPONENT
        return 1.0


def total_muscle_volume(height: float, mass: float) -> float:
    """Total lower-limb muscle volume (cm^3) of a person of ``height`` (m)
    and ``mass`` (kg), after Handsfield et al. 2014."""
    return VOLUME_SLOPE * height * mass + VOLUME_INTERCEPT


def volume_scaled_force(reference_force: float, reference_optimal_fiber_length: float,
                        optimal_fiber_length: float, volume_ratio: float) -> float:
    """F_o of a muscle whose volume is the reference's times ``volume_ratio``
    (V_subject / V_reference) and whose optimal fiber length is
    ``optimal_fiber_length``: F = sigma V / l_o, with sigma unchanged."""
    return reference_force * volume_ratio * (reference_optimal_fiber_length / optimal_fiber_length)


def mass_scaled_force(reference_force: float, mass: float, reference_mass: float) -> float:
    """F_o scaled with body mass to the power 2/3 (van der Krogt et al. 2016)."""
    return reference_force * (mass / reference_mass) ** MASS_EXPONENT


def muscle_volume(force: float, optimal_fiber_length: float,
                  specific_tension: float = SPECIFIC_TENSION) -> float:
    """V = F_o l_o / sigma, in cm^3 (F_o in N, l_o in m, sigma in N/cm^2)."""
    return force / specific_tension * optimal_fiber_length * CM_PER_M


SCALED, UNCHANGED = "scaled", "unchanged"


@dataclass(frozen=True)
class MuscleForce:
    """One muscle's maximum isometric force before and after (N), and its
    volume V = F l_o / sigma before and after (cm^3)."""

    muscle: str
    status: str  # scaled | unchanged
    method: str  # the method applied to this muscle: none for an unchanged one
    reason: str  # why unchanged, or a remark on the scaling
    reference_max_isometric_force: float
    max_isometric_force_before: float
    max_isometric_force: float
    volume_before: float
    volume: float


@dataclass(frozen=True)
class ForceScaling:
    """The force scaling of a ScaleResult: its settings and one MuscleForce
    per muscle of the result, in the same order."""

    settings: ForceSettings
    ratio: float  # V_T,subject / V_T,reference, or (m / m_ref)^(2/3), or 1
    muscles: tuple[MuscleForce, ...]

    def of(self, muscle: str) -> MuscleForce:
        for entry in self.muscles:
            if entry.muscle == muscle:
                return entry
        raise KeyError(muscle)

    @property
    def scaled(self) -> tuple[MuscleForce, ...]:
        return tuple(m for m in self.muscles if m.status == SCALED)


def force_scaling(result, settings: ForceSettings) -> ForceScaling:
    """The maximum isometric force of each muscle of ``result`` (a
    ScaleResult) under ``settings``; its reference and target give F_ref,
    l_o,ref and the target's values before, its fit l_o,new."""
    ratio = settings.ratio()
    sigma = settings.specific_tension
    entries = []
    for muscle in result.muscles:
        reference = result.reference.muscles[muscle.muscle]
        target = result.target.muscles.get(muscle.target_muscle)
        before = target.max_isometric_force if target is not None else math.nan
        length_before = muscle.target_optimal_fiber_length_before
        if target is not None and math.isnan(length_before):
            length_before = target.optimal_fiber_length
        volume_before = muscle_volume(before, length_before, sigma)
        common = dict(muscle=muscle.muscle,
                      reference_max_isometric_force=reference.max_isometric_force,
                      max_isometric_force_before=before, volume_before=volume_before)
        if not settings.enabled or not muscle.is_optimized:
            reason = ""
            if settings.enabled:
                reason = (f"max_isometric_force kept: the muscle was {muscle.status} by the "
                          "mapping" + (f" ({muscle.reason})" if muscle.reason else ""))
            entries.append(MuscleForce(status=UNCHANGED, method="none", reason=reason,
                                       max_isometric_force=before, volume=volume_before,
                                       **common))
            continue
        length = muscle.optimal_fiber_length
        if settings.method == "volume":
            force = volume_scaled_force(reference.max_isometric_force,
                                        reference.optimal_fiber_length, length, ratio)
        else:
            force = mass_scaled_force(reference.max_isometric_force, settings.mass,
                                      settings.reference_mass)
        reason = ""
        if before != reference.max_isometric_force:
            reason = (f"scaled from the reference's {reference.max_isometric_force:.6g} N; the "
                      f"target had {before:.6g} N")
        entries.append(MuscleForce(status=SCALED, method=settings.method, reason=reason,
                                   max_isometric_force=force,
                                   volume=muscle_volume(force, length, sigma), **common))
    return ForceScaling(settings, ratio, tuple(entries))


def scale_forces(result, settings: ForceSettings):
    """``result`` (a ScaleResult) with the subject's maximum isometric
    forces under ``settings`` attached (``result.forces``); its
    parameters(), model_bytes() and optimized_model() then carry
    max_isometric_force of each optimized muscle (unless the method is
    none), and its report the forces and volumes before and after."""
    return replace(result, forces=force_scaling(result, settings))
