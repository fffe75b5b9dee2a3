"""Static equilibrium against OpenSim 4.6 at random poses inside the
coordinate ranges of every shared model, and at poses chosen where the
musculotendon lengths are short (the fiber-length lower bound active), plus
models built here for the muscle types the shared models lack
(DeGrooteFregly2016, RigidTendonMuscle, Delp1990).

Each pose is set in OpenSim and assembled; the coordinates are read back from
OpenSim (assembly moves constrained models slightly) and muscleopt computes
its own musculotendon lengths and equilibria at exactly those values.
OpenSim's equilibrium is Muscle::computeEquilibrium, muscle by muscle, at
full activation.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from conftest import MORE_MODELS
from conftest import SHARED_MODELS as SHARED
from muscleopt.kinematics.skeleton import build_skeleton, coordinate_values
from muscleopt.mechanics import Status, equilibrate_mechanics, mechanics_of
from muscleopt.paths.length import musculotendon_lengths

osim = pytest.importorskip("opensim", reason="OpenSim's Python API is needed for these tests")
read_osim = pytest.importorskip("muscleopt.io.formats.osim", reason="the .osim reader is needed").read_osim
from opensim_poses import random_independent_values  # noqa: E402

if not SHARED.is_dir():
    pytest.skip(f"shared models not found at {SHARED}", allow_module_level=True)

MODELS = sorted(str(p.relative_to(SHARED)) for p in SHARED.glob("*/*.osim")) + [
    name for name in MORE_MODELS if (SHARED / name).exists()]
POSES = 100
SHORT_POSES = 80
SEED = 20240601

# Agreement with OpenSim in normalized fiber length, at every pose, the
# fiber-length bounds included. Thelen2003/Millard2012 follow OpenSim's own
# iteration, DeGrooteFregly2016 bisects the tendon force to 1e-10,
# RigidTendon is closed form. Schutte1993/Delp1990 (computeIsometricForce)
# stop at an absolute force error of 0.01 N (ERROR_LIMIT), so OpenSim's
# values there are approximate.
TOLERANCE = {"Thelen2003Muscle": 1e-7, "Millard2012EquilibriumMuscle": 1e-7,
             "RigidTendonMuscle": 1e-7, "DeGrooteFregly2016Muscle": 1e-7,
             "Schutte1993Muscle_Deprecated": 1e-3, "Delp1990Muscle_Deprecated": 1e-3}
# OpenSim throws MuscleCannotEquilibrate where these find no balance.
THROWS_WITHOUT_EQUILIBRIUM = ("DeGrooteFregly2016Muscle",)
# Models none of whose muscles reaches a fiber-length bound inside the
# coordinate ranges (not at the shortest of 5000 random poses either).
NO_BOUND_IN_RANGE = {"MuscleParamOptimizer-tests/test2_expected.osim",
                     "MuscleParamOptimizer-tests/test2_reference.osim", "opensim-models/arm26.osim",
                     "more/opensim-models/wrist.osim"}


def opensim_equilibria(path: Path, given: dict, count: int):
    """Set each pose in OpenSim, assemble, read the coordinates back, and
    equilibrate every muscle at full activation. Returns the coordinates read
    back {name: (P,)}, the muscle names and a dict of (P, M) arrays (NaN where
    OpenSim threw)."""
    model = osim.Model(str(path))
    state = model.initSystem()
    coordinate_set = model.getCoordinateSet()
    coordinate_names = [coordinate_set.get(i).getName() for i in range(coordinate_set.getSize())]
    muscle_set = model.getMuscles()
    muscles = [muscle_set.get(i) for i in range(muscle_set.getSize())]
    deprecated = [m.getConcreteClassName().endswith("_Deprecated") for m in muscles]
    read_back = {n: np.empty(count) for n in coordinate_names}
    keys = ("length", "fiber_length", "normalized_fiber_length", "pennation_angle", "tendon_length")
    out = {k: np.full((count, len(muscles)), np.nan) for k in keys}
    for i in range(count):
        for name, values in given.items():
            coordinate_set.get(name).setValue(state, float(values[i]), False)
        model.assemble(state)
        model.realizePosition(state)
        for name in coordinate_names:
            read_back[name][i] = coordinate_set.get(name).getValue(state)
        for m in muscles:
            m.setActivation(state, 1.0)
        model.realizeVelocity(state)
        threw = []
        for m in muscles:
            try:
                m.computeEquilibrium(state)
                threw.append(False)
            except Exception:  # MuscleCannotEquilibrate
                threw.append(True)
        model.realizeDynamics(state)
        for j, m in enumerate(muscles):
            out["length"][i, j] = m.getLength(state)
            if threw[j]:
                continue
            if deprecated[j]:
                # Delp1990's length info throws; the state is what it computed.
                out["fiber_length"][i, j] = m.getStateVariableValue(state, "fiber_length")
                out["normalized_fiber_length"][i, j] = (out["fiber_length"][i, j]
                                                        / m.getOptimalFiberLength())
                continue
            out["fiber_length"][i, j] = m.getFiberLength(state)
            out["normalized_fiber_length"][i, j] = m.getNormalizedFiberLength(state)
            out["pennation_angle"][i, j] = m.getPennationAngle(state)
            out["tendon_length"][i, j] = m.getTendonLength(state)
    return read_back, [m.getName() for m in muscles], out


def compare_at_poses(path: Path, given: dict, count: int, report: dict) -> int:
    """Assert muscleopt equals OpenSim at OpenSim's assembled configurations;
    returns the number of muscle-poses with a fiber-length bound active."""
    model = read_osim(path)
    skeleton = build_skeleton(model)
    read_back, names, theirs = opensim_equilibria(path, given, count)
    coordinates = np.column_stack([read_back[n] for n in skeleton.coordinate_names])
    lengths = musculotendon_lengths(skeleton, coordinates, names)
    bound_active = 0
    for j, name in enumerate(names):
        muscle = model.muscles[name]
        mechanics = mechanics_of(muscle)
        tolerance = TOLERANCE[muscle.type]
        length = lengths[name]
        np.testing.assert_allclose(length, theirs["length"][:, j], rtol=0, atol=1e-9, err_msg=name)
        ours = equilibrate_mechanics(mechanics, length, 1.0)
        theirs_fiber = theirs["fiber_length"][:, j]
        threw = np.isnan(theirs_fiber)
        if muscle.type in THROWS_WITHOUT_EQUILIBRIUM:
            # Where OpenSim finds no tendon force in [0, 5] F_iso: ours has no
            # equilibrium either, or the tendon is slack (l_mt < l_s) and the
            # fiber at its minimum length carries no force.
            assert np.all(~ours.converged[threw] | (ours.status[threw] == Status.SLACK_TENDON)), name
        minimum = mechanics.minimum_fiber_length
        at_bound = (ours.status != Status.OK) | (np.abs(theirs_fiber - minimum) <= 1e-12 + 1e-9 * minimum)
        if muscle.type.endswith("_Deprecated"):
            # OpenSim's iteration has no lower bound: where it returns a
            # negative fiber length muscleopt reports the fiber at its minimum,
            # without an equilibrium.
            negative = theirs_fiber < 0
            assert np.all(~ours.converged[negative]), name
            assert np.all(ours.status[negative] == Status.FIBER_AT_MINIMUM), name
            compared = ~threw & ~negative
            checked = compared | negative
        else:
            compared = checked = ~threw
        bound_active += int(np.count_nonzero(at_bound & checked))
        error = np.abs(ours.normalized_fiber_length - theirs["normalized_fiber_length"][:, j])
        bad = compared & ~(error <= tolerance)
        assert not bad.any(), (
            f"{path.name} {name} ({muscle.type}): normalized fiber length {ours.normalized_fiber_length[bad][:3]}"
            f", OpenSim {theirs['normalized_fiber_length'][bad, j][:3]} (status {ours.status[bad][:3]}, "
            f"l_mt - l_s {length[bad][:3] - muscle.tendon_slack_length})")
        entry = report.setdefault(muscle.type, {"fiber": 0.0, "pennation": 0.0, "tendon": 0.0,
                                                "poses": 0, "bound": 0, "threw": 0})
        entry["fiber"] = max(entry["fiber"], float(error[compared].max(initial=0.0)))
        entry["poses"] += int(compared.sum())
        entry["bound"] += int(np.count_nonzero(at_bound & checked))
        entry["threw"] += int(threw.sum())
        if not muscle.type.endswith("_Deprecated"):
            pennation_error = np.abs(ours.pennation_angle - theirs["pennation_angle"][:, j])[compared]
            tendon_error = np.abs(ours.tendon_length - theirs["tendon_length"][:, j])[compared]
            assert np.all(pennation_error <= tolerance), name
            assert np.all(tendon_error <= tolerance * muscle.optimal_fiber_length), name
            entry["pennation"] = max(entry["pennation"], float(pennation_error.max(initial=0.0)))
            entry["tendon"] = max(entry["tendon"], float(tendon_error.max(initial=0.0)
                                                     / muscle.optimal_fiber_length))
    return bound_active


def short_poses(path: Path, count: int, seed: int, candidates: int = 5000) -> dict:
    """Poses inside the ranges where musculotendon lengths are short: for
    every muscle, the candidates whose l_mt - l_s is nearest the fiber's
    minimum length along the tendon, and the shortest."""
    model = read_osim(path)
    skeleton = build_skeleton(model)
    rng = np.random.default_rng(seed)
    given = random_independent_values(model, rng, candidates)
    lengths = musculotendon_lengths(skeleton, coordinate_values(skeleton, given, candidates))
    picks: list[int] = []
    for name, muscle in model.muscles.items():
        mechanics = mechanics_of(muscle)
        margin = lengths[name] - muscle.tendon_slack_length - mechanics.minimum_fiber_length_along_tendon
        picks += [int(np.argmin(np.abs(margin))), int(np.argmin(margin)),
                  int(np.argmin(np.abs(margin - 0.005 * muscle.optimal_fiber_length)))]
    chosen = np.array(sorted(set(picks)))
    chosen = rng.permutation(chosen)[:count]
    return {name: values[chosen] for name, values in given.items()}


@pytest.fixture(scope="module")
def report():
    summary: dict = {}
    yield summary
    lines = [f"{t}: max |d l~m| {v['fiber']:.2e}, |d alpha| {v['pennation']:.2e}, "
             f"|d l_t|/l_o {v['tendon']:.2e}; {v['poses']} muscle-poses compared, {v['bound']} "
             f"with a fiber-length bound active, {v['threw']} where OpenSim threw"
             for t, v in sorted(summary.items())]
    print("\nagreement with OpenSim:\n  " + "\n  ".join(lines))


@pytest.mark.parametrize("relative_path", MODELS)
def test_random_poses_match_opensim(relative_path, report):
    path = SHARED / relative_path
    rng = np.random.default_rng(SEED)
    given = random_independent_values(read_osim(path), rng, POSES)
    compare_at_poses(path, given, POSES, report)


@pytest.mark.parametrize("relative_path", MODELS)
def test_short_muscles_match_opensim_at_their_bounds(relative_path, report):
    """Poses chosen where the musculotendon lengths are short: the lower
    bound of the fiber length is active in some of them (counted)."""
    path = SHARED / relative_path
    given = short_poses(path, SHORT_POSES, SEED)
    count = len(next(iter(given.values())))
    bound_active = compare_at_poses(path, given, count, report)
    if relative_path in NO_BOUND_IN_RANGE:
        assert bound_active == 0, f"{relative_path} does reach a bound: test it (NO_BOUND_IN_RANGE)"
    else:
        assert bound_active > 0, f"{relative_path}: no pose with a fiber-length bound active"


def _rewrite(source: Path, target: Path, substitutions) -> Path:
    text = source.read_text()
    for pattern, replacement in substitutions:
        text = re.sub(pattern, replacement, text)
    target.write_text(text)
    return target


@pytest.fixture(scope="module")
def built_models(tmp_path_factory):
    """Models with the muscle types the shared files lack."""
    directory = tmp_path_factory.mktemp("mechanics_models")
    arm26 = SHARED / "opensim-models" / "arm26.osim"
    # Tendons 30% longer, so that some muscles go slack inside the ranges.
    longer_tendons = (r"<tendon_slack_length>\s*([^<\s]+)\s*</tendon_slack_length>",
                      lambda m: f"<tendon_slack_length>{1.3 * float(m.group(1))!r}</tendon_slack_length>")
    models = {
        "RigidTendonMuscle": _rewrite(arm26, directory / "arm26_rigid.osim",
                                      [("Thelen2003Muscle", "RigidTendonMuscle"), longer_tendons]),
        "Delp1990Muscle_Deprecated": _rewrite(arm26, directory / "arm26_delp.osim",
                                              [("Thelen2003Muscle", "Delp1990Muscle_Deprecated"),
                                               longer_tendons]),
    }
    # DeGrooteFregly2016 from OpenSim's own converter, on a pennated variant of
    # gait10dof18musc with some non-default properties.
    model = osim.Model(str(SHARED / "opensim-models" / "gait10dof18musc.osim"))
    osim.DeGrooteFregly2016Muscle.replaceMuscles(model)
    for i in range(model.getMuscles().getSize()):
        muscle = osim.DeGrooteFregly2016Muscle.safeDownCast(model.getMuscles().get(i))
        muscle.setPennationAngleAtOptimalFiberLength(0.05 * (i % 7))
        if i % 3 == 1:
            muscle.set_active_force_width_scale(1.4)
            muscle.set_tendon_strain_at_one_norm_force(0.06)
        if i % 5 == 2:
            muscle.set_passive_fiber_strain_at_one_norm_force(0.5)
        if i % 6 == 5:
            muscle.set_ignore_tendon_compliance(True)
    model.finalizeFromProperties()
    path = directory / "gait10dof18musc_degroote.osim"
    model.printToXML(str(path))
    models["DeGrooteFregly2016Muscle"] = path
    return models


@pytest.mark.parametrize("muscle_type", ["RigidTendonMuscle", "Delp1990Muscle_Deprecated",
                                         "DeGrooteFregly2016Muscle"])
def test_built_models_match_opensim(muscle_type, built_models, report):
    path = built_models[muscle_type]
    model = read_osim(path)
    assert {m.type for m in model.muscles.values()} == {muscle_type}
    rng = np.random.default_rng(SEED)
    compare_at_poses(path, random_independent_values(model, rng, POSES), POSES, report)
    given = short_poses(path, SHORT_POSES, SEED)
    bound_active = compare_at_poses(path, given, len(next(iter(given.values()))), report)
    assert bound_active > 0
