"""Inputs of `muscleopt forces` against OpenSim 4.6's AnalyzeTool +
StaticOptimization, run in the test on a short walking-like case of
gait10dof18musc (tests/gait_static_optimization.py): external loads on both
calcanei, a residual ForceSet file of point, torque and coordinate
actuators, a CoordinateActuator and a CoordinateLimitForce in the model
between its muscles; and
--reserves, --moments, replace_force_set and refused force types
(issue 13)."""
from __future__ import annotations

import numpy as np
import pytest

import gait_static_optimization as case
from conftest import opensim_or_skip, run_cli, shared_model
from muscleopt.errors import ModelError, UnsupportedError, UserError
from muscleopt.forces.actuators import read_force_set_file
from muscleopt.forces.inputs import (moments_from_file, other_generalized_forces,
                                     static_optimization_forces)
from muscleopt.forces.setup import read_static_optimization_setup, static_optimization
from muscleopt.io import read_osim
from muscleopt.io.external_loads import read_external_loads
from muscleopt.io.motion import Motion, read_motion
from muscleopt.kinematics.dynamics import build_dynamics, external_wrenches, inverse_dynamics
from muscleopt.kinematics.motion import coordinate_trajectories
from muscleopt.kinematics.skeleton import build_skeleton

GAIT = "opensim-models/gait10dof18musc.osim"


@pytest.fixture(scope="session")
def walk_case(tmp_path_factory):
    """The case's files, and OpenSim's run of them once per test run (11
    frames: ~3 s of OpenSim idle, minutes under load), cached by the bytes of
    its inputs."""
    opensim_or_skip()
    folder = tmp_path_factory.mktemp("walk-case")
    case.write_case(folder, shared_model(GAIT), end=0.2)
    store = tmp_path_factory.mktemp("walk-opensim")
    return folder, case.cached_opensim(folder / "setup.xml", store), store


@pytest.fixture
def walk(walk_case, tmp_path):
    """Each test its own copy of the case's files; OpenSim's results shared
    (read-only). ``store``: for case.cached_opensim of a test's own setups."""
    import shutil

    source, results, store = walk_case
    folder = tmp_path / "walk"
    shutil.copytree(source, folder)
    return {"setup": folder / "setup.xml", "model": folder / "gait_thelen.osim",
            "motion": folder / "motion.mot", "loads": folder / "grf" / "loads.xml",
            "residuals": folder / "residuals.xml", "opensim": results, "store": store}


def converged(ours, theirs, exponent=2.0):
    """(F,) bool: frames where OpenSim's objective reached ours within its
    8 printed digits (elsewhere IPOPT stopped early: at t = 0.2 s its sum a^2
    is 947.12226 against the exact 947.11099)."""
    theirs_objective = np.sum(np.abs(theirs) ** exponent, axis=1)
    return np.abs(ours.objective - theirs_objective) <= 1e-9 * np.maximum(1.0, ours.objective) + 1e-6


def opensim_table(walk, kind):
    return read_motion(walk["opensim"] / f"walk_StaticOptimization_{kind}.sto")


