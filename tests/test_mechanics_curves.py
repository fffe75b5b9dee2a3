"""Muscle curves against OpenSim 4.6's own evaluation, across and beyond
their domains, with the properties of real muscles in the shared models."""
from __future__ import annotations


import numpy as np
import pytest

from conftest import SHARED_MODELS as SHARED
from muscleopt.mechanics import curves, mechanics_of
from muscleopt.mechanics.millard_curves import (fiber_active_force_length_curve, fiber_force_length_curve,
                                                fiber_force_velocity_curve, tendon_force_length_curve)

osim = pytest.importorskip("opensim", reason="OpenSim's Python API is needed for these tests")
read_osim = pytest.importorskip("muscleopt.io.formats.osim", reason="the .osim reader is needed").read_osim

if not SHARED.is_dir():
    pytest.skip(f"shared models not found at {SHARED}", allow_module_level=True)

TOLERANCE = 1e-9
FIBER = np.linspace(-0.2, 2.6, 241)  # normalized fiber length, beyond every domain
TENDON = np.linspace(0.9, 1.25, 201)  # normalized tendon length
VELOCITY = np.linspace(-1.4, 1.4, 201)  # normalized fiber velocity


def _values(curve, x):
    return np.array([curve.calcValue(float(v)) for v in x])


def _millard_muscles():
    """Millard muscles with distinct curve properties from the shared models."""
    seen, chosen = set(), []
    for name in ("Rajagopal2016.osim", "gait10dof18musc.osim", "Tug_of_War_Millard.osim",
                 "gait2392_millard2012muscle.osim"):
        model = read_osim(SHARED / "opensim-models" / name)
        for muscle in model.muscles.values():
            key = repr(sorted((k, repr(v)) for k, v in muscle.properties.items()
                              if k.endswith("Curve") or k in ("fiber_damping", "ignore_tendon_compliance")))
            if key not in seen:
                seen.add(key)
                chosen.append((SHARED / "opensim-models" / name, muscle))
    return chosen


MILLARD = _millard_muscles()


def test_there_are_several_millard_property_sets():
    assert len(MILLARD) >= 3


@pytest.mark.parametrize("case", range(len(MILLARD)))
def test_millard_curves_match_the_loaded_muscle(case):
    """The curves as the loaded OpenSim muscle uses them (including
    Millard2012EquilibriumMuscle's adjustment of the active curve's minimum)."""
    path, muscle = MILLARD[case]
    model = osim.Model(str(path))
    model.initSystem()
    theirs = osim.Millard2012EquilibriumMuscle.safeDownCast(model.getMuscles().get(muscle.name))
    ours = mechanics_of(muscle)
    np.testing.assert_allclose(ours.active_force_length(FIBER),
                               _values(theirs.getActiveForceLengthCurve(), FIBER), rtol=0, atol=TOLERANCE)
    np.testing.assert_allclose(ours.passive_force_length(FIBER),
                               _values(theirs.getFiberForceLengthCurve(), FIBER), rtol=0, atol=TOLERANCE)
    if not ours.rigid_tendon:
        np.testing.assert_allclose(ours.tendon_force_length(TENDON),
                                   _values(theirs.getTendonForceLengthCurve(), TENDON), rtol=0,
                                   atol=TOLERANCE)
    assert ours.minimum_fiber_length == pytest.approx(theirs.getMinimumFiberLength(), rel=1e-14)


CUSTOM_ACTIVE = [(0.4441, 0.73, 1.8123, 0.8616, 0.1), (0.25, 0.77, 1.9, 0.75, 0.0),
                 (0.5, 0.8, 1.6, 0.5, 0.2)]
CUSTOM_FIBER = [(0.0, 0.7, None), (0.0, 0.6, None), (-0.1, 0.5, (0.3, 6.0, 0.4)), (0.1, 0.9, (0.1, 3.0, 1.0))]
CUSTOM_TENDON = [(0.049, None), (0.033, None), (0.1, None), (0.04, (40.0, 0.5, 0.8)), (0.06, (25.0, 0.9, 0.0))]
CUSTOM_VELOCITY = [(0.0, 0.25, 5.0, 0.0, 0.15, 1.4, 0.6, 0.9), (0.1, 0.3, 4.0, 0.05, 0.2, 1.8, 0.2, 0.5)]


@pytest.mark.parametrize("parameters", CUSTOM_ACTIVE)
def test_active_force_length(parameters):
    np.testing.assert_allclose(fiber_active_force_length_curve(*parameters)(FIBER),
                               _values(osim.ActiveForceLengthCurve(*parameters), FIBER),
                               rtol=0, atol=TOLERANCE)


@pytest.mark.parametrize("parameters", CUSTOM_FIBER)
def test_fiber_force_length(parameters):
    e0, e1, optional = parameters
    if optional is None:
        ours, theirs = fiber_force_length_curve(e0, e1), osim.FiberForceLengthCurve()
        theirs.setCurveStrains(e0, e1)
    else:
        ours = fiber_force_length_curve(e0, e1, *optional)
        theirs = osim.FiberForceLengthCurve(e0, e1, *optional)
    np.testing.assert_allclose(ours(FIBER), _values(theirs, FIBER), rtol=0, atol=TOLERANCE)


@pytest.mark.parametrize("parameters", CUSTOM_TENDON)
def test_tendon_force_length(parameters):
    strain, optional = parameters
    if optional is None:
        ours, theirs = tendon_force_length_curve(strain), osim.TendonForceLengthCurve(strain)
    else:
        ours = tendon_force_length_curve(strain, *optional)
        theirs = osim.TendonForceLengthCurve(strain, *optional)
    x = np.linspace(0.9, 1 + 3 * strain, 201)
    np.testing.assert_allclose(ours(x), _values(theirs, x), rtol=0, atol=TOLERANCE)


