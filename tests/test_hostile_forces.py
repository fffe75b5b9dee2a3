"""Hostile inputs to ``muscleopt forces`` (issue 26): no input overwritten,
no output outside the results folder, no silent wrong result (a window
outside the motion, columns that do not fit the model, NaN written, setup
fields ignored), bounded time and memory.

Each case runs the command in its own process (tests/test_hostile.py's
runner) with a 3 GB address-space limit and a 60 s timeout; a refusal
must stay under 1 GB of resident memory and 20 s of CPU. The leg sample
model (copied into the test's folder) with a motion made by
tests/hostile_inputs.py: no ../shared needed.
"""
from __future__ import annotations

import math
import os
import resource
import subprocess

import numpy as np
import pytest

import hostile_inputs as make
from test_hostile import command, refused, state

MEMORY = 3 * 1024 ** 3
TIMEOUT = 60
REFUSAL_RSS = 1024 ** 3
REFUSAL_CPU = 20.0


def forces(folder, *args, rss=None):
    argv, env = command("forces", *map(str, args), cwd=folder, rss=rss)
    env["HOSTILE_MEMORY"] = str(MEMORY)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    result = subprocess.run(argv, cwd=folder, env=env, capture_output=True, text=True,
                            timeout=TIMEOUT)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    result.cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return result


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """The work folder: a copy of the leg reference, a motion, a setup and
    an empty results folder ``res``."""
    work = tmp_path / "work"
    work.mkdir()
    model = work / "leg.osim"
    model.write_bytes(make.LEG_REFERENCE.read_bytes())
    monkeypatch.setattr(make, "LEG_REFERENCE", model)
    (work / "res").mkdir()
    make.leg_motion(work)
    make.forces_setup(work)
    return work


def refuse_unchanged(folder, *args, words=()):
    """Refused with one line, nothing under ``folder`` changed, within the
    refusal's memory and CPU bounds."""
    before = state(folder)
    rss = folder.parent / "rss"
    result = forces(folder, *args, rss=rss)
    line = refused(result, *words)
    assert state(folder) == before
    assert int(rss.read_text()) * 1024 < REFUSAL_RSS
    assert result.cpu < REFUSAL_CPU
    return line


def warned(result, *words):
    """Exit 0 and a warning line holding every word."""
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.startswith("warning: ")]
    assert any(all(w in line for w in words) for line in lines), result.stderr
    return lines


def frames(folder, name="leg"):
    from muscleopt.io.motion import read_motion

    return read_motion(folder / "res" / f"{name}_StaticOptimization_activation.sto")


# -- the default: a valid setup runs, with no warning -------------------------------------

def test_the_valid_setup_runs_without_warnings(folder):
    result = forces(folder, "--setup", "setup.xml", "--reserves", "100")
    assert result.returncode == 0 and result.stderr == "", result.stderr
    written = frames(folder)
    np.testing.assert_allclose(written.time, np.linspace(0, 1, 41), atol=1e-8)
    assert np.isfinite(written.values).all()


# -- 1. no input overwritten, nothing outside the results folder -----------------------------

@pytest.mark.parametrize("target", ["leg.osim", "motion.mot", "setup.xml", "moments.sto"])
def test_force_never_writes_through_a_link_to_an_input(folder, target):
    (folder / "moments.sto").write_text((folder / "motion.mot").read_text())
    link = folder / "res" / "leg_StaticOptimization_force.sto"
    link.symlink_to(folder / target)
    args = ["--moments", "moments.sto"] if target == "moments.sto" else []
    refuse_unchanged(folder, "--setup", "setup.xml", "--force", *args,
                     words=("would overwrite the input",))


def test_an_output_named_like_the_motion(folder):
    os.replace(folder / "motion.mot", folder / "res" / "leg_StaticOptimization_force.sto")
    make.forces_setup(folder, motion="res/leg_StaticOptimization_force.sto")
    refuse_unchanged(folder, "--setup", "setup.xml", "--force",
                     words=("would overwrite the input",))