def test_external_loads_and_actuators_equal_opensim(walk, capsys, tmp_path):
    setup = read_static_optimization_setup(walk["setup"])
    assert setup.external_loads_file == walk["setup"].parent / "grf/loads.xml"
    assert setup.force_set_files == (walk["setup"].parent / "residuals.xml",)
    result = static_optimization(setup)
    activation, force = opensim_table(walk, "activation"), opensim_table(walk, "force")
    # OpenSim's columns: the model's force set in its order (the model's own
    # CoordinateActuator among the muscles, its disabled one left out), then
    # the file's actuators.
    assert result.muscles == activation.labels
    assert result.muscles[9] == "lumbar_model_actuator"
    assert result.muscles[-5:] == ("FX", "FY", "MZ", "hip_flexion_r_reserve",
                                   "knee_angle_l_reserve")
    np.testing.assert_allclose(result.time, activation.time, rtol=0, atol=1e-12)
    assert result.feasible.all() and set(result.status) == {"optimal"}
    # OpenSim's activations produce the moments we require at every frame:
    # the same external loads, actuator moment arms, limit force and inverse
    # dynamics (independent of where its optimizer stops).
    per_unit = result.forces / np.where(result.activations == 0, 1.0, result.activations)
    produced = np.einsum("fmc,fm->fc", result.moment_arms, per_unit * activation.values)
    moment_error = np.abs(produced - result.moments).max()
    print(f"walk: OpenSim's activations leave {moment_error:.1e} N m of our moments")
    assert moment_error < 1e-4  # 3e-6 measured: its 8 printed digits
    # Ours is the optimum: never above OpenSim's objective (its printed
    # digits), and equal to it where IPOPT converged; compare the activations there.
    theirs_objective = (activation.values ** 2).sum(1)
    assert np.all(result.objective <= theirs_objective * (1 + 1e-9) + 1e-6)
    same = converged(result, activation.values)
    assert same.sum() >= 8, same
    theirs = np.column_stack([force.column(m) for m in result.muscles])
    activation_error = np.abs(result.activations - activation.values)[same].max()
    force_error = np.abs(result.forces - theirs)[same].max()
    # Residual controls are large (FX ~ 14): compare them relative to size too.
    relative = (np.abs(result.activations - activation.values) / np.maximum(
        1.0, np.abs(activation.values)))[same]
    print(f"walk: OpenSim converged at {same.sum()} of {same.size} frames; there max |a - "
          f"a_OpenSim| = {activation_error:.1e} ({relative.max():.1e} relative), max |F - "
          f"F_OpenSim| = {force_error:.3f} N")
    # 10x and 4x tighter than OpenSim's own test (0.025, 4 N). An objective
    # within 1e-6 of the optimum still leaves |a - a*| up to its square root.
    assert relative.max() < 2.5e-3 and force_error < 1.0
    # Same target accelerations as OpenSim (a spline through its speeds): the
    # residual actuators, which carry the model's whole imbalance, agree to
    # OpenSim's printed digits (5e-4 N with the coordinates' second derivative).
    residual_error = np.abs(result.forces[:, -5:-2] - theirs[:, -5:-2])[same].max()
    print(f"walk: max |residual - residual_OpenSim| = {residual_error:.1e} N")
    assert residual_error < 5e-5
    # The residuals and reserves carry load, the bounded model actuator too.
    assert np.abs(result.forces[:, -5:]).max() > 10.0
    assert np.all(np.abs(result.activations[:, 9]) <= 1.0 + 1e-12)

    code, out, err = run_cli(capsys, "forces", "--setup", walk["setup"], "--results-dir",
                             tmp_path)
    assert code == 0, err
    ours = read_motion(tmp_path / "walk_StaticOptimization_force.sto")
    # The force file has OpenSim's external-force columns after the actuators
    # (force and torque in ground, point in the calcaneus' frame), at the
    # setup's output_precision (8, OpenSim's default).
    assert ours.labels == force.labels
    assert ours.labels[-18:-15] == ("calcn_r_right_Fx", "calcn_r_right_Fy", "calcn_r_right_Fz")
    external = slice(-18, None)
    assert np.abs(ours.values[:, external] - force.values[:, external]).max() < 1e-8
    # The model's CoordinateLimitForce acts (up to 8 N m here, taken off the
    # knee moment the unknowns produce) and is reported in its place with its
    # potential energy.
    limit = ours.labels.index("knee_r_limit")
    assert ours.labels[limit + 1] == "PotentialEnergy" and limit == 4
    assert np.abs(force.values[:, limit]).max() > 5.0
    assert np.abs(ours.values[:, limit:limit + 2] - force.values[:, limit:limit + 2]).max() < 1e-7
    text = (tmp_path / "walk_StaticOptimization_force.sto").read_text().splitlines()
    assert text[text.index("endheader") + 2].split("\t")[0] == "      0.10000000"