@pytest.mark.parametrize("parameters", CUSTOM_VELOCITY)
def test_force_velocity(parameters):
    np.testing.assert_allclose(fiber_force_velocity_curve(*parameters)(VELOCITY),
                               _values(osim.ForceVelocityCurve(*parameters), VELOCITY),
                               rtol=0, atol=TOLERANCE)


def _thelen_muscles():
    seen, chosen = set(), []
    for name in ("opensim-models/arm26.osim", "opensim-models/gait2392_thelen2003muscle.osim",
                 "MuscleParamOptimizer-tests/gait2392_simbody.osim"):
        model = read_osim(SHARED / name)
        for muscle in model.muscles.values():
            key = tuple(repr(muscle.properties.get(k)) for k in
                        ("FmaxTendonStrain", "FmaxMuscleStrain", "KshapeActive", "KshapePassive"))
            if key not in seen:
                seen.add(key)
                chosen.append((SHARED / name, muscle))
    return chosen


THELEN = _thelen_muscles()


@pytest.mark.parametrize("case", range(len(THELEN)))
def test_thelen_curves_match_the_loaded_muscle(case):
    """calcfal/calcfpe/calcfse through the muscle's outputs: set the fiber
    length state at 121 lengths spanning compressed to overstretched fibers
    and slack to stretched tendons."""
    path, muscle = THELEN[case]
    model = osim.Model(str(path))
    theirs = osim.Thelen2003Muscle.safeDownCast(model.getMuscles().get(muscle.name))
    state = model.initSystem()
    model.realizePosition(state)
    length = theirs.getLength(state)
    optimal = muscle.optimal_fiber_length
    tendon_strain = float(muscle.properties.get("FmaxTendonStrain", 0.04))
    # A tendon slack length that lets the sweep stretch the tendon well past
    # its toe region in this pose (same value on both sides).
    slack = (length - 0.2 * optimal) / (1 + 2.5 * tendon_strain)
    theirs.setTendonSlackLength(slack)
    state = model.initSystem()
    model.realizePosition(state)
    ours = mechanics_of(muscle, tendon_slack_length=slack)
    fibers = np.linspace(max(ours.minimum_fiber_length * 1.01, 0.05 * optimal), 2.0 * optimal, 121)
    active, passive, tendon, normalized, tendon_length = [], [], [], [], []
    for fiber in fibers:
        theirs.setActivation(state, 1.0)
        theirs.setFiberLength(state, float(fiber))
        model.realizeDynamics(state)
        active.append(theirs.getActiveForceLengthMultiplier(state))
        passive.append(theirs.getPassiveForceMultiplier(state))
        tendon.append(theirs.getTendonForce(state) / muscle.max_isometric_force)
        normalized.append(theirs.getNormalizedFiberLength(state))
        tendon_length.append(theirs.getTendonLength(state) / slack)
    normalized, tendon_length = np.array(normalized), np.array(tendon_length)
    assert normalized.min() < 0.6 and normalized.max() > 1.3
    assert tendon_length.min() < 1.0 and tendon_length.max() > 1.0 + tendon_strain
    np.testing.assert_allclose(ours.active_force_length(normalized), active, rtol=0, atol=TOLERANCE)
    np.testing.assert_allclose(ours.passive_force_length(normalized), passive, rtol=0, atol=TOLERANCE)
    np.testing.assert_allclose(ours.tendon_force_length(tendon_length), tendon, rtol=0, atol=TOLERANCE)


@pytest.mark.parametrize("properties", [dict(), dict(active_force_width_scale=1.5),
                                        dict(passive_fiber_strain_at_one_norm_force=0.45,
                                             tendon_strain_at_one_norm_force=0.08)])
def test_degroote_curves(properties):
    theirs = osim.DeGrooteFregly2016Muscle()
    for key, value in properties.items():
        getattr(theirs, f"set_{key}")(value)
    theirs.finalizeFromProperties()
    active = curves.DeGrooteActiveForceLength(properties.get("active_force_width_scale", 1.0))
    passive = curves.DeGrootePassiveForceLength(properties.get("passive_fiber_strain_at_one_norm_force", 0.6))
    tendon = curves.DeGrooteTendonForceLength(properties.get("tendon_strain_at_one_norm_force", 0.049))
    velocity = curves.DeGrooteForceVelocity()
    fiber = np.linspace(0.1, 2.2, 151)
    np.testing.assert_allclose(active(fiber), [theirs.calcActiveForceLengthMultiplier(v) for v in fiber],
                               rtol=0, atol=TOLERANCE)
    np.testing.assert_allclose(active.derivative(fiber),
                               [theirs.calcActiveForceLengthMultiplierDerivative(v) for v in fiber],
                               rtol=0, atol=1e-8)
    np.testing.assert_allclose(passive(fiber), [theirs.calcPassiveForceMultiplier(v) for v in fiber],
                               rtol=0, atol=TOLERANCE)
    np.testing.assert_allclose(tendon(TENDON), [theirs.calcTendonForceMultiplier(v) for v in TENDON],
                               rtol=0, atol=TOLERANCE)
    forces = np.linspace(0.0, 5.0, 101)
    np.testing.assert_allclose(tendon.inverse(forces),
                               [theirs.calcTendonForceLengthInverseCurve(v) for v in forces],
                               rtol=0, atol=TOLERANCE)
    np.testing.assert_allclose(velocity(VELOCITY), [theirs.calcForceVelocityMultiplier(v) for v in VELOCITY],
                               rtol=0, atol=TOLERANCE)
