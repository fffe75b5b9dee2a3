"""From a muscle description (muscleopt.model.description.Muscle) to the
resolved mechanics of its OpenSim type: curves, clamps and conventions, with
OpenSim's default for every property the file leaves out (the defaults are
those of each class's constructProperties).

Units: metres, radians, newtons.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Callable, Mapping

import numpy as np

from muscleopt.constants import ROUNDOFF_ERROR
from muscleopt.errors import ModelError, UnsupportedError
from muscleopt.mechanics import curves, inextensible_tendon, length_split, mujoco_muscle
from muscleopt.mechanics.equilibrium import (EquilibriumResult, MuscleMechanics,
                                             equilibrate_mechanics)
from muscleopt.mechanics.equilibrium import equilibrium_fiber_length as _fiber_length_of
from muscleopt.mechanics.millard_curves import millard_curves
from muscleopt.mechanics.opensim_iteration import MILLARD2012, THELEN2003
from muscleopt.mechanics.properties import common_parameters, flag, function_property, number


# Default curves of the deprecated muscles and RigidTendonMuscle
# (Schutte1993Muscle_Deprecated::constructProperties,
# Delp1990Muscle_Deprecated::setupProperties, RigidTendonMuscle::constructProperties),
# all SimmSplines of these knots.
DEFAULT_TENDON_FORCE_LENGTH = (
    (-10.0, -0.002, -0.001, 0.0, 0.00131, 0.00281, 0.00431, 0.00581, 0.00731, 0.00881, 0.0103,
     0.0118, 0.0123, 9.2, 9.201, 9.202, 20.0),
    (0.0, 0.0, 0.0, 0.0, 0.0108, 0.0257, 0.0435, 0.0652, 0.0915, 0.123, 0.161, 0.208, 0.227, 345.0,
     345.0, 345.0, 345.0))
DEFAULT_ACTIVE_FORCE_LENGTH = (
    (-5.307692, -4.307692, -1.923077, -0.884615, -0.269231, 0.230769, 0.461538, 0.52725, 0.62875,
     0.71875, 0.86125, 1.045, 1.2175, 1.43875, 1.5, 1.615385, 2.0, 2.961538, 3.692308, 5.461538,
     9.901902),
    (0.012188, 0.021899, 0.036466, 0.052493, 0.075312, 0.114158, 0.157859, 0.226667, 0.636667,
     0.856667, 0.95, 0.993333, 0.77, 0.246667, 0.193821, 0.133252, 0.072683, 0.044417, 0.036341,
     0.021899, 0.007332))
DEFAULT_PASSIVE_FORCE_LENGTH = (
    (-5.0, 0.998, 0.999, 1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.601, 1.602, 5.0),
    (0.0, 0.0, 0.0, 0.0, 0.035, 0.12, 0.26, 0.55, 1.17, 2.0, 2.0, 2.0, 2.0))


def _thelen(muscle) -> MuscleMechanics:
    # Thelen2003Muscle.cpp: constructProperties, calcfal/calcfpe/calcfse and
    # initMuscleState (equilibrium at the activation as given, fv = 1).
    p = muscle.properties
    shape_passive = number(p, "KshapePassive", 5.0)
    if not shape_passive < 700.0:  # exp(KshapePassive) must stay finite
        raise ValueError(f"<KshapePassive> {shape_passive:g} is too large (at most 700)")
    return MuscleMechanics(
        **common_parameters(muscle),
        active_force_length=curves.ThelenActiveForceLength(number(p, "KshapeActive", 0.45)),
        passive_force_length=curves.ThelenPassiveForceLength(number(p, "FmaxMuscleStrain", 0.6),
                                                             shape_passive),
        tendon_force_length=curves.ThelenTendonForceLength(number(p, "FmaxTendonStrain", 0.04)),
        pennation="fixed_width",
        maximum_pennation_angle=number(p, "maximum_pennation_angle", float(np.arccos(0.1))),
        opensim_iteration=THELEN2003,
    )


def _millard(muscle) -> MuscleMechanics:
    # Millard2012EquilibriumMuscle.cpp: constructProperties,
    # extendFinalizeFromProperties (damping switch, curve adjustments, minimum
    # fiber length), estimateMuscleFiberState with a static solution (fv = 1,
    # no damping force), setActivation (clamped to [minimum_activation, 1]).
    p = muscle.properties
    damped = number(p, "fiber_damping", 0.1) >= 0.001  # MIN_NONZERO_DAMPING_COEFFICIENT
    rigid = flag(p, "ignore_tendon_compliance", False)
    millard = millard_curves(p, damped=damped, rigid_tendon=rigid)
    minimum_activation = number(p, "minimum_activation", 0.01)
    if rigid or damped:
        minimum_activation = min(max(minimum_activation, 0.0), 1.0)
    return MuscleMechanics(
        **common_parameters(muscle),
        active_force_length=millard.active_force_length,
        passive_force_length=millard.fiber_force_length,
        tendon_force_length=None if rigid else millard.tendon_force_length,
        pennation="fixed_width",
        maximum_pennation_angle=number(p, "maximum_pennation_angle", float(np.arccos(0.1))),
        minimum_norm_active_fiber_length=millard.min_norm_active_fiber_length,
        significant_minimum=True,
        activation_bounds=(minimum_activation, 1.0),
        opensim_iteration=MILLARD2012,
    )


def _degroote(muscle) -> MuscleMechanics:
    # DeGrooteFregly2016Muscle.h/.cpp: curves, computeInitialFiberEquilibrium
    # (bisection on normalized tendon force in [0, 5], zero velocity).
    p = muscle.properties
    rigid = flag(p, "ignore_tendon_compliance", False)
    velocity = curves.DeGrooteForceVelocity()
    return MuscleMechanics(
        **common_parameters(muscle),
        active_force_length=curves.DeGrooteActiveForceLength(number(p, "active_force_width_scale", 1.0)),
        passive_force_length=curves.DeGrootePassiveForceLength(
            number(p, "passive_fiber_strain_at_one_norm_force", 0.6),
            flag(p, "ignore_passive_fiber_force", False)),
        tendon_force_length=None if rigid else curves.DeGrooteTendonForceLength(
            number(p, "tendon_strain_at_one_norm_force", 0.049)),
        force_velocity_at_rest=float(velocity(0.0)),
        pennation="width",
        maximum_norm_tendon_force=curves.DEGROOTE_MAX_NORM_TENDON_FORCE,
        fiber_force_can_be_negative=not flag(p, "ignore_passive_fiber_force", False),
    )


def _deprecated(muscle, exponential_passive_default: bool) -> MuscleMechanics:
    # Schutte1993Muscle_Deprecated / Delp1990Muscle_Deprecated::computeIsometricForce:
    # tendon force = curve(l_t/l_s - 1) for non-negative strain, active force
    # a * max(0, curve), passive max(0, curve), no force-velocity factor.
    # Schutte uses exp(8 (l - 1)) / exp(4) when the file gives no passive curve.
    # OpenSim's iteration there has no lower bound on the fiber length and can
    # return a negative one; we keep the fiber at its minimum (its width) and
    # report Status.FIBER_AT_MINIMUM, not converged.
    p = muscle.properties
    active = function_property(p, "active_force_length_curve", DEFAULT_ACTIVE_FORCE_LENGTH)
    passive = function_property(p, "passive_force_length_curve",
                        None if exponential_passive_default else DEFAULT_PASSIVE_FORCE_LENGTH)
    tendon = function_property(p, "tendon_force_length_curve", DEFAULT_TENDON_FORCE_LENGTH)
    no_tendon = muscle.tendon_slack_length < ROUNDOFF_ERROR
    return MuscleMechanics(
        **common_parameters(muscle),
        active_force_length=curves.FunctionCurve(active, lower=0.0),
        passive_force_length=(curves.SchutteExponentialPassive() if passive is None
                              else curves.FunctionCurve(passive, lower=0.0)),
        tendon_force_length=None if no_tendon else curves.FunctionCurve(tendon, shift=1.0, zero_below=1.0),
        pennation="width",
    )


def _rigid_tendon_muscle(muscle) -> MuscleMechanics:
    # RigidTendonMuscle.cpp: calcMuscleLengthInfo, computeIsometricForce
    # (velocity factor 1); passive multiplier clamped to [0, 10].
    p = muscle.properties
    return MuscleMechanics(
        **common_parameters(muscle),
        active_force_length=curves.FunctionCurve(
            function_property(p, "active_force_length_curve", DEFAULT_ACTIVE_FORCE_LENGTH)),
        passive_force_length=curves.FunctionCurve(
            function_property(p, "passive_force_length_curve", DEFAULT_PASSIVE_FORCE_LENGTH), lower=0.0, upper=10.0),
        tendon_force_length=None,
        pennation="rigid_tendon_muscle",
    )


def _hill(muscle) -> MuscleMechanics:
    # The generic dimensionless model (curves in muscleopt.mechanics.curves).
    velocity = curves.ZajacForceVelocity()
    return MuscleMechanics(
        **common_parameters(muscle),
        active_force_length=curves.ZajacActiveForceLength(),
        passive_force_length=curves.ZajacPassiveForceLength(),
        tendon_force_length=curves.LinearTendon(37.5),
        force_velocity_at_rest=float(velocity(0.0)),
        pennation="width",
    )


@dataclass(frozen=True)
class MuscleType:
    """One muscle type: its name (Muscle.type, the OpenSim class and XML
    element), how to build its mechanics, and what the readers check.

    ``build`` is None for a type that is read but not computed;
    ``lower_bounds`` are properties OpenSim refuses to load at or below these
    values (checked by the .osim reader where the file gives them);
    ``element`` is the XML element of a URDF muscles document when it is not
    ``name``; ``opensim`` is False for muscleopt's own types, which .osim
    files cannot name, ``urdf`` False for those URDF muscles documents
    cannot name; ``signed_tendon_length`` is True for a type whose tendon
    slack length is an offset that may be zero or negative (MuJoCo's
    muscle), so the fit needs only a positive optimal fiber length.
    ``inextensible_tendon`` gives the forces with a rigid
    tendon that force sharing needs, ``(muscle, mechanics,
    musculotendon_length, lengthening_speed) -> InextensibleTendonForces``
    (muscleopt.mechanics.inextensible_tendon; None: not in force sharing);
    ``minimum_control`` is the class's default min_control (Muscle's 0;
    Thelen2003 and Millard2012 set it to their default minimum activation).
    ``length_columns`` splits the type's musculotendon length at a given
    normalized fiber length, ``(mechanics, normalized_fiber_length,
    activation) -> (fiber column, tendon column)``: the mapping's linear
    system onto a target of this type (muscleopt.mechanics.length_split).
    ``operating_bounds(muscle) -> (low, high)``: the normalized fiber
    lengths the type's own checks expect the muscle to stay within (MuJoCo's
    lmin, lmax; None: no such check)."""

    name: str
    build: Callable[[Any], MuscleMechanics] | None
    lower_bounds: Mapping[str, float] = field(default_factory=dict)
    element: str = ""
    opensim: bool = True
    signed_tendon_length: bool = False
    urdf: bool = True  # False: URDF muscles documents cannot name it (MJCF's own type)
    inextensible_tendon: Callable | None = None
    minimum_control: float = 0.0
    length_columns: Callable = length_split.length_columns
    operating_bounds: Callable | None = None  # muscle -> (low, high) normalized fiber length

    @property
    def xml_element(self) -> str:
        return self.element or self.name


# The registry: every muscle type muscleopt knows. The .osim and URDF readers
# and the URDF schema derive the types they accept from it.
MUSCLE_TYPE_REGISTRY: tuple[MuscleType, ...] = (
    # Thelen2003Muscle::extendFinalizeFromProperties refuses these at or below the bound.
    MuscleType("Thelen2003Muscle", _thelen, {"FmaxTendonStrain": 0.0, "FmaxMuscleStrain": 0.0,
                                             "KshapeActive": 0.0, "KshapePassive": 0.0, "Af": 0.0,
                                             "Flen": 1.0},
               inextensible_tendon=inextensible_tendon.thelen, minimum_control=0.01),
    MuscleType("Millard2012EquilibriumMuscle", _millard,
               inextensible_tendon=inextensible_tendon.millard, minimum_control=0.01),
    MuscleType("Millard2012AccelerationMuscle", None),
    MuscleType("RigidTendonMuscle", _rigid_tendon_muscle,
               inextensible_tendon=inextensible_tendon.rigid_tendon_muscle),
    MuscleType("DeGrooteFregly2016Muscle", _degroote,
               inextensible_tendon=inextensible_tendon.degroote),
    MuscleType("Schutte1993Muscle_Deprecated", partial(_deprecated, exponential_passive_default=True),
               inextensible_tendon=inextensible_tendon.deprecated),
    MuscleType("Delp1990Muscle_Deprecated", partial(_deprecated, exponential_passive_default=False),
               inextensible_tendon=inextensible_tendon.deprecated),
    # A URDF <Muscle> names no OpenSim type: the dimensionless Hill model after Zajac (1989).
    MuscleType("Hill", _hill, element="Muscle", opensim=False,
               inextensible_tendon=inextensible_tendon.hill),
    # MJCF <muscle> (muscleopt.io.formats.mjcf): L0 and LT from range and lengthrange.
    MuscleType("MuJoCoMuscle", mujoco_muscle.build, opensim=False, signed_tendon_length=True,
               urdf=False, operating_bounds=mujoco_muscle.operating_bounds,
               inextensible_tendon=mujoco_muscle.inextensible_tendon),
)

_BY_NAME = {t.name: t for t in MUSCLE_TYPE_REGISTRY}
_BY_ELEMENT = {t.xml_element: t for t in MUSCLE_TYPE_REGISTRY}
SUPPORTED_TYPES = tuple(t.name for t in MUSCLE_TYPE_REGISTRY if t.build is not None)


def muscle_type(name: str) -> MuscleType | None:
    """The registered type called ``name`` (None if there is none)."""
    return _BY_NAME.get(name)


def muscle_type_of_element(element: str) -> MuscleType | None:
    """The registered type read from the XML element ``element``."""
    return _BY_ELEMENT.get(element)


def signed_tendon_length(name: str) -> bool:
    """Whether muscles of type ``name`` may have a tendon slack length <= 0."""
    registered = muscle_type(name)
    return registered is not None and registered.signed_tendon_length


def length_columns(muscle, normalized_fiber_length, activation=1.0, **overrides):
    """(fiber column, tendon column), each (n,): how ``muscle``'s own model
    splits its musculotendon length, l_mt = fiber column * l_o + tendon
    column * l_s, where its normalized fiber length is
    ``normalized_fiber_length`` at static equilibrium (its type's registry
    entry; muscleopt.mechanics.length_split). ``overrides`` as in
    ``mechanics_of``."""
    mechanics = mechanics_of(muscle, **overrides)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return muscle_type(muscle.type).length_columns(mechanics, normalized_fiber_length,
                                                       activation)


def mechanics_of(muscle, **overrides) -> MuscleMechanics:
    """The resolved mechanics of ``muscle``. ``overrides`` replace fields of
    the description first: any of max_isometric_force, optimal_fiber_length,
    tendon_slack_length, pennation_angle_at_optimal, type, or ``properties``
    (a mapping merged over the muscle's own)."""
    if overrides:
        properties = overrides.pop("properties", None)
        if properties:
            overrides["properties"] = {**muscle.properties, **properties}
        muscle = dataclasses.replace(muscle, **overrides)
    source = muscle.source
    registered = muscle_type(muscle.type)
    builder = None if registered is None else registered.build
    if builder is None:
        raise UnsupportedError(f"muscle type {muscle.type} is not supported (supported: "
                               f"{', '.join(SUPPORTED_TYPES)})", source.file, source.line,
                               source.element)
    try:
        return builder(muscle)
    except (ValueError, ArithmeticError) as error:  # properties that define no valid curve
        raise ModelError(str(error) or type(error).__name__, source.file, source.line,
                         source.element) from None


def equilibrate(muscle, musculotendon_length, activation=1.0, **overrides) -> EquilibriumResult:
    """Static fiber-tendon equilibrium of ``muscle`` at each musculotendon
    length (array (P,), metres) and activation (scalar or (P,)).

    Pure function of its arguments; ``overrides`` as in ``mechanics_of``
    (e.g. ``optimal_fiber_length=0.1, tendon_slack_length=0.2``)."""
    mechanics = mechanics_of(muscle, **overrides)
    # Extreme but valid curve properties overflow exp() far from the solution;
    # the solver's bracket handles that, so keep numpy quiet about it.
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return equilibrate_mechanics(mechanics, musculotendon_length, activation)


def equilibrium_fiber_length(muscle, musculotendon_length, activation=1.0, **overrides):
    """(normalized fiber length, converged) at each musculotendon length: those
    of ``equilibrate``, without computing forces a rigid tendon does not need."""
    mechanics = mechanics_of(muscle, **overrides)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _fiber_length_of(mechanics, musculotendon_length, activation)
