"""Static optimization where the setup and the model leave elements out or
give the unusual value, against OpenSim 4.6's AnalyzeTool +
StaticOptimization in a subprocess (issue 28), on the synthetic model of
tests/synthetic_osim.py moving in all three joints:

- no <use_muscle_physiology> (OpenSim's default: true);
- a TorqueActuator between two bodies, neither of them ground, without
  <torque_is_global> (OpenSim's default: true) — its reaction on bodyB;
- a PointActuator with <point_is_global> true and no <force_is_global>
  (default false): the point in ground, the direction in the body;
- a muscle with <appliesForce> false: not an unknown, not a column;
- no <replace_force_set> (AnalyzeTool's default: false) and no
  <use_model_force_set> (true), with the reserves in a <force_set_files>
  file named relative to the setup's folder;
- a relative <results_directory>, resolved from the setup's folder while
  the working folder is elsewhere.
"""
from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest

import opensim_static_optimization as so
import synthetic_osim as synthetic
from conftest import opensim_or_skip, run_cli
from muscleopt.forces.actuators import PointActuator, TorqueActuator, model_force_set
from muscleopt.forces.setup import read_static_optimization_setup, static_optimization
from muscleopt.io import read_osim
from muscleopt.io.motion import read_motion

ACTUATORS = (
    # Neither bodyA nor bodyB is ground; no torque_is_global.
    '<TorqueActuator name="twist"><bodyA>lower</bodyA><bodyB>upper</bodyB>'
    "<axis>0.3 0.2 0.93</axis><optimal_force>20</optimal_force></TorqueActuator>"
    # point_is_global true; no force_is_global.
    '<PointActuator name="push"><body>lower</body><point>0.05 0.6 0.04</point>'
    "<point_is_global>true</point_is_global><direction>0.6 0.2 0.77</direction>"
    "<optimal_force>30</optimal_force></PointActuator>"
    # The other way round: bodyB ground, the axis in bodyA's frame; a
    # point in the body's frame (no point_is_global), the direction in ground.
    '<TorqueActuator name="twist_local"><bodyA>upper</bodyA><bodyB>ground</bodyB>'
    "<axis>0.5 -0.4 0.77</axis>"
    "<torque_is_global>false</torque_is_global><optimal_force>10</optimal_force></TorqueActuator>"
    '<PointActuator name="pull"><body>upper</body><point>0.02 -0.2 0.03</point>'
    "<direction>-0.3 0.9 0.3</direction><force_is_global>true</force_is_global>"
    "<optimal_force>15</optimal_force></PointActuator>"
    # A strong actuator that does not apply force: no unknown either.
    '<CoordinateActuator name="disabled_reserve"><appliesForce>false</appliesForce>'
    "<coordinate>elbow_angle</coordinate><optimal_force>500</optimal_force></CoordinateActuator>")
# The reserves come from a force set file, in a folder of its own.
RESERVES = ("<OpenSimDocument Version='40000'><ForceSet><objects>"
            + "".join(f'<CoordinateActuator name="{c}_reserve"><coordinate>{c}</coordinate>'
                      "<optimal_force>2</optimal_force></CoordinateActuator>"
                      for c in synthetic.COORDINATES)
            + "</objects></ForceSet></OpenSimDocument>")
# A strong muscle that would take load if it were an unknown.
DISABLED = synthetic._muscle(
    "disabled_flexor", [synthetic._point("df-o", "/bodyset/upper", "0.04 -0.05 0.0"),
                        synthetic._point("df-i", "/bodyset/lower", "0.03 -0.05 0.0")],
    force=3000.0, fiber=0.1, tendon=0.12, applies_force=False)