def test_an_output_linked_to_a_figure_of_the_same_run(folder):
    (folder / "figs").mkdir()
    (folder / "figs" / "forces.png").write_bytes(b"png")
    (folder / "res" / "leg_StaticOptimization_force.sto").symlink_to(folder / "figs" /
                                                                     "forces.png")
    refuse_unchanged(folder, "--setup", "setup.xml", "--plots", "figs", "--force",
                     words=("given as both",))


@pytest.mark.parametrize("name", ["../escape", "/tmp/absolute", "a/b", "..", "a\\b"])
def test_the_tool_name_stays_inside_the_results_folder(folder, name):
    make.forces_setup(folder, name=name)
    refuse_unchanged(folder, "--setup", "setup.xml", "--force", words=("AnalyzeTool name",))


def test_plots_named_like_an_output_leave_nothing(folder):
    refuse_unchanged(folder, "--setup", "setup.xml", "--plots",
                     "res/leg_StaticOptimization_force.sto", words=("--plots folder",))


def test_plots_folder_removed_when_the_write_fails(folder, monkeypatch, capsys):
    """In process: the write fails after the figures' folder was made."""
    from conftest import run_cli
    from muscleopt.errors import UserError
    import muscleopt.io.files as files

    def failing(*args, **kwargs):
        raise UserError("disk full")

    monkeypatch.setattr(files, "write_all_atomically", failing)
    monkeypatch.chdir(folder)
    code, _, err = run_cli(capsys, "forces", "--setup", "setup.xml", "--reserves", "100",
                           "--plots", "figs")
    assert code == 2 and "disk full" in err
    assert not (folder / "figs").exists()
    assert list((folder / "res").iterdir()) == []


# -- 2. limits ------------------------------------------------------------------------------

def test_a_motion_of_200k_rows(folder):
    from muscleopt.io.limits import MAX_MOTION_ROWS

    rows = 200_000
    with open(folder / "motion.mot", "w") as stream:
        stream.write("m\nversion=1\ninDegrees=no\nendheader\n")
        stream.write("\t".join(("time",) + make.LEG_COORDINATES) + "\n")
        zeros = "\t0" * len(make.LEG_COORDINATES) + "\n"
        stream.writelines(f"{i / 1000:.3f}{zeros}" for i in range(rows))
    line = refuse_unchanged(folder, "--setup", "setup.xml", words=("200,000 rows",
                                                                   "MAX_MOTION_ROWS"))
    assert f"{MAX_MOTION_ROWS:,}" in line


def test_a_motion_of_2m_rows_is_refused_by_its_size(folder):
    path = folder / "motion.mot"
    path.write_bytes(path.read_bytes())
    os.truncate(path, 2_000_000 * 40)  # sparse: no disk
    refuse_unchanged(folder, "--setup", "setup.xml", words=("motion files",))


def test_rows_are_counted_before_the_lines_are_split(folder):
    """20 million rows of "00" in 60 MB, within the byte limit: refused in
    bounded memory (split into Python strings they would take ~1.2 GB)."""
    with open(folder / "motion.mot", "w") as stream:
        stream.write("m\nversion=1\nendheader\ntime\n")
        stream.write("00\n" * 20_000_000)
    refuse_unchanged(folder, "--setup", "setup.xml", words=("20,000,000 rows",))


def test_a_motion_at_the_row_limit_is_read(tmp_path):
    from muscleopt.io.limits import MAX_MOTION_ROWS
    from muscleopt.io.motion import read_motion

    path = tmp_path / "m.sto"
    with open(path, "w") as stream:
        stream.write("m\nversion=1\nendheader\ntime\tx\n")
        stream.writelines(f"{i}\t0\n" for i in range(MAX_MOTION_ROWS))
    assert read_motion(path).time.size == MAX_MOTION_ROWS
    with open(path, "a") as stream:
        stream.write(f"{MAX_MOTION_ROWS}\t0\n")
    from muscleopt.errors import UserError
    with pytest.raises(UserError, match="MAX_MOTION_ROWS"):
        read_motion(path)


# -- 3. the time window ---------------------------------------------------------------------

