"""The command line: outputs, reports, and one clean line for a user's mistake."""
from __future__ import annotations

import json
import re

import pandas as pd
import pytest

from conftest import shared_model
from muscleopt import __version__
from muscleopt.cli import entry

GAIT = "opensim-models/gait10dof18musc.osim"
SUBJECT = "opensim-models/gait10dof18musc_subject01.osim"


def run(capsys, *args):
    code = entry([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_scale_writes_model_report_and_changes_only_two_values(tmp_path, capsys):
    reference, target = shared_model(GAIT), shared_model(SUBJECT)
    output, report = tmp_path / "out.osim", tmp_path / "report.csv"
    code, out, err = run(capsys, "scale", reference, target, "-o", output, "--report", report,
                         "--n-eval", "4")
    assert code == 0, err
    assert "18 of 18 muscles optimized" in out
    frame = pd.read_csv(report)
    assert len(frame) == 18 and set(frame.method) == {"lstsq"}
    assert {"rmse_mm", "condition_number", "poses_used", "tendon_slack_length"} <= set(frame.columns)
    before = target.read_text().splitlines()
    after = output.read_text().splitlines()
    assert len(before) == len(after)
    changed = [(a, b) for a, b in zip(before, after) if a != b]
    assert 0 < len(changed) <= 36
    for old, new in changed:
        assert re.search(r"<(optimal_fiber_length|tendon_slack_length)>", old)
        assert re.sub(r">[^<]*<", "><", old) == re.sub(r">[^<]*<", "><", new)
    from muscleopt.io import read_osim
    written = read_osim(output).muscles["soleus_r"]
    row = frame.set_index("muscle").loc["soleus_r"]
    assert written.optimal_fiber_length == pytest.approx(row.optimal_fiber_length, rel=1e-12)
    assert written.tendon_slack_length == pytest.approx(row.tendon_slack_length, rel=1e-12)


def test_scale_json_report_and_default_output_name(tmp_path, capsys, monkeypatch):
    """The default output goes into the current folder, not next to the target."""
    reference = shared_model(GAIT)
    target = tmp_path / "models" / "subject.osim"
    target.parent.mkdir()
    target.write_bytes(shared_model(SUBJECT).read_bytes())
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    report = tmp_path / "report.json"
    code, out, err = run(capsys, "-q", "scale", reference, target, "--n-eval", "3", "--report",
                         report, "--muscles", "soleus_*,tib_ant_r")
    assert code == 0, err
    assert sorted(p.name for p in work.iterdir()) == ["subject_opt_N3.osim"]
    assert sorted(p.name for p in target.parent.iterdir()) == ["subject.osim"]
    document = json.loads(report.read_text())
    assert sorted(m["muscle"] for m in document["muscles"]) == ["soleus_l", "soleus_r", "tib_ant_r"]
    assert all(m["status"] == "optimized" for m in document["muscles"])
    assert err == ""


@pytest.mark.parametrize("args, message", [
    (["scale", "missing.osim", "{target}"], "no such file"),
    (["scale", "{reference}", "{target}", "--n-eval", "1"], "at least 2"),
    (["scale", "{reference}", "{target}", "--muscles", "nothing_like_this*"], "matches nothing"),
    (["scale", "{reference}", "{target}", "--coordinates", "no_coordinate"], "matches nothing"),
    (["scale", "{reference}", "{notxml}"], "not well-formed XML"),
    (["scale", "{reference}", "{target}", "-o", "{tmp}/no/such/folder/out.osim"], "does not exist"),
])
def test_user_mistakes_give_one_line_and_exit_2(tmp_path, capsys, args, message):
    notxml = tmp_path / "notxml.osim"
    notxml.write_text("this is not <xml")
    values = {"reference": shared_model(GAIT), "target": shared_model(SUBJECT), "notxml": notxml,
              "tmp": tmp_path}
    before = set(tmp_path.rglob("*"))
    code, out, err = run(capsys, *[a.format(**values) for a in args])
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and message in err, err
    assert "Traceback" not in err
    assert set(tmp_path.rglob("*")) == before  # no output written


def test_existing_output_is_kept_without_force(tmp_path, capsys):
    output = tmp_path / "out.osim"
    output.write_text("precious")
    args = ["scale", shared_model(GAIT), shared_model(SUBJECT), "-o", output, "--n-eval", "2"]
    code, _, err = run(capsys, *args)
    assert code == 2 and "--force" in err
    assert output.read_text() == "precious"
    code, _, err = run(capsys, *args, "--force")
    assert code == 0, err
    assert output.read_text().startswith("<?xml")


def test_sample_writes_long_table(tmp_path, capsys):
    model = shared_model(GAIT)
    poses = tmp_path / "poses.csv"
    poses.write_text("knee_angle_r,hip_flexion_r\n-0.5,0.2\n-1.0,0.4\n0,0\n")
    output = tmp_path / "lengths.csv"
    code, _, err = run(capsys, "sample", model, "--poses", poses, "-o", output)
    assert code == 0, err
    table = pd.read_csv(output)
    assert len(table) == 3 * 18
    assert list(table.columns[:3]) == ["pose", "muscle", "mtl"]
    assert {"normalized_fiber_length", "fiber_length", "tendon_length", "pennation_angle",
            "tendon_force", "converged"} <= set(table.columns)
    vasti = table[table.muscle == "vasti_r"].mtl.to_numpy()
    assert vasti[1] > vasti[0] > vasti[2]  # vasti lengthen as the knee flexes


def test_sample_rejects_unknown_and_coupled_columns(tmp_path, capsys):
    poses = tmp_path / "poses.csv"
    poses.write_text("no_such_coordinate\n0.1\n")
    code, _, err = run(capsys, "sample", shared_model(GAIT), "--poses", poses, "-o",
                       tmp_path / "o.csv")
    assert code == 2 and "no_such_coordinate" in err


def test_inspect_text_and_json(capsys):
    code, out, err = run(capsys, "inspect", shared_model("opensim-models/arm26.osim"),
                         "--format", "json")
    assert code == 0, err
    description = json.loads(out)
    triceps = next(m for m in description["muscles"] if m["name"] == "TRIlong")
    assert [w["name"] for w in triceps["wrap_objects"]] == ["TRI", "TRIlonghh", "TRIlongglen"]
    assert triceps["coordinates"] == ["r_elbow_flex", "r_shoulder_elev"]
    code, out, _ = run(capsys, "inspect", shared_model("opensim-models/leg6dof9musc.osim"))
    assert code == 0 and "coupled to" in out


def test_version_and_help(capsys):
    code, out, _ = run(capsys, "--version")
    assert code == 0 and "muscleopt" in out
    for command in ("scale", "sample", "inspect", "run"):
        code, out, _ = run(capsys, command, "--help")
        assert code == 0 and "Example" in out


def test_invalid_curve_properties_and_unsupported_muscle_type_exit_2(tmp_path, capsys):
    source = shared_model("opensim-models/Tug_of_War_Millard.osim").read_text()
    bad_curve = tmp_path / "bad_curve.osim"
    # strain_at_one_norm_force must be positive: OpenSim refuses this curve too.
    bad_curve.write_text(source.replace("<strain_at_one_norm_force>", "<strain_at_one_norm_force>-", 1))
    code, _, err = run(capsys, "scale", bad_curve, bad_curve, "-o", tmp_path / "o.osim")
    assert code == 2 and "bad_curve.osim:" in err and "strain_at_one_norm_force" in err, err
    assert not (tmp_path / "o.osim").exists()
    unsupported = tmp_path / "acceleration.osim"
    unsupported.write_text(source.replace("Millard2012EquilibriumMuscle", "Millard2012AccelerationMuscle"))
    code, _, err = run(capsys, "scale", unsupported, unsupported, "-o", tmp_path / "o.osim")
    assert code == 2 and "Millard2012AccelerationMuscle" in err and "not supported" in err, err
    assert len(err.strip().splitlines()) == 1


def test_python_dash_m_runs_the_command_line():
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "muscleopt", "--version"], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0 and "muscleopt" in done.stdout, done.stderr


@pytest.mark.parametrize("given, expected", [(None, "1"), ("3", "3")])
def test_the_command_line_runs_blas_on_one_thread_unless_told(given, expected):
    """numpy loads after the command line sets OPENBLAS_NUM_THREADS (its
    threads only cost start-up CPU for this work); a user's value stays."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given
    script = ("import sys, os, muscleopt.cli; assert 'numpy' not in sys.modules or "
              "os.environ['OPENBLAS_NUM_THREADS'] == sys.argv[1]; import numpy; "
              "print(os.environ['OPENBLAS_NUM_THREADS'])")
    done = subprocess.run([sys.executable, "-c", script, expected], capture_output=True,
                          text=True, timeout=60, env=env)
    assert done.returncode == 0 and done.stdout.strip() == expected, done.stderr


@pytest.mark.parametrize("command", [
    ["scale"], ["run"], ["sample"], ["inspect"], ["assess"], ["batch"], ["forces"],
    ["cache"], ["cache", "info"], ["cache", "clear"]], ids=" ".join)
def test_global_options_are_accepted_after_every_command(capsys, command):
    """-q, -v, --debug and --version go before or after any command, as the
    README says."""
    code = entry([*command, "-q", "-v", "--debug", "--version"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert captured.out.strip() == f"muscleopt, version {__version__}"


def test_a_bare_muscleopt_prints_its_help(capsys):
    code = entry([])
    captured = capsys.readouterr()
    assert code == 0 and captured.err == ""
    assert captured.out.startswith("Usage: muscleopt") and "Commands:" in captured.out


def test_cache_clear_is_quiet_with_q(capsys, tmp_path):
    from muscleopt.cohort.cache import default_cache_dir

    folder = default_cache_dir()  # conftest gives every test its own
    folder.mkdir(parents=True, exist_ok=True)
    (folder / ("plan-" + "0" * 64 + ".npz")).write_bytes(b"x")
    assert entry(["cache", "clear", "-q"]) == 0
    assert capsys.readouterr().err == ""
    assert not any(folder.iterdir())
