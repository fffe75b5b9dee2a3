"""``muscleopt forces --setup``: OpenSim's arm26 static optimization setup
in, OpenSim's two files out (issue 13, item 5)."""
from __future__ import annotations

import numpy as np

from conftest import run_cli, shared_model
from muscleopt.io import read_osim
from muscleopt.io.motion import read_motion

FOLDER = "opensim-static-optimization/"


def test_forces_command_writes_opensim_files(capsys, tmp_path):
    setup = shared_model(FOLDER + "arm26_Setup_StaticOptimization.xml")
    code, out, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", tmp_path)
    assert code == 0, err
    assert "61 frames, 0 infeasible" in out
    for kind, tolerance in (("activation", 0.005), ("force", 2.0)):
        ours_path = tmp_path / f"arm26_StaticOptimization_{kind}.sto"
        theirs_path = shared_model(FOLDER + f"arm26_StaticOptimization_{kind}.sto")
        ours, theirs = ours_path.read_text(), theirs_path.read_text()
        header = theirs[:theirs.index("endheader")]
        assert ours.startswith(header + "endheader\ntime\tTRIlong\tTRIlat\tTRImed\tBIClong\t"
                                        "BICshort\tBRA\n")
        # Same time stamps to the last printed digit, same layout.
        lines, expected_lines = ours.splitlines(), theirs.splitlines()
        assert len(lines) == len(expected_lines)
        assert [l.split("\t")[0] for l in lines] == [l.split("\t")[0] for l in expected_lines]
        values, expected = read_motion(ours_path), read_motion(theirs_path)
        assert np.abs(values.values - expected.values).max() < tolerance
    # The setup's exponent 1 selects the LP.
    setup_p1 = shared_model(FOLDER + "arm26_p1_Setup_StaticOptimization.xml")
    code, out, err = run_cli(capsys, "forces", "--setup", setup_p1, "--results-dir", tmp_path)
    assert code == 0, err
    assert (tmp_path / "arm26_p1_StaticOptimization_force.sto").is_file()
    # Existing outputs are refused without --force, nothing rewritten.
    code, out, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", tmp_path)
    assert code == 2 and "exists" in err and err.count("\n") == 1


def test_forces_command_bad_setups(capsys, tmp_path):
    code, _, err = run_cli(capsys, "forces", "--setup", tmp_path / "none.xml")
    assert code == 2 and "no such setup file" in err
    bad = tmp_path / "bad.xml"
    bad.write_text("<OpenSimDocument>\n<AnalyzeTool name='x'>\n<model_file> m.osim </model_file>\n"
                   "<coordinates_file> c.mot </coordinates_file>\n<AnalysisSet><objects>\n"
                   "<StaticOptimization><activation_exponent> two </activation_exponent>\n"
                   "</StaticOptimization></objects></AnalysisSet></AnalyzeTool></OpenSimDocument>\n")
    code, _, err = run_cli(capsys, "forces", "--setup", bad, "--results-dir", tmp_path)
    assert code == 2 and "activation_exponent" in err and "bad.xml:6:" in err, err
    assert list(tmp_path.glob("*.sto")) == []


def _arm26_setup(tmp_path, physiology="true"):
    """OpenSim's arm26 setup, copied with absolute paths and the given
    use_muscle_physiology."""
    source = shared_model(FOLDER + "arm26_Setup_StaticOptimization.xml")
    text = source.read_text()
    text = text.replace("../opensim-models/arm26.osim",
                        str(shared_model("opensim-models/arm26.osim")))
    text = text.replace("arm26_InverseKinematics.mot",
                        str(shared_model(FOLDER + "arm26_InverseKinematics.mot")))
    text = text.replace("<use_muscle_physiology> true </use_muscle_physiology>",
                        f"<use_muscle_physiology> {physiology} </use_muscle_physiology>")
    assert f"<use_muscle_physiology> {physiology} </use_muscle_physiology>" in text
    path = tmp_path / "arm26_Setup_StaticOptimization.xml"
    path.write_text(text)
    return path


def test_forces_command_passive_and_ideal_force_generators(capsys, tmp_path):
    from muscleopt.forces.setup import read_static_optimization_setup, static_optimization

    setup = _arm26_setup(tmp_path)
    plain_dir, passive_dir = tmp_path / "plain", tmp_path / "passive"
    plain_dir.mkdir()
    passive_dir.mkdir()
    for folder, extra in ((plain_dir, ()), (passive_dir, ("--passive",))):
        code, out, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", folder,
                                 *extra)
        assert code == 0, err
    expected = static_optimization(read_static_optimization_setup(setup), passive=True)
    written = read_motion(passive_dir / "arm26_StaticOptimization_force.sto")
    np.testing.assert_allclose(written.values, expected.forces, rtol=0, atol=1e-12)
    plain = read_motion(plain_dir / "arm26_StaticOptimization_force.sto")
    assert np.abs(written.values - plain.values).max() > 10.0  # N: the passive forces count
    # use_muscle_physiology false (ideal force generators): F = a F_iso.
    folder = tmp_path / "ideal"
    folder.mkdir()
    code, out, err = run_cli(capsys, "forces", "--setup", _arm26_setup(folder, "false"),
                             "--results-dir", folder)
    assert code == 0, err
    activations = read_motion(folder / "arm26_StaticOptimization_activation.sto")
    forces = read_motion(folder / "arm26_StaticOptimization_force.sto")
    model = read_osim(shared_model("opensim-models/arm26.osim"))
    strength = np.array([model.muscles[m].max_isometric_force for m in forces.labels])
    np.testing.assert_allclose(forces.values, activations.values * strength, rtol=1e-14)