@pytest.mark.parametrize("start, end, words", [
    ("5", "10", ("outside the motion's times 0..1 s",)),
    ("0.8", "0.2", ("<initial_time> 0.8 s is after <final_time> 0.2 s",)),
    ("nan", "0.5", ("<initial_time> nan",)),
    ("0.2", "inf", ("<final_time> inf",)),
    ("-inf", "0.5", ("<initial_time> -inf",)),
])
def test_windows_that_select_no_real_frame_are_refused(folder, start, end, words):
    make.forces_setup(folder, tool={"initial_time": start, "final_time": end,
                                    "lowpass_cutoff_frequency_for_coordinates": "6"})
    refuse_unchanged(folder, "--setup", "setup.xml", words=words)


def test_a_partly_outside_window_is_clipped_with_a_warning(folder):
    make.forces_setup(folder, tool={"initial_time": "0.5", "final_time": "2",
                                    "lowpass_cutoff_frequency_for_coordinates": "6"})
    result = forces(folder, "--setup", "setup.xml", "--reserves", "100")
    warned(result, "reaches past the motion's times 0..1 s", "clipped to 0.5..1 s")
    written = frames(folder)
    # Not the filter's padding (up to 1.5 s): the file's own times.
    assert written.time[0] == pytest.approx(0.5) and written.time[-1] == pytest.approx(1.0)


def test_strict_refuses_a_partly_outside_window(folder):
    make.forces_setup(folder, tool={"initial_time": "-0.5", "final_time": "0.5"})
    refuse_unchanged(folder, "--setup", "setup.xml", "--strict", words=("clipped", "--strict"))


@pytest.mark.parametrize("cutoff", ["nan", "inf", "0"])
def test_cutoffs_that_filter_nothing_or_everything_are_refused(folder, cutoff):
    make.forces_setup(folder, tool={"lowpass_cutoff_frequency_for_coordinates": cutoff})
    refuse_unchanged(folder, "--setup", "setup.xml",
                     words=("<lowpass_cutoff_frequency_for_coordinates>",))


# -- 4. motion and moments that do not fit the model ----------------------------------------

def test_a_missing_free_coordinate_is_refused(folder):
    columns = tuple(c for c in make.LEG_COORDINATES if c != "knee_angle_r")
    make.leg_motion(folder, columns=columns)
    refuse_unchanged(folder, "--setup", "setup.xml", words=("knee_angle_r", "free coordinate"))


def test_a_misspelt_coordinate_is_refused(folder):
    labels = tuple("knee_anlge_r" if c == "knee_angle_r" else c for c in make.LEG_COORDINATES)
    make.leg_motion(folder, labels=labels)
    refuse_unchanged(folder, "--setup", "setup.xml", words=("knee_angle_r",))


def test_a_missing_locked_coordinate_is_held_with_a_warning(folder):
    columns = tuple(c for c in make.LEG_COORDINATES if c != "pelvis_ty")
    make.leg_motion(folder, columns=columns)
    result = forces(folder, "--setup", "setup.xml", "--reserves", "100")
    warned(result, "locked coordinate pelvis_ty", "default value 0.93")


def test_an_unknown_column_is_named_and_refused_with_strict(folder):
    make.leg_motion(folder, columns=make.LEG_COORDINATES + ("marker_x",))
    result = forces(folder, "--setup", "setup.xml", "--reserves", "100")
    warned(result, "not used: marker_x")
    (folder / "res" / "leg_StaticOptimization_force.sto").unlink()
    (folder / "res" / "leg_StaticOptimization_activation.sto").unlink()
    (folder / "res" / "leg_StaticOptimization_certificate.sto").unlink()
    refuse_unchanged(folder, "--setup", "setup.xml", "--strict", words=("marker_x",))


def test_a_duplicated_column_is_refused(folder):
    make.leg_motion(folder, columns=make.LEG_COORDINATES + ("knee_angle_r",))
    refuse_unchanged(folder, "--setup", "setup.xml", words=("more than one column",
                                                            "knee_angle_r"))


def test_a_time_only_motion_is_refused(folder):
    make.leg_motion(folder, columns=())
    refuse_unchanged(folder, "--setup", "setup.xml", words=("time only",))


def _moments(folder, times):
    coordinates = [c for c in make.LEG_COORDINATES if c not in ("pelvis_tx", "pelvis_ty", "pelvis_tz")]
    labels = [f"{c}_moment" for c in coordinates]
    path = folder / "moments.sto"
    path.write_text("id\nversion=1\ninDegrees=no\nendheader\n" + "\t".join(["time"] + labels)
                    + "\n" + "".join(f"{t}" + "\t1.0" * len(labels) + "\n" for t in times))
    return path