RESULTS = "results"
_RUN = """
import sys, opensim
opensim.Logger.removeFileSink()
opensim.Logger.setLevelString("Error")
opensim.AnalyzeTool(sys.argv[1]).run()
"""


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    """The model, motion and setup (elements left out), and OpenSim's run
    from another working folder."""
    opensim_or_skip()
    folder = tmp_path_factory.mktemp("defaults")
    source = synthetic.write_model(folder / "source.osim",
                                   forces=DISABLED + ACTUATORS)
    job = so.prepare(folder / "case", "defaults", source, synthetic.COORDINATES,
                     start=0.3, end=0.4)
    (job.folder / "forces").mkdir()
    (job.folder / "forces" / "reserves.xml").write_text(RESERVES)
    text = job.setup.read_text()
    for tag in ("use_muscle_physiology", "replace_force_set", "use_model_force_set"):
        text, removed = re.subn(rf"<{tag}>[^<]*</{tag}>\n?", "", text)
        assert removed == 1, tag
    text = text.replace("<force_set_files></force_set_files>",
                        "<force_set_files>forces/reserves.xml</force_set_files>")
    text = text.replace("<results_directory>.</results_directory>",
                        f"<results_directory>{RESULTS}</results_directory>")
    job.setup.write_text(text)
    elsewhere = folder / "elsewhere"
    elsewhere.mkdir()
    done = subprocess.run([sys.executable, "-c", _RUN, str(job.setup)], cwd=elsewhere,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    results = job.folder / RESULTS
    # OpenSim resolves results_directory from the setup's folder (AnalyzeTool::run
    # changes into it), not from the working folder.
    assert not (elsewhere / "results").exists()
    return job, elsewhere, (read_motion(results / "defaults_StaticOptimization_activation.sto"),
                            read_motion(results / "defaults_StaticOptimization_force.sto"))


def test_the_elements_under_test_are_left_out_or_unusual(job):
    case, _, _ = job
    setup_text = case.setup.read_text()
    model_text = case.model.read_text()
    for tag in ("use_muscle_physiology", "replace_force_set", "use_model_force_set"):
        assert tag not in setup_text
    twist_text = model_text[model_text.index('"twist"'):model_text.index('"push"')]
    push_text = model_text[model_text.index('"push"'):model_text.index('"twist_local"')]
    assert "torque_is_global" not in twist_text and "force_is_global" not in push_text
    setup = read_static_optimization_setup(case.setup)
    # OpenSim's defaults: physiology on; AnalyzeTool keeps the model's forces
    # (AbstractTool's replace_force_set would be true) and adds the file's.
    assert setup.use_muscle_physiology is True
    assert (setup.replace_force_set, setup.use_model_force_set) == (False, True)
    assert setup.force_set_files == (case.folder / "forces" / "reserves.xml",)
    assert setup.results_directory == case.folder / RESULTS
    model = read_osim(case.model)
    actuators = {a.name: a for a in model_force_set(model).actuators}
    twist, push = actuators["twist"], actuators["push"]
    assert isinstance(twist, TorqueActuator) and twist.torque_is_global is True
    assert (twist.body_a, twist.body_b) == ("lower", "upper")
    assert isinstance(push, PointActuator)
    assert (push.point_is_global, push.force_is_global) == (True, False)
    assert (actuators["twist_local"].body_b, actuators["twist_local"].torque_is_global) == (
        "ground", False)
    assert (actuators["pull"].point_is_global, actuators["pull"].force_is_global) == (False, True)


def test_defaults_and_optional_elements_equal_opensim(job):
    case, _, (activation, force) = job
    result = static_optimization(read_static_optimization_setup(case.setup))
    # The disabled muscle and actuator are no unknowns and no columns; the
    # actuators follow the muscles.
    assert "disabled_flexor" not in result.muscles and "disabled_reserve" not in result.muscles
    assert result.muscles == activation.labels == tuple(
        ["flexor", "extensor", "wrist_flexor", "wrist_extensor", "shoulder_flexor",
         "shoulder_extensor", "twist", "push", "twist_local", "pull"]
        + [f"{c}_reserve" for c in synthetic.COORDINATES])
    np.testing.assert_allclose(result.time, activation.time, rtol=0, atol=1e-12)
    assert result.feasible.all() and set(result.status) == {"optimal"}
    theirs = np.column_stack([force.column(m) for m in result.muscles])
    # The point and torque actuators carry load, so their geometry matters.
    for name in ("twist", "push", "twist_local", "pull"):
        assert np.abs(force.column(name)).min() > 0.1, name
    # The same optimum: objectives within 1e-6 (IPOPT at 1e-10 meets the
    # moments to its constraint tolerance, so it may sit 4e-7 below ours).
    ours_objective = (result.activations ** 2).sum(1)
    theirs_objective = (activation.values ** 2).sum(1)
    print(f"max |a - a_OpenSim| = {np.abs(result.activations - activation.values).max():.1e}, "
          f"max |F - F_OpenSim| = {np.abs(result.forces - theirs).max():.1e} N, Σa² relative "
          f"{np.abs(ours_objective / theirs_objective - 1).max():.1e}")
    np.testing.assert_allclose(ours_objective, theirs_objective, rtol=1e-6)
    np.testing.assert_allclose(result.activations, activation.values, rtol=0, atol=1e-5)
    np.testing.assert_allclose(result.forces, theirs, rtol=0, atol=5e-3)


def test_a_relative_results_directory_is_the_setups_folders(job, capsys, monkeypatch):
    case, elsewhere, (activation, _) = job
    monkeypatch.chdir(elsewhere)
    # OpenSim's files are there already (read by the fixture): --force replaces them.
    code, _, err = run_cli(capsys, "forces", "--setup", case.setup, "--force")
    assert code == 0, err
    ours = read_motion(case.folder / RESULTS / "defaults_StaticOptimization_activation.sto")
    assert not (elsewhere / "results").exists()
    assert ours.labels == activation.labels
    np.testing.assert_allclose(ours.values, activation.values, rtol=0, atol=1e-5)
