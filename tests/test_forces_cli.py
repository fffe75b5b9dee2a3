"""``muscleopt forces --setup``: OpenSim's arm26 static optimization setup
in, OpenSim's two files out (issue 13, item 5)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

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


def test_setup_values_after_comments_are_read_as_opensim_reads_them(tmp_path):
    """OpenSim takes a value element's one text node wherever it sits among
    comments; so do the AnalyzeTool setup and the ExternalLoads readers."""
    import shutil

    from muscleopt.errors import ModelError
    from muscleopt.forces.setup import read_static_optimization_setup
    from muscleopt.io.external_loads import read_external_loads

    source = shared_model(FOLDER + "arm26_p1_Setup_StaticOptimization.xml")
    for name in ("arm26.osim", "arm26_InverseKinematics.mot"):
        if (source.parent / name).is_file():
            shutil.copy(source.parent / name, tmp_path / name)
    text = source.read_text()
    text = text.replace("<initial_time>       0.250000000 </initial_time>",
                        "<initial_time><!-- s --> 0.3 </initial_time>")
    text = text.replace("<activation_exponent> 1 </activation_exponent>",
                        "<activation_exponent><!-- p -->3</activation_exponent>")
    (tmp_path / "setup.xml").write_text(text)
    setup = read_static_optimization_setup(tmp_path / "setup.xml")
    assert setup.initial_time == 0.3 and setup.activation_exponent == 3.0
    (tmp_path / "split.xml").write_text(text.replace("<!-- p -->3", "1<!-- p -->3"))
    with pytest.raises(ModelError, match="split by a comment"):
        read_static_optimization_setup(tmp_path / "split.xml")
    # An ExternalLoads file whose datafile follows a comment.
    (tmp_path / "grf.mot").write_text(
        "grf\nversion=1\nnRows=2\nnColumns=4\ninDegrees=no\nendheader\n"
        "time\tF_vx\tF_vy\tF_vz\n0\t1\t2\t3\n1\t1\t2\t3\n")
    (tmp_path / "loads.xml").write_text(
        '<?xml version="1.0"?><OpenSimDocument Version="40000"><ExternalLoads name="l">'
        '<objects/><datafile><!-- the forces -->grf.mot</datafile></ExternalLoads>'
        '</OpenSimDocument>')
    loads = read_external_loads(tmp_path / "loads.xml")
    assert Path(loads.data.file).name == "grf.mot" and loads.data.values.shape == (2, 3)


def test_forces_command_takes_a_cohort_of_setups_all_or_nothing(capsys, tmp_path):
    """Several --setup in one run: each trial's files as a run of its own
    writes them, figures in a folder per setup; a name written twice, a
    failing trial or --moments with several setups write nothing."""
    single, cohort = tmp_path / "single", tmp_path / "cohort"
    single.mkdir()
    cohort.mkdir()
    first = _arm26_setup(single)
    second = tmp_path / "trial2_Setup.xml"
    second.write_text(first.read_text().replace('<AnalyzeTool name="arm26">',
                                                '<AnalyzeTool name="trial2">'))
    assert 'name="trial2"' in second.read_text()
    code, _, err = run_cli(capsys, "forces", "--setup", first, "--results-dir", single)
    assert code == 0, err
    code, out, err = run_cli(capsys, "forces", "--setup", first, "--setup", second,
                             "--results-dir", cohort, "--plots", cohort / "plots")
    assert code == 0, err
    assert out.count("61 frames, 0 infeasible") == 2 and "trial2: 61 frames" in out
    for kind in ("activation", "force"):
        name = f"_StaticOptimization_{kind}.sto"
        assert (cohort / f"arm26{name}").read_bytes() == (single / f"arm26{name}").read_bytes()
        assert (cohort / f"trial2{name}").read_bytes() == (single / f"arm26{name}").read_bytes()
    for name in ("arm26", "trial2"):
        assert sorted(p.name for p in (cohort / "plots" / name).iterdir()) == [
            "activations.png", "forces.png"]
    # The same trial name twice into one folder.
    empty = tmp_path / "empty"
    empty.mkdir()
    code, _, err = run_cli(capsys, "forces", "--setup", first, "--setup", first,
                           "--results-dir", empty)
    assert code == 2 and "given as both" in err and err.count("\n") == 1, err
    # A trial that fails (its motion file is gone) leaves the others unwritten.
    broken = tmp_path / "broken_Setup.xml"
    broken.write_text(second.read_text().replace('name="trial2"', 'name="broken"').replace(
        str(shared_model(FOLDER + "arm26_InverseKinematics.mot")), str(tmp_path / "gone.mot")))
    code, _, err = run_cli(capsys, "forces", "--setup", first, "--setup", broken,
                           "--results-dir", empty)
    assert code == 2 and "gone.mot" in err, err
    assert list(empty.iterdir()) == []
    code, _, err = run_cli(capsys, "forces", "--setup", first, "--setup", second,
                           "--moments", first, "--results-dir", empty)
    assert code == 2 and "one --setup" in err
    assert list(empty.iterdir()) == []
