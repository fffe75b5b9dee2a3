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


def _setup_with(tmp_path, name, old, new):
    """The arm26 setup copied with absolute paths and one element's text replaced."""
    text = _arm26_setup(tmp_path).read_text()
    assert old in text, old
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


def test_results_folder_is_made_only_after_every_check(capsys, tmp_path):
    """--results-dir that does not exist is made (OpenSim's AnalyzeTool makes
    its results directory) with the three outputs in it; on a usage error
    nothing is made; a file or a missing parent is one line, exit 2."""
    setup = _arm26_setup(tmp_path)
    made = tmp_path / "new"
    # A usage error found after reading the setup: no folder.
    code, _, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", made,
                           "--reserves", "0")
    assert code == 2 and "--reserves 0" in err and err.count("\n") == 1, err
    bad = _setup_with(tmp_path, "bad_Setup.xml", "<output_precision> 20 </output_precision>",
                      "<output_precision> inf </output_precision>")
    code, _, err = run_cli(capsys, "forces", "--setup", setup, "--setup", bad, "--results-dir",
                           made)
    assert code == 2 and "output_precision" in err and err.count("\n") == 1, err
    assert not made.exists()
    code, out, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", made)
    assert code == 0, err
    assert sorted(p.name for p in made.iterdir()) == [
        f"arm26_StaticOptimization_{kind}.sto" for kind in ("activation", "certificate", "force")]
    # A results folder that is a file; one whose parent is missing.
    (tmp_path / "file").write_text("x")
    for folder, words in ((tmp_path / "file", "is a file"),
                          (tmp_path / "missing" / "results", "does not exist")):
        code, _, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", folder)
        assert code == 2 and words in err and err.count("\n") == 1, err
    assert not (tmp_path / "missing").exists()
    # The setup's own results_directory (relative to the setup's folder) too.
    own = _setup_with(tmp_path, "own_Setup.xml", "<results_directory> . </results_directory>",
                      "<results_directory> own_results </results_directory>")
    code, _, err = run_cli(capsys, "forces", "--setup", own)
    assert code == 0, err
    assert (tmp_path / "own_results" / "arm26_StaticOptimization_force.sto").is_file()


@pytest.mark.parametrize("element, old, new", [
    ("activation_exponent", "<activation_exponent>       2.00000000 </activation_exponent>",
     "<activation_exponent> nan </activation_exponent>"),
    ("activation_exponent", "<activation_exponent>       2.00000000 </activation_exponent>",
     "<activation_exponent> inf </activation_exponent>"),
    ("activation_exponent", "<activation_exponent>       2.00000000 </activation_exponent>",
     "<activation_exponent> 0 </activation_exponent>"),
    ("activation_exponent", "<activation_exponent>       2.00000000 </activation_exponent>",
     "<activation_exponent> -1 </activation_exponent>"),
    ("output_precision", "<output_precision> 20 </output_precision>",
     "<output_precision> nan </output_precision>"),
    ("output_precision", "<output_precision> 20 </output_precision>",
     "<output_precision> 1e400 </output_precision>"),
    ("output_precision", "<output_precision> 20 </output_precision>",
     "<output_precision> 41 </output_precision>"),
])
def test_bad_setup_numbers_are_one_line_and_write_nothing(capsys, tmp_path, element, old, new):
    """Issue 28's real bugs: <activation_exponent>nan was accepted (nan <= 0
    is False) and a non-finite <output_precision> was an internal error."""
    bad = _setup_with(tmp_path, "bad_Setup.xml", old, new)
    results = tmp_path / "results"
    code, out, err = run_cli(capsys, "forces", "--setup", bad, "--results-dir", results)
    assert code == 2 and err.count("\n") == 1, err
    assert f"<{element}>" in err and "bad_Setup.xml:" in err and "internal" not in err
    assert not results.exists()


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf"])
def test_reserves_must_be_a_positive_force(capsys, tmp_path, value):
    code, _, err = run_cli(capsys, "forces", "--setup", _arm26_setup(tmp_path), "--reserves",
                           value, "--results-dir", tmp_path / "results")
    assert code == 2 and err.count("\n") == 1 and "optimal force" in err, err
    assert not (tmp_path / "results").exists()