def test_reserves_equal_opensim_reserve_file(walk, capsys, tmp_path):
    """--reserves 3: a <coordinate>_reserve of optimal force 3 on every
    unconstrained coordinate, as OpenSim with the same ForceSet file."""
    folder = walk["setup"].parent
    model = read_osim(walk["model"])
    coordinates = [n for n, c in model.coordinates.items() if not c.locked]
    actuators = "".join(f"<CoordinateActuator name='{c}_reserve'><coordinate>{c}</coordinate>"
                        f"<optimal_force>3</optimal_force></CoordinateActuator>"
                        for c in coordinates)
    (folder / "reserves.xml").write_text(
        f"<OpenSimDocument Version='40000'><ForceSet><objects>{actuators}</objects></ForceSet>"
        "</OpenSimDocument>")
    text = walk["setup"].read_text()
    (folder / "reserves_setup.xml").write_text(
        text.replace("<force_set_files>residuals.xml", "<force_set_files>reserves.xml")
            .replace('name="walk"', 'name="reserves"'))
    (folder / "plain_setup.xml").write_text(
        text.replace("<force_set_files>residuals.xml", "<force_set_files>")
            .replace('name="walk"', 'name="plain"'))
    results = case.cached_opensim(folder / "reserves_setup.xml", walk["store"])
    code, out, err = run_cli(capsys, "forces", "--setup", folder / "plain_setup.xml",
                             "--reserves", "3", "--results-dir", tmp_path)
    assert code == 0, err
    ours = read_motion(tmp_path / "plain_StaticOptimization_activation.sto")
    theirs = read_motion(results / "reserves_StaticOptimization_activation.sto")
    assert ours.labels == theirs.labels
    assert ours.labels[-len(coordinates):] == tuple(f"{c}_reserve" for c in coordinates)
    error = np.abs(ours.values - theirs.values) / np.maximum(1.0, np.abs(theirs.values))
    print(f"--reserves 3: max |a - a_OpenSim| = {error.max():.1e} (relative above 1)")
    assert error.max() < 2.5e-3
    assert np.abs(ours.values[:, -len(coordinates):]).max() > 1.0  # the reserves work


