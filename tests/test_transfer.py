"""Mapping across muscle models (issue 22): the target's own muscle model
splits its musculotendon length at the reference's normalized fiber length,
and scale's residual (as normalized fiber length) is what assess measures."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import SAMPLE_MODELS, sample_generator, shared_model
from muscleopt.assess import assess_models
from muscleopt.mapping.scale import plan_reference, scale
from muscleopt.mechanics.length_split import tendon_stretch
from muscleopt.mechanics.muscles import equilibrate, length_columns

REFERENCE = SAMPLE_MODELS / "leg_reference.osim"
TARGET = SAMPLE_MODELS / "leg_target.osim"
OSIM_TYPES = ("Millard2012EquilibriumMuscle", "Thelen2003Muscle")


def bench_transfer():
    """benchmarks/bench_transfer.py, imported once (its OpenSim and MuJoCo oracles)."""
    import importlib.util
    import sys

    if "bench_transfer" not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            "bench_transfer", Path(__file__).resolve().parents[1] / "benchmarks" / "bench_transfer.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules["bench_transfer"] = module
        spec.loader.exec_module(module)
    return sys.modules["bench_transfer"]


def retyped(tmp_path: Path, source: Path, new_type: str, name: str | None = None) -> Path:
    """``source`` with every Millard2012 and Thelen2003 muscle made ``new_type``
    (their properties that the new type lacks are ignored by the reader, as
    OpenSim ignores them)."""
    text = source.read_text()
    for old in OSIM_TYPES:
        text = text.replace(old, new_type)
    path = tmp_path / (name or f"{source.stem}_{new_type}{source.suffix}")
    path.write_text(text)
    return path


@pytest.mark.parametrize("model", ["leg", "leg_degroote", "gait2392_thelen", "rajagopal"])
def test_the_columns_of_the_reference_own_model_are_eq6(model, tmp_path):
    # The reference's own model, asked to split its length at its own
    # equilibrium's l~m, gives back that equilibrium's l~m cos(alpha) and l~t:
    # the general rule reduces to Modenese et al.'s eq. 6 when the types match.
    path = {"leg": REFERENCE,
            "leg_degroote": retyped(tmp_path, REFERENCE, "DeGrooteFregly2016Muscle")
            if model == "leg_degroote" else None,
            "gait2392_thelen": shared_model("opensim-models/gait2392_thelen2003muscle.osim")
            if model == "gait2392_thelen" else None,
            "rajagopal": shared_model("opensim-models/Rajagopal2016.osim")
            if model == "rajagopal" else None}[model]
    plan = plan_reference(path, n_eval=4)
    compliant = 0
    for name, sample in plan.samples.items():
        used = sample.used
        fiber, tendon = length_columns(plan.model.muscles[name], sample.normalized_fiber_length[used])
        np.testing.assert_allclose(fiber, sample.fiber_on_tendon[used], rtol=0, atol=1e-12)
        np.testing.assert_allclose(tendon, sample.normalized_tendon_length[used], rtol=0, atol=2e-9)
        compliant += bool(np.ptp(tendon) > 1e-4)
    assert compliant >= 5  # real tendon strains, not a column of ones


def test_a_rigid_tendon_splits_at_one_and_a_slack_force_stretches_nothing():
    from muscleopt.io.models import read_model
    from muscleopt.mechanics.curves import ThelenTendonForceLength
    muscle = read_model(REFERENCE).muscles["soleus_r"]
    fiber = np.array([0.6, 1.0, 1.3])
    _, tendon = length_columns(muscle, fiber, type="RigidTendonMuscle")
    assert np.array_equal(tendon, np.ones(3))
    curve = ThelenTendonForceLength(0.04)
    stretch = tendon_stretch(curve, np.array([-1.0, 0.0, 0.5, 1.0, 3.0]))
    assert stretch[0] == 1.0 and stretch[1] == 1.0
    np.testing.assert_allclose(curve(stretch[2:]), [0.5, 1.0, 3.0], rtol=0, atol=1e-12)
    assert stretch[3] == pytest.approx(1.04, abs=1e-12)  # F = F_iso at the strain FmaxTendonStrain


def _floor(muscle, length, reference_fiber, start):
    """The least RMSE of the target's own normalized fiber length (its
    equilibrium) against the reference's that any (l_o, l_s) reaches at these
    poses: a direct nonlinear least squares (scipy), started from the
    target's values before the fit."""
    from scipy.optimize import least_squares

    def residual(values):
        state = equilibrate(muscle, length, optimal_fiber_length=values[0],
                            tendon_slack_length=values[1])
        return state.normalized_fiber_length - reference_fiber

    best = least_squares(residual, start, x_scale=start, xtol=1e-14, ftol=1e-14, gtol=1e-14,
                         bounds=([1e-4, 1e-4], [np.inf, np.inf]))
    return float(np.sqrt(np.mean(best.fun ** 2)))


