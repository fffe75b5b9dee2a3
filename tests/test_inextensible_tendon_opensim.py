"""Each muscle type's force at activation 1 with a rigid tendon equals OpenSim
4.6's Muscle.calcInextensibleTendonActiveFiberForce(s, 1), the force per unit
activation of its StaticOptimization, at random poses and speeds of
leg6dof9musc (pennated muscles) with its muscles converted to each type.
The lengths and lengthening speeds given to ours are OpenSim's, so this
checks the per-type rule alone."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from lxml import etree

from conftest import opensim_or_skip, shared_model
from muscleopt.io import read_osim
from muscleopt.mechanics.muscles import MUSCLE_TYPE_REGISTRY, mechanics_of, muscle_type

POSES = 40
COMMON = {"appliesForce", "min_control", "max_control", "GeometryPath", "optimal_force",
          "max_isometric_force", "optimal_fiber_length", "tendon_slack_length",
          "pennation_angle_at_optimal", "max_contraction_velocity"}
TYPES = [t.name for t in MUSCLE_TYPE_REGISTRY if t.opensim and t.build is not None]


def converted(source, target, type_name, extra=None):
    """leg6dof9musc with every Thelen2003Muscle turned into ``type_name``
    (the five classic parameters and the path kept; defaults for the rest,
    ``extra`` {property: text} added)."""
    tree = etree.parse(str(source))
    for element in list(tree.iter("Thelen2003Muscle")):
        element.tag = type_name
        keep = COMMON - {"optimal_force"} if type_name == "DeGrooteFregly2016Muscle" else COMMON
        for child in list(element):
            if isinstance(child.tag, str) and child.tag not in keep:
                element.remove(child)
        for tag, text in (extra or {}).items():
            etree.SubElement(element, tag).text = text
    tree.write(str(target))
    return target


# In a fresh process: OpenSim registers a file's <defaults> process-wide, and
# the converted muscles rely on the class defaults (Rajagopal's and test2's
# <defaults> change Millard's and Thelen's for the rest of a test session).
_FORCES = """
import sys, numpy as np, opensim
opensim.Logger.setLevelString("Error")
path, seed, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
rng = np.random.default_rng(seed)
model = opensim.Model(path)
state = model.initSystem()
coordinates = model.getCoordinateSet()
muscles = model.getMuscles()
names = [muscles.get(i).getName() for i in range(muscles.getSize())]
table = np.empty((4, POSES, len(names)))
for pose in range(POSES):
    for name in ("hip_flexion_r", "knee_angle_r", "ankle_angle_r"):
        coordinate = coordinates.get(name)
        low, high = coordinate.getRangeMin(), coordinate.getRangeMax()
        coordinate.setValue(state, float(rng.uniform(low, high)), False)
        coordinate.setSpeedValue(state, float(rng.uniform(-12.0, 12.0)))
    model.assemble(state)
    # The patella's speed as the coupler makes it (slope 1).
    coordinates.get("knee_angle_pat_r").setSpeedValue(
        state, coordinates.get("knee_angle_r").getSpeedValue(state))
    model.realizeDynamics(state)
    for m, name in enumerate(names):
        muscle = muscles.get(name)
        try:  # (Delp1990's getters throw)
            passive = (muscle.getMaxIsometricForce() * muscle.getPassiveForceMultiplier(state)
                       * muscle.getCosPennationAngle(state))
        except RuntimeError:
            passive = np.nan
        table[:, pose, m] = (muscle.getLength(state), muscle.getLengtheningSpeed(state),
                             muscle.calcInextensibleTendonActiveFiberForce(state, 1.0), passive)