def test_precomputed_moments_equal_computed(walk, capsys, tmp_path):
    """--moments with OpenSim's InverseDynamicsTool output of the same motion,
    loads, cutoff and window: its moments are ours (the ID tool's
    accelerations, the coordinates' second derivative), and the activations
    stay OpenSim's (whose static optimization differentiates the speeds)."""
    opensim = opensim_or_skip()
    folder = walk["setup"].parent
    (folder / "id_setup.xml").write_text(f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000"><InverseDynamicsTool name="id">
<results_directory>{tmp_path}</results_directory><model_file>{walk["model"]}</model_file>
<time_range>0.1 0.2</time_range><forces_to_exclude>Muscles</forces_to_exclude>
<external_loads_file>{walk["loads"]}</external_loads_file>
<coordinates_file>{walk["motion"]}</coordinates_file>
<lowpass_cutoff_frequency_for_coordinates>6</lowpass_cutoff_frequency_for_coordinates>
<output_gen_force_file>id.sto</output_gen_force_file>
</InverseDynamicsTool></OpenSimDocument>""")
    opensim.Logger.removeFileSink()
    # The tool applies the model's other forces (the CoordinateLimitForce; the
    # model's CoordinateActuator at control 0 applies none); muscles excluded.
    assert opensim.InverseDynamicsTool(str(folder / "id_setup.xml")).run()
    table = read_motion(tmp_path / "id.sto")
    model = read_osim(walk["model"])
    skeleton = build_skeleton(model)
    trajectories = coordinate_trajectories(model, read_motion(walk["motion"]), 6.0, 0.1, 0.2)
    order = [trajectories.coordinates.index(c) for c in skeleton.coordinate_names]
    values, speeds = trajectories.values[:, order], trajectories.speeds[:, order]
    dynamics = build_dynamics(skeleton)
    loads = read_external_loads(walk["loads"])
    computed = inverse_dynamics(dynamics, values, speeds, trajectories.accelerations[:, order],
                                external_wrenches(dynamics, loads, trajectories.time, values))
    forces = static_optimization_forces(model, skeleton.coordinate_names)
    unconstrained = tuple(n for n, c in model.coordinates.items() if not c.locked)
    expected = computed.values - other_generalized_forces(
        model, forces.others, skeleton.coordinate_names, values, speeds,
        skeleton.coordinate_names)
    read = moments_from_file(table, skeleton.coordinate_names, model, trajectories.time)
    difference = np.abs(read - expected).max()
    print(f"--moments: max |OpenSim ID - ours| = {difference:.1e} N m")
    assert difference < 1e-7  # the file's 8 printed digits
    assert np.abs(expected).max() > 50.0 and len(unconstrained) == 10

    code, out, err = run_cli(capsys, "forces", "--setup", walk["setup"], "--moments",
                             tmp_path / "id.sto", "--results-dir", tmp_path)
    assert code == 0, err
    ours = read_motion(tmp_path / "walk_StaticOptimization_activation.sto")
    theirs = opensim_table(walk, "activation")
    certificate = read_motion(tmp_path / "walk_StaticOptimization_certificate.sto")
    np.testing.assert_allclose(certificate.column("objective"), (ours.values ** 2).sum(1),
                               rtol=1e-7)
    computed = static_optimization(read_static_optimization_setup(walk["setup"]))
    same = converged(computed, theirs.values)
    assert same.sum() >= 8, same
    relative = (np.abs(ours.values - theirs.values) / np.maximum(1.0, np.abs(theirs.values)))
    print(f"--moments: max |a - a_OpenSim| = {relative[same].max():.1e} (relative above 1) "
          f"where OpenSim converged ({same.sum()} of {same.size} frames), "
          f"{relative.max():.1e} at all")
    assert relative[same].max() < 2.5e-3
    # Everywhere: the moments file's optimum is the computed moments' one, but
    # for the ID tool's accelerations (q'', where static optimization
    # differentiates a spline through the speeds): 2.1e-5 measured.
    relative = np.abs(ours.values - computed.activations) / np.maximum(
        1.0, np.abs(computed.activations))
    assert relative.max() < 1e-4
    # A moments file that does not cover the window is refused.
    with pytest.raises(UserError, match=r"do not cover the frame at t = 0\.300000"):
        moments_from_file(table, ("hip_flexion_r",), model, np.array([0.15, 0.3]))


def test_moments_file_frames_matched_by_time():
    """A frame within 1e-6 s of a row takes the row; between rows, linear
    interpolation; the column of a translational coordinate is _force."""
    model = read_osim(shared_model(GAIT))
    time = np.array([0.0, 0.1, 0.2])
    values = np.array([[1.0, 10.0], [2.0, 20.0], [4.0, 40.0]])
    table = Motion("id", time, ("hip_flexion_r_moment", "pelvis_tx_force"), values, file="id.sto")
    result = moments_from_file(table, ("pelvis_tx", "hip_flexion_r"), model,
                               np.array([0.1 + 5e-7, 0.15, 0.0]))
    np.testing.assert_allclose(result, [[20.0, 2.0], [30.0, 3.0], [10.0, 1.0]], rtol=0,
                               atol=1e-12)
    with pytest.raises(UserError, match=r"id.sto: no column 'knee_angle_r_moment'"):
        moments_from_file(table, ("knee_angle_r",), model, np.array([0.1]))


def test_replace_force_set_leaves_only_the_reserves(walk, tmp_path):
    """replace_force_set true with no files empties the model's forces,
    muscles included: with --reserves alone each reserve is the moment."""
    setup = read_static_optimization_setup(walk["setup"])
    from dataclasses import replace
    setup = replace(setup, replace_force_set=True, force_set_files=())
    result = static_optimization(setup, reserves=2.0)
    assert all(name.endswith("_reserve") for name in result.muscles)
    assert result.muscles == tuple(f"{c}_reserve" for c in result.coordinates)
    np.testing.assert_allclose(result.forces, result.moments, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(result.activations * 2.0, result.moments, rtol=1e-9, atol=1e-9)
    assert np.abs(result.moments).max() > 50.0


def test_use_model_force_set_false_is_opensims_coordinate_actuators(walk):
    model = read_osim(walk["model"])
    unconstrained = ("pelvis_tilt", "hip_flexion_r")
    forces = static_optimization_forces(model, unconstrained, (walk["residuals"],),
                                        use_model_force_set=False)
    assert forces.muscles == ()
    assert forces.order[:4] == ("pelvis_tilt_actuator", "hip_flexion_r_actuator",
                                "lumbar_model_actuator", "FX")
    assert forces.actuators[0].optimal_force == 1.0
    assert forces.actuators[0].min_control == -np.inf


def test_datafile_found_from_the_setup_folder_first(tmp_path):
    """OpenSim opens the datafile from the working directory (the setup's
    folder while the tool runs) before the loads file's folder."""
    (tmp_path / "grf").mkdir()
    (tmp_path / "grf" / "loads.xml").write_text(case.LOADS.replace(
        "<datafile>grf.mot</datafile>", "<datafile>data/grf.mot</datafile>"))
    labels = [f"{p}ground_{k}{a}" for p in ("", "1_") for k in ("force_v", "force_p", "torque_")
              for a in "xyz"]
    for folder, value in ((tmp_path / "data", 1.0), (tmp_path / "grf" / "data", 2.0)):
        folder.mkdir()
        case.write_table(folder / "grf.mot", np.array([0.0, 1.0]), labels,
                         np.full((2, len(labels)), value))
    assert read_external_loads(tmp_path / "grf/loads.xml", tmp_path).data.values[0, 0] == 1.0
    assert read_external_loads(tmp_path / "grf/loads.xml").data.values[0, 0] == 2.0


def test_refused_forces_say_which_in_one_line(walk, capsys, tmp_path):
    (tmp_path / "path_actuator.xml").write_text(
        "<OpenSimDocument Version='40000'><ForceSet><objects>\n"
        "<PathActuator name='strap'><optimal_force>10</optimal_force></PathActuator>\n"
        "</objects></ForceSet></OpenSimDocument>\n")
    code, out, err = run_cli(capsys, "forces", "--setup", walk["setup"], "--actuators",
                             tmp_path / "path_actuator.xml", "--results-dir", tmp_path)
    assert code == 2 and err.count("\n") == 1, err
    assert "path_actuator.xml:2: PathActuator 'strap'" in err and "does not compute" in err
    assert list(tmp_path.glob("*.sto")) == []
    # A model force that acts in the inverse dynamics and is not computed.
    text = walk["model"].read_text()
    limit = ("<PointToPointSpring name='strap'><socket_body1>/bodyset/pelvis</socket_body1>"
             "<socket_body2>/bodyset/femur_r</socket_body2><stiffness>10</stiffness>"
             "</PointToPointSpring>")
    at = text.index("<objects>", text.index("<ForceSet")) + len("<objects>")
    (tmp_path / "limited.osim").write_text(text[:at] + limit + text[at:])
    setup = read_static_optimization_setup(walk["setup"])
    from dataclasses import replace
    with pytest.raises(UnsupportedError, match=r"PointToPointSpring 'strap' acts in "
                                               r"OpenSim's static optimization"):
        static_optimization(replace(setup, model_file=tmp_path / "limited.osim"))
    # Muscles in an actuators file; an actuator on a coordinate the model lacks.
    (tmp_path / "muscle.xml").write_text(
        "<OpenSimDocument><ForceSet><objects><Thelen2003Muscle name='m'/></objects></ForceSet>"
        "</OpenSimDocument>")
    with pytest.raises(UnsupportedError, match="muscles in a force set file"):
        read_force_set_file(tmp_path / "muscle.xml")
    (tmp_path / "wrong.xml").write_text(
        "<OpenSimDocument><ForceSet><objects><CoordinateActuator name='x'>"
        "<coordinate>elbow</coordinate></CoordinateActuator></objects></ForceSet>"
        "</OpenSimDocument>")
    with pytest.raises(ModelError, match=r"CoordinateActuator 'x': coordinate 'elbow' is not in"):
        static_optimization_forces(read_osim(walk["model"]), (), (tmp_path / "wrong.xml",))
    code, out, err = run_cli(capsys, "forces", "--setup", walk["setup"], "--reserves", "-1",
                             "--results-dir", tmp_path)
    assert code == 2 and "--reserves -1" in err and err.count("\n") == 1