@pytest.mark.parametrize("new_type,bound", [("RigidTendonMuscle", 1.03),
                                            ("DeGrooteFregly2016Muscle", 1.25)])
def test_a_target_of_another_type_reaches_the_floor_of_its_own_model(new_type, bound, tmp_path):
    # Millard/Thelen reference onto a target of another type: the fit of the
    # target's own split comes within ``bound`` times (+1e-5) the best
    # normalized fiber length RMSE the target's model allows at these poses
    # (measured: rigid 1.0001-1.022, DeGroote 1.001-1.21: the fit weighs
    # lengths, not fiber lengths). Eq. 6 with the reference's tendon strains
    # breaks both (rigid 1.9x-22x; DeGroote up to 3.7x).
    target = retyped(tmp_path, TARGET, new_type)
    result = scale(REFERENCE, target, n_eval=5)
    plan = plan_reference(REFERENCE, n_eval=5)
    from muscleopt.io.models import read_model
    from muscleopt.kinematics.skeleton import build_skeleton
    from muscleopt.mapping.sampling import design_lengths
    model = read_model(target)
    skeleton = build_skeleton(model)
    for muscle in result.optimized:
        sample = plan.samples[muscle.muscle]
        design = plan.designs[muscle.coordinates]
        length = design_lengths(skeleton, design, [muscle.muscle])[muscle.muscle][sample.used]
        own = model.muscles[muscle.muscle]
        floor = _floor(own, length, sample.normalized_fiber_length[sample.used],
                       np.array([own.optimal_fiber_length, own.tendon_slack_length]))
        assert muscle.split == "target"
        assert muscle.fiber_rmse <= bound * floor + 1e-5, (muscle.muscle, muscle.fiber_rmse, floor)
    assert len(result.optimized) == 13


def _assess_against_report(reference, target, tmp_path, n, **options):
    result = scale(reference, target, n_eval=n, **options)
    output = tmp_path / f"optimized{Path(target).suffix}"
    output.write_bytes(result.model_bytes())
    assessed = assess_models(reference, [output], n_error=n, **options).report()
    report = result.report().set_index("muscle")
    compared = 0
    for row in assessed[assessed.status == "assessed"].itertuples():
        if report.status[row.muscle] != "optimized":
            continue
        assert report.rmse_normalized_fiber_length[row.muscle] == pytest.approx(row.rmse, rel=1e-9,
                                                                               abs=1e-12), row.muscle
        compared += 1
    return result, compared


@pytest.mark.parametrize("new_type", ["RigidTendonMuscle", "DeGrooteFregly2016Muscle"])
def test_scale_residual_is_assess_rmse_between_opensim_types(new_type, tmp_path):
    # Millard/Thelen reference onto RigidTendonMuscle / DeGrooteFregly2016 targets.
    target = retyped(tmp_path, TARGET, new_type)
    result, compared = _assess_against_report(REFERENCE, target, tmp_path, 4)
    assert compared == len(result.optimized) >= 10
    assert all(m.split == "target" for m in result.optimized)
    assert np.median([m.fiber_rmse for m in result.optimized]) < 0.02


def test_scale_residual_is_assess_rmse_thelen_onto_degroote(tmp_path):
    reference = shared_model("opensim-models/gait2392_thelen2003muscle.osim")
    target = retyped(tmp_path, reference, "DeGrooteFregly2016Muscle")
    muscles = ["soleus_r", "med_gas_r", "rect_fem_r", "tib_ant_r", "vas_int_r"]
    result, compared = _assess_against_report(reference, target, tmp_path, 4, muscles=muscles)
    assert compared == 5
    # Same geometry, other curves: the target's own split comes close to the
    # reference's fiber lengths (0.0015-0.034 measured).
    assert max(m.fiber_rmse for m in result.optimized) < 0.05