def test_certificate_file_and_an_infeasible_frame(capsys, tmp_path):
    """The certificate beside the activations: per frame the objective (sum
    a^2 of the activation file), a duality gap and KKT residual ~0 and
    status 0; a muscle made too weak leaves frames infeasible: status 1 in
    the file and a warning with its time."""
    setup = _arm26_setup(tmp_path)
    code, out, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", tmp_path / "a")
    assert code == 0, err
    certificate = read_motion(tmp_path / "a" / "arm26_StaticOptimization_certificate.sto")
    activations = read_motion(tmp_path / "a" / "arm26_StaticOptimization_activation.sto")
    assert certificate.labels == ("objective", "duality_gap", "kkt_residual", "moment_residual",
                                  "status")
    np.testing.assert_array_equal(certificate.time, activations.time)
    np.testing.assert_allclose(certificate.column("objective"), (activations.values ** 2).sum(1),
                               rtol=1e-12)
    assert np.abs(certificate.column("duality_gap")).max() < 1e-12
    assert certificate.column("kkt_residual").max() < 1e-9
    assert certificate.column("moment_residual").max() < 1e-9
    assert np.all(certificate.column("status") == 0)
    # Weak muscles: every max_isometric_force divided by 7.
    model = tmp_path / "weak.osim"
    text = shared_model("opensim-models/arm26.osim").read_text()
    import re
    model.write_text(re.sub(r"<max_isometric_force>\s*([0-9.]+)\s*</max_isometric_force>",
                            lambda m: f"<max_isometric_force>{float(m.group(1)) / 7}"
                                      "</max_isometric_force>", text))
    weak = tmp_path / "weak_Setup.xml"
    weak.write_text(setup.read_text().replace(str(shared_model("opensim-models/arm26.osim")),
                                              str(model)))
    code, out, err = run_cli(capsys, "forces", "--setup", weak, "--results-dir", tmp_path / "b")
    assert code == 0, err
    text = (tmp_path / "b" / "arm26_StaticOptimization_certificate.sto").read_text()
    rows = [line.split("\t") for line in text.split("endheader\n")[1].splitlines()[1:]]
    status = np.array([int(row[-1]) for row in rows])
    times = [float(row[0]) for row in rows]
    infeasible = np.flatnonzero(status == 1)
    assert 0 < infeasible.size < len(rows) and set(status) <= {0, 1}
    assert f"{infeasible.size} infeasible" in out
    for f in infeasible:
        assert f"t = {times[f]:.6f} s: the muscles cannot produce" in err
        assert rows[f][2] == "nan" and rows[f][3] == "nan"  # gap and KKT: no optimum
        assert float(rows[f][4]) > 1e-3  # the moment residual is the missing moment


def test_forces_help_shows_an_example(capsys):
    code, out, _ = run_cli(capsys, "forces", "--help")
    assert code == 0
    example = out[out.index("Examples:"):].splitlines()[1].strip()
    assert example.startswith("muscleopt forces --setup ") and "--results-dir" in example


def test_exponent_one_setup_equals_opensims_p1_result(capsys, tmp_path):
    """The shared arm26_p1 setup (activation_exponent 1) through forces
    --setup: the LP, its sum a never above OpenSim 4.6's (whose IPOPT stops
    at its default 1e-4) and its activations within 1e-3."""
    setup = shared_model(FOLDER + "arm26_p1_Setup_StaticOptimization.xml")
    code, out, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", tmp_path)
    assert code == 0, err
    ours = read_motion(tmp_path / "arm26_p1_StaticOptimization_activation.sto")
    theirs = read_motion(shared_model(FOLDER + "arm26_p1_StaticOptimization_activation.sto"))
    assert ours.labels == theirs.labels
    excess = ours.values.sum(1) - theirs.values.sum(1)
    error = np.abs(ours.values - theirs.values).max()
    print(f"arm26 p = 1: sum a - OpenSim's in [{excess.min():.1e}, {excess.max():.1e}], "
          f"max |a - a_OpenSim| = {error:.1e}")
    assert excess.max() <= 1e-6 and error < 1e-3
    # Not the QP's answer: p = 2 puts every muscle above its bound.
    squared = read_motion(shared_model(FOLDER + "arm26_StaticOptimization_activation.sto"))
    assert np.abs(ours.values - squared.values).max() > 0.05
    certificate = read_motion(tmp_path / "arm26_p1_StaticOptimization_certificate.sto")
    np.testing.assert_allclose(certificate.column("objective"), ours.values.sum(1), rtol=1e-9)


def test_readme_example_makes_results_and_figures_folders(capsys, tmp_path, monkeypatch):
    """README "Muscle forces": --results-dir so_results --plots so_results/figures
    on a fresh checkout, where neither folder exists."""
    monkeypatch.chdir(tmp_path)
    setup = shared_model(FOLDER + "arm26_Setup_StaticOptimization.xml")
    code, out, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", "so_results",
                             "--plots", "so_results/figures")
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "so_results").iterdir()) == [
        "arm26_StaticOptimization_activation.sto", "arm26_StaticOptimization_certificate.sto",
        "arm26_StaticOptimization_force.sto", "figures"]
    assert sorted(p.name for p in (tmp_path / "so_results" / "figures").iterdir()) == [
        "activations.png", "forces.png"]