def test_moments_with_no_row_in_the_window_are_refused(folder):
    make.forces_setup(folder, tool={"initial_time": "0.25", "final_time": "0.75"})
    _moments(folder, [0.0, 1.0])
    refuse_unchanged(folder, "--setup", "setup.xml", "--moments", "moments.sto",
                     words=("no row within the frames' times 0.25..0.75 s",))
    _moments(folder, np.linspace(0, 1, 41))
    result = forces(folder, "--setup", "setup.xml", "--moments", "moments.sto", "--reserves",
                    "100")
    assert result.returncode == 0, result.stderr


# -- 5. no NaN written ----------------------------------------------------------------------

def test_a_huge_motion_value_is_refused_not_written_as_nan(folder):
    make.leg_motion(folder, value=lambda row, column: "1e300" if (row, column) == (7, 9)
                    else None)
    refuse_unchanged(folder, "--setup", "setup.xml", words=("knee_angle_r is 1e+300",
                                                            "t = 0.175 s"))


def test_a_non_finite_result_is_never_written():
    from muscleopt.errors import UserError
    from muscleopt.forces.storage import storage_bytes

    values = np.ones((3, 2))
    values[1, 1] = math.nan
    with pytest.raises(UserError, match=r"b is nan at t = 0.100000 s \(frame 2\)"):
        storage_bytes("h\n", np.array([0.0, 0.1, 0.2]), ("a", "b"), values)
    assert storage_bytes("h\n", np.array([0.0]), ("a",), np.ones((1, 1)), 2).endswith(
        b"1.00\n")


# -- 6. setup fields read as OpenSim reads them, or refused ---------------------------------

@pytest.mark.parametrize("analysis, words", [
    ({"on": "false"}, ("<on> is false",)),
    ({"on": "maybe"}, ("<on> 'maybe'",)),
    ({"start_time": "abc"}, ("<start_time> 'abc'",)),
    ({"end_time": "nan"}, ("<end_time> is not a number",)),
    ({"step_interval": "0"}, ("<step_interval> '0'",)),
    ({"step_interval": "1.5"}, ("<step_interval> '1.5'",)),
    ({"in_degrees": "maybe"}, ("<in_degrees> 'maybe'",)),
])
def test_bad_analysis_fields_are_refused_by_name(folder, analysis, words):
    make.forces_setup(folder, analysis=analysis)
    refuse_unchanged(folder, "--setup", "setup.xml", words=words)


def test_step_interval_keeps_the_first_last_and_every_nth_frame(folder):
    """Analysis::proceed(step) = step % interval == 0 for AnalyzeTool's
    storage index; begin and end always record."""
    make.forces_setup(folder, tool={"initial_time": "0.1", "final_time": "0.9"},
                      analysis={"step_interval": "3", "in_degrees": "true"})
    result = forces(folder, "--setup", "setup.xml", "--reserves", "100")
    assert result.returncode == 0 and result.stderr == "", result.stderr
    index = np.arange(4, 37)  # rows 0.1..0.9 s of 41 over 0..1
    kept = index[(index % 3 == 0) | (index == 4) | (index == 36)]
    np.testing.assert_allclose(frames(folder).time, kept / 40, atol=1e-8)


def test_an_analysis_window_opensim_ignores_is_named(folder):
    make.forces_setup(folder, analysis={"start_time": "0.4", "end_time": "0.6"})
    result = forces(folder, "--setup", "setup.xml", "--reserves", "100")
    warned(result, "start_time..end_time 0.4..0.6 s is not used")
    assert frames(folder).time.size == 41  # OpenSim's frames: the tool's window


def test_a_second_static_optimization_is_refused(folder):
    text = (folder / "setup.xml").read_text()
    start = text.index("\t\t\t\t<StaticOptimization")
    end = text.index("</StaticOptimization>") + len("</StaticOptimization>\n")
    (folder / "setup.xml").write_text(text[:end] + text[start:end] + text[end:])
    refuse_unchanged(folder, "--setup", "setup.xml", words=("second <StaticOptimization>",))