def test_scale_residual_is_assess_rmse_opensim_onto_urdf(tmp_path):
    # The URDF arm's .osim twin as reference (Thelen2003 and Millard2012), the
    # URDF target with its muscles made the generic Hill <Muscle>.
    make = sample_generator("make_sample_urdf")
    reference = tmp_path / "arm_reference.osim"
    reference.write_text(make.osim_text(make.reference_arm()))
    text = (SAMPLE_MODELS / "arm_target.urdf").read_text()
    for old in OSIM_TYPES:
        text = text.replace(f"<{old} ", "<Muscle ").replace(f"</{old}>", "</Muscle>")
    hill = tmp_path / "arm_target_hill.urdf"
    hill.write_text(text)
    result, compared = _assess_against_report(reference, hill, tmp_path, 4)
    assert compared == len(result.optimized) >= 8
    assert {m.split for m in result.optimized} == {"target"}


def test_the_same_type_keeps_eq6_and_its_fiber_residual_where_it_is_free(tmp_path):
    # Same type: eq. 6 (the reference's columns). A compliant target's fiber
    # residual is left to assess (NaN: it would cost a second equilibrium); a
    # rigid one's is computed, here against the target's own equilibrium.
    result = scale(REFERENCE, TARGET, n_eval=4)
    assert all(m.split == "reference" and np.isnan(m.fiber_rmse) for m in result.optimized)
    reference = retyped(tmp_path, REFERENCE, "RigidTendonMuscle")
    target = retyped(tmp_path, TARGET, "RigidTendonMuscle")
    result = scale(reference, target, n_eval=4)
    soleus = next(m for m in result.optimized if m.muscle == "soleus_r")
    assert soleus.split == "reference"
    plan = plan_reference(reference, n_eval=4)
    from muscleopt.io.models import read_model
    from muscleopt.kinematics.skeleton import build_skeleton
    from muscleopt.mapping.sampling import design_lengths
    model = read_model(target)
    sample = plan.samples["soleus_r"]
    length = design_lengths(build_skeleton(model), plan.designs[soleus.coordinates],
                            ["soleus_r"])["soleus_r"][sample.used]
    equilibrium = equilibrate(model.muscles["soleus_r"], length,
                              optimal_fiber_length=soleus.optimal_fiber_length,
                              tendon_slack_length=soleus.tendon_slack_length)
    difference = equilibrium.normalized_fiber_length - sample.normalized_fiber_length[sample.used]
    assert soleus.fiber_rmse == pytest.approx(float(np.sqrt(np.mean(difference ** 2))), rel=1e-12)
    assert 0 < soleus.fiber_rmse < 0.05


MYOLEG_MUSCLES = ["fdl_r", "soleus_r", "vaslat_r", "semimem_r", "glmax3_r", "tibant_l"]


def _assess_model_against_report(reference, target, n, muscles):
    """As _assess_against_report, the optimized model given as a description
    (an MJCF target with included muscle files is not written as one file)."""
    result = scale(reference, target, n_eval=n, muscles=muscles)
    assessed = assess_models(reference, [result.optimized_model()], n_error=n,
                             muscles=muscles, names=["optimized"]).report()
    report = result.report().set_index("muscle")
    assert list(assessed.status) == ["assessed"] * len(muscles)
    for row in assessed.itertuples():
        assert report.status[row.muscle] == "optimized"
        assert report.rmse_normalized_fiber_length[row.muscle] == pytest.approx(
            row.rmse, rel=1e-9, abs=1e-12), row.muscle
    return result, assessed.set_index("muscle")


def test_opensim_onto_mujoco_reproduces_the_reference_fiber_lengths(myosuite_models):
    # Rajagopal2016 (Millard, compliant tendons) onto MyoLeg (MuJoCo's rigid,
    # unpennate muscle): the fdl_r was 43 % off after scale.
    reference = shared_model("opensim-models/Rajagopal2016.osim")
    result, assessed = _assess_model_against_report(reference, myosuite_models["myolegs"], 6,
                                                    MYOLEG_MUSCLES)
    assert all(m.split == "target" for m in result.optimized)
    assert assessed.rmse["fdl_r"] < 0.01 and assessed.mean_error_percent["fdl_r"] < 1.5
    # MuJoCo's normalized length is (l - LT)/L0: the fiber residual is the
    # length residual over L0, exactly.
    for muscle in result.optimized:
        assert muscle.fiber_rmse == pytest.approx(muscle.fit.rmse / muscle.optimal_fiber_length,
                                                  rel=1e-9)