np.savez(out, names=np.array(names), table=table)
""".replace("POSES", str(POSES))


def opensim_forces(path, seed, folder):
    """Muscle names, and per pose and muscle OpenSim's length, lengthening
    speed, F1 and passive elastic force along the tendon, at random poses."""
    out = folder / "opensim_forces.npz"
    done = subprocess.run([sys.executable, "-c", _FORCES, str(path), str(seed), str(out)],
                          cwd=folder, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    data = np.load(out)
    return [str(n) for n in data["names"]], *data["table"]


def test_every_opensim_type_is_in_force_sharing():
    assert set(TYPES) == {"Thelen2003Muscle", "Millard2012EquilibriumMuscle", "RigidTendonMuscle",
                          "DeGrooteFregly2016Muscle", "Schutte1993Muscle_Deprecated",
                          "Delp1990Muscle_Deprecated"}
    assert all(muscle_type(t).inextensible_tendon is not None for t in TYPES)
    assert muscle_type("Millard2012AccelerationMuscle").inextensible_tendon is None


# The undamped Millard model: its active curve keeps a floor of 0.1, so only
# the minimum-fiber-length rule zeroes the force of a fiber at its minimum.
# With a rigid tendon in OpenSim too, the passive force (Kaufman's term) is
# OpenSim's passive elastic fiber force along the tendon, F_iso f_PE cos(alpha)
# (its getPassiveFiberForceAlongTendon adds the damping).
RIGID = {"ignore_tendon_compliance": "true"}
CASES = [(t, None) for t in TYPES] + [("Millard2012EquilibriumMuscle", {"fiber_damping": "0"}),
                                      ("Millard2012EquilibriumMuscle", RIGID),
                                      ("DeGrooteFregly2016Muscle", RIGID)]


@pytest.mark.parametrize("type_name, extra", CASES,
                         ids=[t + ("-rigid" if e == RIGID else "-undamped" if e else "")
                              for t, e in CASES])
def test_force_per_activation_equals_opensim(type_name, extra, tmp_path, rng):
    opensim_or_skip()
    path = converted(shared_model("opensim-models/leg6dof9musc.osim"),
                     tmp_path / f"{type_name}.osim", type_name, extra)
    model = read_osim(path)
    names, lengths, speeds, expected, expected_passive = opensim_forces(
        path, int(rng.integers(2 ** 31)), tmp_path)
    rigid = type_name == "RigidTendonMuscle" or extra == RIGID
    ours = np.empty_like(expected)
    ours_passive = np.empty_like(expected)
    for m, name in enumerate(names):
        muscle = model.muscles[name]
        forces = muscle_type(type_name).inextensible_tendon(muscle, mechanics_of(muscle),
                                                            lengths[:, m], speeds[:, m])
        ours[:, m] = forces.active
        ours_passive[:, m] = forces.passive
    scale = np.array([model.muscles[n].max_isometric_force for n in names])
    error = np.abs(ours - expected) / scale
    normalized_speed = np.abs(speeds) / np.array(
        [model.muscles[n].optimal_fiber_length * model.muscles[n].max_contraction_velocity
         for n in names])
    print(f"{type_name}: max |F1 - F1_OpenSim| / F_iso = {error.max():.1e} over {POSES} poses x "
          f"{len(names)} muscles, {np.count_nonzero(expected == 0)} zero, normalized speeds up "
          f"to {normalized_speed.max():.2f}")
    assert np.count_nonzero(expected) > 0.5 * expected.size
    # Schutte/Delp: OpenSim's isometric iteration stops at 0.01 N.
    deprecated = type_name.endswith("_Deprecated")
    if type_name == "Delp1990Muscle_Deprecated":
        # Known gap: for soleus and med_gas (pennated over 15 deg, tendons
        # over 2.5 l_o) OpenSim 4.6's Delp1990 isometric iteration (which,
        # unlike Schutte's, starts at l_m = l_mt - l_s) returns up to 5 F_iso,
        # more than the fiber can carry: not a balance. Not reproduced.
        gap = np.isin(names, ["med_gas_r", "soleus_r"])
        error = error[:, ~gap]
    assert error.max() < (1e-4 if deprecated else 1e-9)
    if rigid:
        passive_error = np.abs(ours_passive - expected_passive) / scale
        print(f"  passive: max |F_p - F_p,OpenSim| / F_iso = {passive_error.max():.1e}, "
              f"largest {expected_passive.max() / scale[np.argmax(expected_passive.max(0))]:.2f} "
              f"F_iso")
        assert np.count_nonzero(expected_passive > 1e-3) > 10
        assert passive_error.max() < 1e-9


@pytest.mark.parametrize("relative", ["MuscleParamOptimizer-tests/gait2392_simbody.osim",
                                      "MuscleParamOptimizer-tests/test2_reference.osim",
                                      "opensim-models/leg6dof9musc.osim",
                                      "opensim-models/gait2392_millard2012muscle.osim"])
def test_control_limits_equal_opensim(relative):
    """The bounds of the activations: OpenSim's getMinControl/getMaxControl
    in a fresh process (gait2392_simbody, a 2.x file, writes min_control 0,
    which OpenSim drops for the Thelen default 0.01)."""
    from muscleopt.forces.sharing import control_limits

    opensim_or_skip()
    path = shared_model(relative)
    script = ("import sys, os, json, opensim\n"
              "model = opensim.Model(sys.argv[1])\n"  # kept: collecting it crashes
              "muscles = model.getMuscles()\n"
              "print(json.dumps([[muscles.get(i).getName(), muscles.get(i).getMinControl(),"
              " muscles.get(i).getMaxControl()] for i in range(muscles.getSize())]), flush=True)\n"
              "os._exit(0)\n")
    done = subprocess.run([sys.executable, "-c", script, str(path)], capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    import json
    rows = json.loads(done.stdout.strip().splitlines()[-1])
    names = [r[0] for r in rows]
    expected_low = np.array([r[1] for r in rows])
    expected_high = np.array([r[2] for r in rows])
    low, high = control_limits(read_osim(path), names)
    print(f"{path.name}: min_control {sorted(set(expected_low))}, "
          f"max_control {sorted(set(expected_high))}")
    np.testing.assert_array_equal(low, expected_low)
    np.testing.assert_array_equal(high, expected_high)