def test_the_library_window_checks():
    """coordinate_trajectories's window, without a setup: NaN, inverted and
    outside refused; infinite bounds mean the whole motion; a bound past the
    times clipped with a warning."""
    from muscleopt.errors import UserError
    from muscleopt.io.motion import Motion
    from muscleopt.kinematics.motion import time_window

    time = np.linspace(0.0, 1.0, 11)
    motion = Motion("m", time, ("x",), np.zeros((11, 1)), file="m.mot")
    for start, end, words in ((math.nan, 1.0, "not a finite"), (0.6, 0.4, "inverted"),
                              (1.5, 2.0, "outside"), (-2.0, -1.0, "outside"),
                              (math.inf, math.inf, "not a finite")):
        with pytest.raises(UserError, match=words):
            time_window(motion, start, end)
    assert time_window(motion) == (0.0, 1.0, ())
    start, end, warnings = time_window(motion, -1.0, 0.5)
    assert (start, end) == (0.0, 0.5) and "clipped to 0..0.5 s" in warnings[0]


def test_step_interval_and_the_analysis_window_as_opensim(tmp_path):
    """Oracle: OpenSim 4.6's AnalyzeTool (in its own process) on arm26 with
    step_interval 4 and an analysis start/end narrower than the tool's
    window records the same frames as muscleopt (the filter pads and
    resamples the storage, so the indices are the padded storage's)."""
    from conftest import opensim_or_skip, shared_model
    from gait_static_optimization import run_opensim
    from muscleopt.forces.setup import (read_static_optimization_setup,
                                        static_optimization_inputs)
    from muscleopt.io.motion import read_motion

    opensim_or_skip()
    folder = "opensim-static-optimization/"
    text = shared_model(folder + "arm26_Setup_StaticOptimization.xml").read_text()
    for old, new in (("../opensim-models/arm26.osim",
                      str(shared_model("opensim-models/arm26.osim"))),
                     ("arm26_InverseKinematics.mot",
                      str(shared_model(folder + "arm26_InverseKinematics.mot"))),
                     ("<step_interval> 1 </step_interval>", "<step_interval> 4 </step_interval>"),
                     ("<start_time>       0.00000000 </start_time>", "<start_time>0.4</start_time>"),
                     ("<end_time>       1.00000000 </end_time>", "<end_time>0.6</end_time>"),
                     ("<results_directory> . </results_directory>",
                      "<results_directory>opensim</results_directory>")):
        assert old in text, old
        text = text.replace(old, new)
    setup_file = tmp_path / "arm26_setup.xml"
    setup_file.write_text(text)
    theirs = read_motion(run_opensim(setup_file) / "arm26_StaticOptimization_activation.sto")
    inputs = static_optimization_inputs(read_static_optimization_setup(setup_file))
    ours = inputs.trajectories.time
    assert 10 < ours.size < 61  # every 4th of 0.25..0.75 s's 61 frames, and both ends
    np.testing.assert_allclose(ours, theirs.time, rtol=0, atol=1e-9)
    assert any("start_time..end_time 0.4..0.6 s is not used" in w for w in inputs.warnings)


def test_a_static_optimization_past_the_size_limit(folder, monkeypatch, capsys):
    """frames x unknowns x coordinates bounded (MAX_FORCES_CELLS): in process
    with the limit lowered to just under this run's size (41 frames x (13
    muscles + 8 reserves) x 8 coordinates = 6,888 cells), then at it."""
    from conftest import run_cli
    import muscleopt.io.limits as limits

    monkeypatch.chdir(folder)
    monkeypatch.setattr(limits, "MAX_FORCES_CELLS", 6_887)
    code, _, err = run_cli(capsys, "forces", "--setup", "setup.xml", "--reserves", "100")
    assert code == 2 and "41 frames x 21 muscles and actuators x 8 coordinates = 6,888" in err
    assert "MAX_FORCES_CELLS" in err and list((folder / "res").iterdir()) == []
    monkeypatch.setattr(limits, "MAX_FORCES_CELLS", 6_888)
    code, _, err = run_cli(capsys, "forces", "--setup", "setup.xml", "--reserves", "100")
    assert code == 0, err