def test_mujoco_onto_opensim_reproduces_the_reference_fiber_lengths(myosuite_models):
    # MyoLeg as the reference (rigid), Rajagopal2016 (compliant) as the target
    # (muscles that span no coordinate Rajagopal locks).
    target = shared_model("opensim-models/Rajagopal2016.osim")
    muscles = ["vaslat_r", "semimem_r", "recfem_r", "bflh_r", "glmed1_r", "addlong_l"]
    result, assessed = _assess_model_against_report(myosuite_models["myolegs"], target, 6,
                                                    muscles)
    assert all(m.split == "target" for m in result.optimized)
    assert np.median(assessed.rmse) < 0.03


# Name matching: a muscle map (reference,target).
def _renamed_target(tmp_path):
    text = TARGET.read_text().replace('name="soleus_r"', 'name="SOL"').replace(
        'name="tib_ant_r"', 'name="TA"')
    path = tmp_path / "renamed.osim"
    path.write_text(text)
    return path


def _map(tmp_path, text, name="map.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_muscle_map_pairs_muscles_named_differently(tmp_path):
    from muscleopt.mapping.names import read_muscle_map
    from muscleopt.mapping.scale import map_onto
    target = _renamed_target(tmp_path)
    plan = plan_reference(REFERENCE, n_eval=4)
    same = map_onto(plan, TARGET)
    without = map_onto(plan, target)
    skipped = {m.muscle for m in without.muscles if m.reason == "not in the target model"}
    assert skipped == {"soleus_r", "tib_ant_r"}  # without a map: exact names only
    muscle_map = read_muscle_map(_map(tmp_path, "reference,target\nsoleus_r,SOL\n\ntib_ant_r,TA\n"))
    mapped = map_onto(plan, target, muscle_map=muscle_map)
    for a, b in zip(same.muscles, mapped.muscles):
        assert (a.muscle, a.status, a.optimal_fiber_length, a.tendon_slack_length) == \
            (b.muscle, b.status, b.optimal_fiber_length, b.tendon_slack_length)
    by_name = {m.muscle: m for m in mapped.muscles}
    assert by_name["soleus_r"].target_muscle == "SOL" and by_name["glut_med_r"].target_muscle == "glut_med_r"
    parameters = mapped.parameters()
    assert "SOL" in parameters and "soleus_r" not in parameters
    assert parameters["SOL"] == same.parameters()["soleus_r"]
    report = mapped.report().set_index("muscle")
    assert report.target_muscle["tib_ant_r"] == "TA"
    from muscleopt.io.models import read_model
    written = tmp_path / "written.osim"
    written.write_bytes(mapped.model_bytes())
    assert read_model(written).muscles["SOL"].optimal_fiber_length == \
        same.parameters()["soleus_r"]["optimal_fiber_length"]


@pytest.mark.parametrize("text,words", [
    ("reference,target\nsoleus_r,SOLEUS\n", ["map.csv:2", '"soleus_r,SOLEUS"', "target model"]),
    ("reference,target\nsoleus,SOL\n", ["map.csv:2", '"soleus,SOL"', "reference model"]),
    ("ref,tgt\nsoleus_r,SOL\n", ["map.csv:1", "reference,target"]),
    ("reference,target\nsoleus_r,SOL\nsoleus_r,TA\n", ["map.csv:3", "again (line 2)"]),
    ("reference,target\nsoleus_r\n", ["map.csv:2", "two muscle names"]),
    ("", ["empty muscle map"]),
])
def test_a_bad_muscle_map_is_one_line(tmp_path, text, words):
    from muscleopt.errors import UserError
    from muscleopt.mapping.names import read_muscle_map
    from muscleopt.mapping.scale import map_onto
    target = _renamed_target(tmp_path)
    with pytest.raises(UserError) as raised:
        map_onto(plan_reference(REFERENCE, n_eval=3, muscles=["soleus_r"]), target,
                 muscle_map=read_muscle_map(_map(tmp_path, text)))
    message = str(raised.value)
    assert "\n" not in message and all(w in message for w in words), message


def test_no_name_in_common_points_at_the_muscle_map(tmp_path):
    from muscleopt.errors import UserError
    from muscleopt.mapping.scale import require_optimized
    target = _renamed_target(tmp_path)
    result = scale(REFERENCE, target, n_eval=3, muscles=["soleus_r", "tib_ant_r"])
    with pytest.raises(UserError, match="--muscle-map FILE.csv"):
        require_optimized(result)


def test_mujoco_loads_the_output_with_its_lengthrange_and_checks_lmin_lmax(myosuite_models):
    # MuJoCo compiles the written lengthrange as it is (its compiler computes one
    # only where none is given): [LT + range0 L0, LT + range1 L0] of the fit. A
    # muscle whose normalized length leaves [lmin, lmax] on the reference's
    # grid is named, with its worst pose, which MuJoCo itself confirms.
    import re

    import mujoco
    bench = bench_transfer()
    reference = shared_model("opensim-models/Rajagopal2016.osim")
    muscles = ["recfem_r", "fdl_r", "vaslat_r"]
    result = scale(reference, myosuite_models["myolegs"], n_eval=6, muscles=muscles)
    output = myosuite_models["myolegs"].parent / "lengthrange_opt.xml"
    for path, data in result.model_files(output):
        path.write_bytes(data)
    model = mujoco.MjModel.from_xml_path(str(output))
    for muscle in result.optimized:
        actuator = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, muscle.muscle)
        range0, range1 = model.actuator_gainprm[actuator, :2]
        expected = [muscle.tendon_slack_length + r * muscle.optimal_fiber_length
                    for r in (range0, range1)]
        np.testing.assert_allclose(model.actuator_lengthrange[actuator], expected, rtol=1e-12)
    warned = {m.muscle: [w for w in m.warnings if "(lmin, lmax)" in w] for m in result.optimized}
    assert warned["fdl_r"] == [] and warned["vaslat_r"] == []
    (message,) = warned["recfem_r"]
    found = re.search(r"outside \[(\S+), (\S+)\] .* at (\d+) of (\d+) poses.*the worst (\S+) at (.*)$",
                      message)
    low, high = float(found[1]), float(found[2])
    assert int(found[3]) > 0 and int(found[4]) == 6 ** 4
    pose = {k: np.array([float(v)]) for k, v in (p.split("=") for p in found[6].split(", "))}
    _, normalized = bench.mujoco_lengths(output, pose, ["recfem_r"])
    assert normalized["recfem_r"][0] == pytest.approx(float(found[5]), rel=2e-3, abs=2e-4)
    assert not low <= normalized["recfem_r"][0] <= high


def test_mujoco_bounds_default_to_mujocos_lmin_and_lmax():
    from types import SimpleNamespace

    from muscleopt.mechanics.mujoco_muscle import operating_bounds
    assert operating_bounds(SimpleNamespace(properties={})) == (0.5, 1.6)  # MuJoCo's defaults
    assert operating_bounds(SimpleNamespace(properties={"lmin": 0.3, "lmax": 1.9})) == (0.3, 1.9)


GENERAL_ARM_ACTUATORS = (
    '<general name="long" tendon="long_tendon" lengthrange="0.55 0.7" dyntype="muscle" '
    'gaintype="muscle" biastype="muscle" dynprm="0.01 0.04" '
    'gainprm="0.75 1.05 250 200 0.5 1.6 1.5 1.3 1.2" biasprm="0.75 1.05 250 200 0.5 1.6 1.5 1.3 1.2"/>')


def test_force_scaling_writes_general_muscles_gainprm_and_biasprm(tmp_path):
    # <muscle> gets force=; <general gaintype=muscle biastype=muscle> gets the
    # force entry (index 2) of gainprm and biasprm, as MuJoCo compiles them, every
    # other entry kept; the report has the reference's force beside the new one.
    mujoco = pytest.importorskip("mujoco")
    from test_mjcf import ARM
    from muscleopt.mapping.force import ForceSettings, scale_forces
    text = ARM.replace("<muscle name=\"long\" tendon=\"long_tendon\" lengthrange='0.55 0.7'/>",
                       GENERAL_ARM_ACTUATORS)
    assert text != ARM
    reference = tmp_path / "arm.xml"
    reference.write_text(text)
    target = tmp_path / "arm_scaled.xml"
    target.write_text(text.replace('<body name="lower" pos="0 0 -0.3"',
                                   '<body name="lower" pos="0 0 -0.33"'))
    result = scale_forces(scale(reference, target, n_eval=6),
                          ForceSettings("volume", height=1.9, mass=80, reference_height=1.8,
                                        reference_mass=75))
    output = tmp_path / "arm_opt.xml"
    output.write_bytes(result.model_bytes())
    before, after = (mujoco.MjModel.from_xml_path(str(p)) for p in (target, output))
    forces = {m.muscle: m.max_isometric_force for m in result.forces.scaled}
    assert "long" in forces and "flexor" in forces
    for name, force in forces.items():
        i = after.actuator(name).id
        assert after.actuator_gainprm[i, 2] == pytest.approx(force, rel=1e-15)
        if name == "long":
            assert after.actuator_biasprm[i, 2] == pytest.approx(force, rel=1e-15)
            keep = [0, 1, 3, 4, 5, 6, 7, 8]
            assert np.array_equal(after.actuator_gainprm[i, keep], before.actuator_gainprm[i, keep])
            assert np.array_equal(after.actuator_biasprm[i, keep], before.actuator_biasprm[i, keep])
    report = result.report().set_index("muscle")
    assert report.reference_max_isometric_force["long"] == 250
    assert report.max_isometric_force["long"] == pytest.approx(forces["long"])


def test_cli_scale_with_a_muscle_map_and_its_bad_rows(tmp_path, capsys):
    from conftest import run_cli
    target = _renamed_target(tmp_path)
    good = _map(tmp_path, "reference,target\nsoleus_r,SOL\n", "good.csv")
    out, report = tmp_path / "out.osim", tmp_path / "report.csv"
    code, _, err = run_cli(capsys, "-q", "scale", REFERENCE, target, "--n-eval", 3, "-o", out,
                           "--report", report, "--muscles", "soleus_r,tib_ant_r",
                           "--muscle-map", good)
    assert code == 0, err
    import pandas as pd
    frame = pd.read_csv(report).set_index("muscle")
    assert frame.target_muscle["soleus_r"] == "SOL" and frame.status["soleus_r"] == "optimized"
    assert frame.status["tib_ant_r"] == "skipped"  # TA: not in the map, no exact name
    bad = _map(tmp_path, "reference,target\nsoleus_r,SOLEUS\n", "bad.csv")
    other = tmp_path / "other.osim"
    code, _, err = run_cli(capsys, "scale", REFERENCE, target, "--n-eval", 3, "-o", other,
                           "--muscle-map", bad)
    assert code == 2 and err.count("\n") == 1 and '"soleus_r,SOLEUS"' in err and "bad.csv:2" in err
    assert not other.exists()
    code, _, err = run_cli(capsys, "scale", REFERENCE, target, "--n-eval", 3, "-o", other,
                           "--muscles", "soleus_r")
    assert code == 2 and "--muscle-map" in err and not other.exists()


# Symmetric: mirrored muscles fitted jointly.
def _asymmetric_rajagopal(tmp_path) -> Path:
    """Rajagopal2016 with soleus_l's calcaneus point 10 % further out: the
    two soleus no longer have the same lengths."""
    text = shared_model("opensim-models/Rajagopal2016.osim").read_text()
    start = text.index("<location>", text.index('<PathPoint name="soleus_l-P2">')) + len("<location>")
    end = text.index("</location>", start)
    moved = " ".join(repr(1.1 * float(v)) for v in text[start:end].split())
    path = tmp_path / "rajagopal_asymmetric.osim"
    path.write_text(text[:start] + moved + text[end:])
    return path


def test_symmetric_pairs_get_one_fit_on_both_sides_poses(tmp_path):
    from muscleopt.io.models import read_model
    from muscleopt.kinematics.skeleton import build_skeleton
    from muscleopt.mapping.names import MirrorPattern
    from muscleopt.mapping.sampling import design_lengths
    from muscleopt.mapping.scale import map_onto
    reference = shared_model("opensim-models/Rajagopal2016.osim")
    target = _asymmetric_rajagopal(tmp_path)
    muscles = ["soleus_r", "soleus_l", "tibant_r", "tibant_l"]
    plan = plan_reference(reference, n_eval=8, muscles=muscles)
    alone = {m.muscle: m for m in map_onto(plan, target).muscles}
    joint = {m.muscle: m for m in map_onto(plan, target, symmetric=MirrorPattern()).muscles}
    assert alone["soleus_r"].optimal_fiber_length != alone["soleus_l"].optimal_fiber_length
    for right, left in (("soleus_r", "soleus_l"), ("tibant_r", "tibant_l")):
        assert joint[right].optimal_fiber_length == joint[left].optimal_fiber_length
        assert joint[right].tendon_slack_length == joint[left].tendon_slack_length
    # The oracle: numpy's least squares of both sides' eq. 6 rows, stacked.
    model = read_model(target)
    skeleton = build_skeleton(model)
    rows, own = [], {}
    for name in ("soleus_l", "soleus_r"):
        sample = plan.samples[name]
        length = design_lengths(skeleton, sample.design, [name])[name][sample.used]
        matrix = np.column_stack([sample.fiber_on_tendon[sample.used],
                                  sample.normalized_tendon_length[sample.used]])
        rows.append((matrix, length))
        own[name] = (matrix, length)
    matrix = np.vstack([r[0] for r in rows])
    lengths = np.concatenate([r[1] for r in rows])
    solution, *_ = np.linalg.lstsq(matrix, lengths, rcond=None)
    assert joint["soleus_r"].optimal_fiber_length == pytest.approx(solution[0], rel=1e-12)
    assert joint["soleus_r"].tendon_slack_length == pytest.approx(solution[1], rel=1e-12)
    for name, (side, length) in own.items():
        residual = side @ solution - length
        assert joint[name].fit.rmse == pytest.approx(float(np.sqrt(np.mean(residual ** 2))),
                                                     rel=1e-9)
    # The moved side is no longer fitted exactly; the joint fit splits the difference.
    assert joint["soleus_l"].fit.rmse > 10 * alone["soleus_l"].fit.rmse
    assert joint["soleus_r"].fit.rmse > 10 * alone["soleus_r"].fit.rmse
    assert any("jointly with its mirror soleus_l" in w for w in joint["soleus_r"].warnings)


def test_mirror_patterns():
    from muscleopt.errors import UserError
    from muscleopt.mapping.names import MirrorPattern
    default = MirrorPattern()
    assert default.mirror("soleus_r") == "soleus_l" and default.mirror("soleus_l") == "soleus_r"
    assert default.mirror("sternum") is None and default.mirror("_r") is None
    prefixed = MirrorPattern.parse("R_*,L_*")
    assert prefixed.mirror("R_BIC") == "L_BIC"
    assert prefixed.pairs(["R_BIC", "L_BIC", "NECK"]) == {"R_BIC": "L_BIC", "L_BIC": "R_BIC"}
    for bad in ("*_r", "_r,_l", "*_r,*_r", "**_r,*_l"):
        with pytest.raises(UserError, match="RIGHT,LEFT"):
            MirrorPattern.parse(bad)
    with pytest.raises(UserError, match="pairs no muscle"):
        prefixed.pairs(["soleus_r", "soleus_l"])
    with pytest.raises(UserError, match="soleus_r has no mirror soleus_l"):
        default.pairs(["soleus_r", "tibant_r", "tibant_l"])


@pytest.mark.parametrize("options,words", [
    (["--symmetric"], ["glut_med_r has no mirror glut_med_l"]),
    (["--mirror", "R_*,L_*"], ["pairs no muscle"]),
    (["--mirror", "_r,_l"], ["RIGHT,LEFT"]),
])
def test_cli_symmetric_refusals_are_one_line_and_write_nothing(tmp_path, capsys, options, words):
    from conftest import run_cli
    out = tmp_path / "out.osim"
    code, _, err = run_cli(capsys, "scale", REFERENCE, TARGET, "--n-eval", 3, "-o", out, *options)
    assert code == 2 and err.count("\n") == 1 and all(w in err for w in words), err
    assert not out.exists()


def test_assess_reports_the_left_right_asymmetry_of_every_pair(tmp_path):
    from muscleopt.mapping.names import MirrorPattern
    from muscleopt.mapping.scale import map_onto
    reference = shared_model("opensim-models/Rajagopal2016.osim")
    target = _asymmetric_rajagopal(tmp_path)
    muscles = ["soleus_r", "soleus_l", "tibant_r"]
    plan = plan_reference(reference, n_eval=6, muscles=muscles + ["tibant_l"])
    apart = map_onto(plan, target).optimized_model()
    together = map_onto(plan, target, symmetric=MirrorPattern()).optimized_model()
    frame = assess_models(reference, [apart, together], n_error=6, muscles=muscles,
                          names=["apart", "together"]).report().set_index(["model", "muscle"])
    right, left = apart.muscles["soleus_r"], apart.muscles["soleus_l"]
    expected = 200 * (right.optimal_fiber_length - left.optimal_fiber_length) / (
        right.optimal_fiber_length + left.optimal_fiber_length)
    row = frame.loc[("apart", "soleus_r")]
    assert row.mirror == "soleus_l" and abs(expected) > 0.1
    assert row.optimal_fiber_length_asymmetry_percent == pytest.approx(expected, rel=1e-12)
    assert frame.loc[("apart", "soleus_l")].optimal_fiber_length_asymmetry_percent == \
        pytest.approx(-expected, rel=1e-12)
    # tibant_l is not assessed, but it is in the model: tibant_r's pair is still reported.
    assert frame.loc[("apart", "tibant_r")].mirror == "tibant_l"
    for name in muscles:
        assert frame.loc[("together", name)].optimal_fiber_length_asymmetry_percent == 0
        assert frame.loc[("together", name)].tendon_slack_length_asymmetry_percent == 0
    # Without a mirror: empty.
    other = assess_models(REFERENCE, [TARGET], n_error=3, muscles=["soleus_r"]).report()
    assert other.mirror[0] == "" and np.isnan(other.optimal_fiber_length_asymmetry_percent[0])


def test_assess_with_a_muscle_map_measures_the_models_muscle_of_each_reference_muscle(
        tmp_path, capsys):
    """assess --muscle-map: a renamed target's SOL is assessed as soleus_r
    (the metrics of the same target with the reference's names), the report
    names both; without the map it is not in the model. The Scale-tool
    baseline pairs by name: with a map it is refused in one line, as a bad row is."""
    from conftest import run_cli
    from muscleopt.assess import assess_models, convergence
    from muscleopt.mapping.names import read_muscle_map
    target = _renamed_target(tmp_path)
    muscle_map = read_muscle_map(_map(tmp_path, "reference,target\nsoleus_r,SOL\ntib_ant_r,TA\n"))
    muscles = ["soleus_r", "tib_ant_r", "glut_med_r"]
    mapped = assess_models(REFERENCE, [target], n_error=3, muscles=muscles,
                           muscle_map=muscle_map).report().set_index("muscle")
    same = assess_models(REFERENCE, [TARGET], n_error=3, muscles=muscles).report().set_index(
        "muscle")
    assert mapped.model_muscle.to_dict() == {"soleus_r": "SOL", "tib_ant_r": "TA",
                                             "glut_med_r": "glut_med_r"}
    assert (same.model_muscle == same.index).all() and len(same) == 3
    for column in ("rmse", "mean_error_percent", "optimal_fiber_length", "tendon_slack_length",
                   "poses_used"):
        assert mapped[column].tolist() == same[column].tolist(), column
    assert (mapped.status == "assessed").all()
    unmapped = assess_models(REFERENCE, [target], n_error=3, muscles=muscles).report()
    assert unmapped.set_index("muscle").reason["soleus_r"] == "not in the model"
    profile = convergence(REFERENCE, target, [3, 4], n_error=3, muscles=["soleus_r"],
                          muscle_map=muscle_map)
    expected = convergence(REFERENCE, TARGET, [3, 4], n_error=3, muscles=["soleus_r"])
    assert profile.muscles == ("soleus_r",)
    assert profile.report().equals(expected.report())
    good = _map(tmp_path, "reference,target\nsoleus_r,SOL\n", "good.csv")
    report = tmp_path / "assess.csv"
    code, _, err = run_cli(capsys, "-q", "assess", REFERENCE, target, "--n-error", 3,
                           "--muscles", "soleus_r", "--muscle-map", good, "--report", report)
    assert code == 0, err
    import pandas as pd
    row = pd.read_csv(report).iloc[0]
    assert (row.muscle, row.model_muscle, row.status) == ("soleus_r", "SOL", "assessed")
    for options, words in ((["--baseline", "scaletool"], ["--muscle-map", "by name"]),
                           ([], ["bad.csv:2", '"soleus_r,SOLEUS"'])):
        bad = _map(tmp_path, "reference,target\nsoleus_r,SOLEUS\n", "bad.csv")
        chosen = good if options else bad
        other = tmp_path / "other.csv"
        code, _, err = run_cli(capsys, "assess", REFERENCE, target, "--n-error", 3,
                               "--muscle-map", chosen, "--report", other, *options)
        assert code == 2 and err.count("\n") == 1 and all(w in err for w in words), err
        assert not other.exists()
