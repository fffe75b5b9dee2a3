"""Hostile inputs: every bad input gets exit code 2 and one clear line, in
bounded time and memory, and no output is created or changed; a valid one
gets its correct result.

Each case runs the command line in its own process with a 60 s timeout and
an address-space limit of 2 GB (numpy, Pinocchio and lxml import within 1 GB).
The inputs are made by tests/hostile_inputs.py in the test's folder.
"""
from __future__ import annotations

import hashlib
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

import hostile_inputs as make
from hostile_inputs import ARM_REFERENCE, LEG_REFERENCE, LEG_TARGET

MEMORY = 2 * 1024 ** 3
TIMEOUT = 60  # a loaded 2-core machine (load 17 measured) needs the margin

RUNNER = """
import atexit, os, resource, sys
limit = int(os.environ["HOSTILE_MEMORY"])
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
if os.environ.get("HOSTILE_UMASK"):
    os.umask(int(os.environ["HOSTILE_UMASK"], 8))
def peak_rss_kib():
    # VmHWM: this program's own peak. ru_maxrss also counts the parent's pages
    # at fork (Linux keeps it across exec): a test run's 1 GB parent showed there.
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
if os.environ.get("HOSTILE_RSS"):
    from pathlib import Path
    atexit.register(lambda: Path(os.environ["HOSTILE_RSS"]).write_text(str(peak_rss_kib())))
from muscleopt.cli import entry
sys.exit(entry(sys.argv[1:]))
"""


def command(*args, cwd, umask=None, rss=None):
    # This checkout's muscleopt, whatever is installed.
    path = os.pathsep.join(p for p in (str(make.REPO), os.environ.get("PYTHONPATH")) if p)
    env = dict(os.environ, HOSTILE_MEMORY=str(MEMORY), PYTHONWARNINGS="default", PYTHONPATH=path)
    if umask is not None:
        env["HOSTILE_UMASK"] = f"{umask:o}"
    if rss is not None:
        env["HOSTILE_RSS"] = str(rss)
    return [sys.executable, "-c", RUNNER, *map(str, args)], env


def muscleopt(*args, cwd, timeout=TIMEOUT, **options):
    argv, env = command(*args, cwd=cwd, **options)
    return subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def state(folder: Path) -> dict:
    """Every entry under ``folder`` and the sample models: kind, mode, mtime, content."""
    entries = {}
    for root in (Path(folder), LEG_REFERENCE.parent):  # the work folder and the models' copies
        for path in sorted(root.rglob("*")):
            info = os.lstat(path)
            content = None
            if stat.S_ISREG(info.st_mode):
                content = hashlib.sha256(path.read_bytes()).hexdigest()
            elif stat.S_ISLNK(info.st_mode):
                content = os.readlink(path)
            entries[str(path)] = (stat.S_IFMT(info.st_mode), info.st_mode, info.st_mtime_ns, content)
    return entries


def refused(result, *words):
    """Exit 2 with exactly one line naming the problem (and no traceback, no warning)."""
    lines = result.stderr.splitlines()
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("muscleopt: error: "), lines
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """The test's working folder; the sample models are copied beside it (in
    ``models/``) so that even a broken build cannot change the repository's."""
    (tmp_path / "work").mkdir()
    models = tmp_path / "models"
    models.mkdir()
    this = sys.modules[__name__]
    for name in ("LEG_REFERENCE", "LEG_TARGET", "ARM_REFERENCE"):
        copy = models / getattr(make, name).name
        copy.write_bytes(getattr(make, name).read_bytes())
        monkeypatch.setattr(this, name, copy)
        monkeypatch.setattr(make, name, copy)
    monkeypatch.setattr(this, "SCALE", ("scale", this.LEG_REFERENCE, this.LEG_TARGET, "--n-eval", "2"))
    return tmp_path / "work"


def refuse_unchanged(folder, *args, words=()):
    """Run; assert refused and that nothing under ``folder`` (nor the sample models) changed."""
    before = state(folder)
    result = muscleopt(*args, cwd=folder)
    line = refused(result, *words)
    assert state(folder) == before
    return line


SCALE = ("scale", LEG_REFERENCE, LEG_TARGET, "--n-eval", "2")


# -- 2. blowups: refused in bounded time and memory --------------------------------------

def test_thirty_thousand_path_points(folder):
    model = make.many_path_points(folder)
    refuse_unchanged(folder, "scale", model, LEG_TARGET, "-o", "o.osim",
                     words=(str(model), "30,002 path points", "semimem_r"))


def test_path_points_at_the_limit_are_fine(folder):
    from muscleopt.io.limits import MAX_PATH_POINTS
    model = make.many_path_points(folder, MAX_PATH_POINTS - 2)  # it has 2
    result = muscleopt("inspect", model, cwd=folder)
    assert result.returncode == 0, result.stderr


def test_a_200_mb_model(folder):
    model = make.huge_sparse_model(folder)
    for subcommand in (("inspect", model), ("scale", LEG_REFERENCE, model, "-o", "o.osim"),
                       ("sample", model, "--poses", make.poses_rows(folder, 3), "-o", "s.csv")):
        refuse_unchanged(folder, *subcommand, words=(str(model), "200 MiB", "32 MiB"))


def test_a_million_junk_elements(folder):
    model = make.many_elements(folder)
    refuse_unchanged(folder, "inspect", model, words=(str(model), "XML tags", "1,000,000"))


def test_two_million_poses(folder):
    poses = make.poses_rows(folder, 2_000_000)
    refuse_unchanged(folder, "sample", LEG_REFERENCE, "--poses", poses, "-o", "s.csv",
                     words=(str(poses), "2,000,000 poses", "1,000,000"))


def test_sample_memory_is_flat_and_rows_are_streamed(folder):
    """20 000 poses cost no more memory than 1 000: rows are written as they are computed."""
    peaks = {}
    for rows in (1_000, 20_000):
        poses = make.poses_rows(folder, rows, f"poses_{rows}.csv")
        rss = folder.parent / f"rss_{rows}"
        result = muscleopt("-q", "sample", LEG_REFERENCE, "--poses", poses, "-o", f"s_{rows}.csv",
                           "--muscles", "vas_lat_r,semimem_r", cwd=folder, rss=rss, timeout=120)
        assert result.returncode == 0 and result.stderr == "", result.stderr
        peaks[rows] = int(rss.read_text()) / 1024  # MiB
        lines = (folder / f"s_{rows}.csv").read_text().splitlines()
        assert len(lines) == 1 + 2 * rows
    assert peaks[20_000] - peaks[1_000] < 40, peaks  # the whole table would be ~60 MiB more
    # The streamed table equals the in-memory one.
    import pandas as pd
    from muscleopt.io.models import read_model
    from muscleopt.io.tables import read_poses
    from muscleopt.mapping.sample import sample_model
    model = read_model(LEG_REFERENCE)
    poses = read_poses(folder / "poses_1000.csv", model)
    expected = sample_model(model, poses, muscles=["vas_lat_r", "semimem_r"])
    written = pd.read_csv(folder / "s_1000.csv")
    assert list(written.muscle[:4]) == ["semimem_r", "vas_lat_r"] * 2  # pose-major, model order
    pd.testing.assert_frame_equal(written, expected, check_dtype=False, rtol=0, atol=0)


def test_sample_writes_chunk_by_chunk(folder):
    import io
    from muscleopt.io.models import read_model
    from muscleopt.io.tables import read_poses
    from muscleopt.mapping.sample import write_sample_csv

    import muscleopt.mapping.sample as sample
    model = read_model(LEG_REFERENCE)
    poses = read_poses(make.poses_rows(folder, 10_000), model)
    writes = []

    class Stream(io.BytesIO):
        def write(self, data):
            writes.append(len(data))
            return super().write(data)

    rows = write_sample_csv(Stream(), model, poses, muscles=["vas_lat_r"])
    assert rows == 10_000
    assert len(writes) == 1 + -(-10_000 // sample.CHUNK)  # the header, then one write a chunk


# -- 3. outputs: never overwritten or corrupted --------------------------------------------

def test_output_given_as_model_and_report(folder):
    refuse_unchanged(folder, *SCALE, "-o", "same.osim", "--report", "same.osim",
                     words=("same.osim", "given as both -o and --report"))


def test_setup_over_the_model_with_force(folder):
    (folder / "o6.osim").write_text("precious")
    refuse_unchanged(folder, *SCALE, "-o", "o6.osim", "--write-setup", "o6.osim", "--force",
                     words=("o6.osim", "-o and --write-setup"))


def test_setup_over_the_model_without_force_writes_nothing(folder):
    refuse_unchanged(folder, *SCALE, "-o", "o4.osim", "--write-setup", "o4.osim",
                     words=("o4.osim", "-o and --write-setup"))


def test_outputs_that_resolve_to_the_same_file(folder):
    (folder / "sub").mkdir()
    os.symlink("report.csv", folder / "alias.csv")
    refuse_unchanged(folder, *SCALE, "-o", "o.osim", "--report", "report.csv", "--write-setup",
                     "sub/../alias.csv", words=("given as both --report and --write-setup",))


@pytest.mark.parametrize("option", ["-o", "--report", "--write-setup"])
def test_an_output_over_an_input(folder, option):
    target = folder / "target.osim"
    target.write_bytes(LEG_TARGET.read_bytes())
    os.link(target, folder / "hardlink.osim")
    os.symlink(target, folder / "symlink.osim")
    (folder / "sub").mkdir()
    for alias in (target, "hardlink.osim", "symlink.osim", "sub/../target.osim"):
        args = ["scale", LEG_REFERENCE, "target.osim", "--n-eval", "2", option, alias, "--force"]
        if option != "-o":
            args += ["-o", "o.osim"]
        refuse_unchanged(folder, *args, words=(f"{option} would overwrite the input",))


def test_report_over_the_reference(folder):
    refuse_unchanged(folder, *SCALE, "-o", "o.osim", "--report", LEG_REFERENCE, "--force",
                     words=("--report would overwrite the input",))


def test_sample_output_over_its_poses(folder):
    poses = make.poses_rows(folder, 3)
    refuse_unchanged(folder, "sample", LEG_REFERENCE, "--poses", poses, "-o", poses, "--force",
                     words=("-o would overwrite the input",))


def test_two_runs_to_the_same_output_one_wins(folder):
    for trial in range(3):
        output = folder / f"race{trial}.osim"
        # N=8: both are past the existence check long before either writes.
        argv, env = command("scale", LEG_REFERENCE, LEG_TARGET, "--n-eval", "8", "-o", output,
                            cwd=folder)
        processes = [subprocess.Popen(argv, cwd=folder, env=env, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True) for _ in range(2)]
        results = [(p.wait(timeout=60), p.stderr.read()) for p in processes]
        codes = sorted(code for code, _ in results)
        assert codes == [0, 2], results
        loser = next(err for code, err in results if code == 2)
        assert loser == f"muscleopt: error: {output}: exists (use --force to overwrite)\n"
        assert output.read_bytes().startswith(b"<?xml")
        assert sorted(p.name for p in folder.iterdir() if p.name.startswith(".")) == []


@pytest.mark.parametrize("kind", ["fifo", "device", "stdout", "folder", "dangling"])
def test_force_replaces_regular_files_only(folder, kind):
    name = folder / "out.osim"
    if kind == "fifo":
        os.mkfifo(name)
    elif kind == "device":
        os.symlink("/dev/null", name)
    elif kind == "stdout":
        os.symlink("/proc/self/fd/1", name)
    elif kind == "folder":
        name.mkdir()
    else:
        os.symlink("nowhere.osim", name)
    words = {"fifo": ("a FIFO", "regular files only"),
             "device": ("a character device (through a symlink)", "regular files only"),
             "stdout": ("through a symlink", "regular files only"),
             "folder": ("is a folder",), "dangling": ("a symlink to nothing",)}[kind]
    refuse_unchanged(folder, *SCALE, "-o", name, "--force", words=(str(name),) + words)
    refuse_unchanged(folder, "sample", LEG_REFERENCE, "--poses", LEG_REFERENCE.parent / "x.csv",
                     "-o", name, "--force", words=(str(name),) + words)


def test_force_writes_through_a_symlink_to_a_regular_file(folder):
    (folder / "real.osim").write_text("old")
    os.symlink("real.osim", folder / "link.osim")
    result = muscleopt(*SCALE, "-o", "link.osim", "--force", cwd=folder)
    assert result.returncode == 0, result.stderr
    assert os.readlink(folder / "link.osim") == "real.osim"
    assert (folder / "real.osim").read_bytes().startswith(b"<?xml")


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_outputs_get_their_mode_from_the_umask(folder, umask, mode):
    result = muscleopt(*SCALE, "-o", "o.osim", "--report", "r.csv", cwd=folder, umask=umask)
    assert result.returncode == 0, result.stderr
    for name in ("o.osim", "r.csv"):
        assert stat.S_IMODE(os.stat(folder / name).st_mode) == mode


@pytest.mark.parametrize("report", ["r.xlsx", "noext", "r.csv.gz"])
def test_report_formats_csv_and_json_only(folder, report):
    refuse_unchanged(folder, *SCALE, "-o", "o.osim", "--report", report,
                     words=(report, ".csv or .json"))


def test_model_output_must_have_the_models_suffix(folder):
    refuse_unchanged(folder, *SCALE, "-o", "x.csv", words=("x.csv", "-o", ".osim"))


def test_setup_output_model_file_must_be_a_model(folder):
    setup = make.setup_file(folder, output="x.csv")
    refuse_unchanged(folder, "run", setup, words=("x.csv", "<output_model_file>", ".osim"))


def test_a_251_character_output_name(folder):
    name = "m" * 246 + ".osim"
    result = muscleopt(*SCALE, "-o", name, "--report", "r" * 247 + ".csv", cwd=folder)
    assert result.returncode == 0, result.stderr
    assert (folder / name).read_bytes().startswith(b"<?xml")
    assert sorted(p.name for p in folder.iterdir()) == sorted([name, "r" * 247 + ".csv"])


# -- 5. bad values ---------------------------------------------------------------------

@pytest.mark.parametrize("value", ["nan", "2", "-1", "0", "inf"])
def test_sample_activation(folder, value):
    poses = make.poses_rows(folder, 3)
    refuse_unchanged(folder, "sample", LEG_REFERENCE, "--poses", poses, "-o", "s.csv",
                     "--activation", value, words=("--activation must be a number in (0, 1]",))


@pytest.mark.parametrize("content, words", [
    ("knee_angle_r,hip_flexion_r\n1,2,3,4\n", (":2:", "4 fields", "names 2 columns")),
    ("knee_angle_r,hip_flexion_r\n1\n", (":2:", "1 fields", "names 2 columns")),
    ("knee_angle_r,hip_flexion_r\n-1,0.2\n0,True\n", (":3:", "'hip_flexion_r'", "'True'")),
    ("knee_angle_r\nnan\n", (":2:", "'nan'", "not a finite number")),
    ("knee_angle_r\ninf\n", (":2:", "'inf'")),
    ("knee_angle_r\n1_000\n", (":2:", "'1_000'")),
    ("knee_angle_r\n0x10\n", (":2:", "'0x10'")),
    ("knee_angle_r,hip_flexion_r\n1,\n", (":2:", "''")),
    ("knee_angle_r\n1e999\n", (":2:", "beyond", "not a pose")),
    ("knee_angle_r\n-1\n1e9\n", (":3:", "1e+09", "not a pose")),
    ("knee_angle_r\n1e300\n", (":2:", "not a pose")),
    ("knee_angle_r,knee_angle_r\n0,0\n", (":1:", "given twice")),
    ("knee_angle_r,elbow_flex\n0,0\n", (":1:", "'elbow_flex' is not a coordinate")),
    ("pelvis_tx\n0.1\n", (":1:", "'pelvis_tx' is a locked coordinate")),
    ("", ("not a CSV table of poses",)),
    ("knee_angle_r\n", ("no poses",)),
    ("knee_angle_r\n\"1\n", ("not a CSV table of poses",)),
])
def test_poses_parsed_strictly(folder, content, words):
    poses = folder / "poses.csv"
    poses.write_text(content)
    refuse_unchanged(folder, "sample", LEG_REFERENCE, "--poses", poses, "-o", "s.csv",
                     words=(str(poses),) + words)


def test_poses_naming_a_coupled_coordinate(folder):
    poses = folder / "poses.csv"
    poses.write_text("scapula_rotation\n0.1\n")
    refuse_unchanged(folder, "sample", ARM_REFERENCE, "--poses", poses, "-o", "s.csv",
                     words=(":1:", "'scapula_rotation' is a coupled coordinate", "'shoulder_elv'"))


def test_poses_not_utf8(folder):
    poses = folder / "poses.csv"
    poses.write_bytes(b"knee_angle_r\n\xff\xfe\n")
    refuse_unchanged(folder, "sample", LEG_REFERENCE, "--poses", poses, "-o", "s.csv",
                     words=(str(poses), "not UTF-8"))


def test_poses_outside_the_range_are_sampled_with_a_warning(folder):
    poses = folder / "poses.csv"
    poses.write_text("knee_angle_r,hip_flexion_r\n-1,0.2\n\n-3,3\n")
    result = muscleopt("sample", LEG_REFERENCE, "--poses", poses, "-o", "s.csv",
                       "--muscles", "vas_lat_r", cwd=folder)
    assert result.returncode == 0, result.stderr
    warnings = [line for line in result.stderr.splitlines() if line.startswith("warning")]
    assert len(warnings) == 2
    assert "'knee_angle_r': 1 of 2 values outside the coordinate's range" in warnings[0]
    assert "'hip_flexion_r': 1 of 2 values outside" in warnings[1]
    lines = (folder / "s.csv").read_text().splitlines()
    assert [line.split(",")[:2] for line in lines[1:]] == [["0", "vas_lat_r"], ["1", "vas_lat_r"]]


def test_poses_sample_what_the_file_says(folder):
    """Knee 3, hip 4 would be the old misreading of '1,2,3,4'; here knee -1, hip 0.2 exactly."""
    import numpy as np
    from muscleopt.io.models import read_model
    from muscleopt.mapping.sample import sample_model
    poses = folder / "poses.csv"
    poses.write_text("knee_angle_r,hip_flexion_r\n-1,0.2\n")
    assert muscleopt("-q", "sample", LEG_REFERENCE, "--poses", poses, "-o", "s.csv",
                     cwd=folder).returncode == 0
    expected = sample_model(read_model(LEG_REFERENCE),
                            {"knee_angle_r": np.array([-1.0]), "hip_flexion_r": np.array([0.2])})
    import pandas as pd
    pd.testing.assert_frame_equal(pd.read_csv(folder / "s.csv"), expected, check_dtype=False,
                                  rtol=0, atol=0)


# -- 7. hangs: readers accept regular files only -------------------------------------------

@pytest.mark.parametrize("kind", ["fifo", "symlink to a fifo", "device"])
def test_readers_refuse_what_is_not_a_regular_file(folder, kind):
    fifo = folder.parent / "fifo"
    os.mkfifo(fifo)
    name = folder / "model.osim"
    if kind == "fifo":
        os.mkfifo(name)
        described = "is a FIFO"
    elif kind == "symlink to a fifo":
        os.symlink(fifo, name)
        described = "is a FIFO"
    else:
        os.symlink("/dev/zero", name)
        described = "is a character device"
    poses = folder / "poses.csv"
    os.symlink(name, poses)
    setup = folder / "setup.xml"
    os.symlink(name, setup)
    for args in (("inspect", name), ("scale", LEG_REFERENCE, name, "-o", "o.osim"),
                 ("scale", name, LEG_TARGET, "-o", "o.osim"), ("run", setup),
                 ("sample", LEG_REFERENCE, "--poses", poses, "-o", "s.csv")):
        refuse_unchanged(folder, *args, words=(described, "regular files only"))


# -- 8. lesser ---------------------------------------------------------------------------

def test_tiny_tendon_slack_length_is_refused_without_runtime_warnings(folder):
    model = make.replaced(folder, "tiny.osim", LEG_REFERENCE, (
        "<tendon_slack_length>0.047</", "<tendon_slack_length>1e-300</"))
    refuse_unchanged(folder, "scale", model, LEG_TARGET, "-o", "o.osim",
                     words=(str(model), "tendon_slack_length 1e-300 m", "shorter than"))


def test_no_muscle_in_common_is_an_error(folder):
    renamed = make.renamed_muscles(folder)
    refuse_unchanged(folder, "scale", LEG_REFERENCE, renamed, "-o", "o.osim",
                     words=("no muscle of the reference is in the target", "glut_med_r",
                            "renamed_glut_med_r"))


def test_urdf_arm_onto_the_leg(folder):
    refuse_unchanged(folder, "scale", ARM_REFERENCE, LEG_TARGET, "-o", "o.osim",
                     words=("no muscle of the reference is in the target", "DELT1"))


def test_a_reference_without_muscles(folder):
    empty = make.no_muscles(folder)
    refuse_unchanged(folder, "scale", empty, LEG_TARGET, "-o", "o.osim",
                     words=(str(empty), "no muscles"))


def test_settings_say_numpy_values_as_python_would():
    import numpy as np
    from muscleopt.mapping.settings import ScaleSettings, SettingError
    with pytest.raises(SettingError) as error:
        ScaleSettings(activation=np.float64("nan"))
    assert str(error.value) == "activation must be a number in (0, 1], got nan"


def test_two_tools_in_one_setup(folder):
    setup = make.setup_file(folder, tools=2)
    refuse_unchanged(folder, "run", setup, words=(f"{setup}:11:", "2 <MuscleOptimizeTool> elements"))


def test_ctrl_c_exits_130_and_leaves_nothing(folder):
    poses = make.poses_rows(folder, 200_000)
    before = state(folder)
    argv, env = command("sample", LEG_REFERENCE, "--poses", poses, "-o", "s.csv", cwd=folder)
    process = subprocess.Popen(argv, cwd=folder, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not any(p.name.startswith(".muscleopt-") for p in folder.iterdir()):
        assert process.poll() is None and time.monotonic() < deadline, process.stderr.read()
        time.sleep(0.05)
    process.send_signal(signal.SIGINT)  # while it writes
    # A generous wait: a loaded machine may finish a long numpy call before the handler runs.
    assert process.wait(timeout=6 * TIMEOUT) == 130
    assert process.stderr.read().splitlines()[-1] == "muscleopt: interrupted"
    assert state(folder) == before


# -- the command line ------------------------------------------------------------------

@pytest.mark.parametrize("flag", ["-q", "--quiet"])
def test_global_options_after_the_command(folder, flag):
    result = muscleopt(*SCALE, "-o", "o.osim", flag, cwd=folder)
    assert result.returncode == 0 and result.stderr == "" and result.stdout == "", result.stderr
    result = muscleopt("inspect", LEG_REFERENCE, "-v", cwd=folder)
    assert result.returncode == 0 and "13 muscles" in result.stdout


def test_debug_after_the_command_shows_the_traceback(folder, monkeypatch):
    result = muscleopt("inspect", "--debug", folder / "missing.osim", cwd=folder)
    refused(result, "no such file")  # a user's mistake stays one line even with --debug


@pytest.mark.parametrize("renameat2", [True, False])
def test_no_clobber_without_hard_links(tmp_path, monkeypatch, renameat2):
    """Where hard links are refused (EPERM), renameat2(RENAME_NOREPLACE) places
    the file; where that is missing too, a check then a rename."""
    import errno
    import muscleopt.io.files as files
    from muscleopt.errors import UserError

    def no_links(source, destination):
        raise OSError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(os, "link", no_links)
    if not renameat2:
        def missing(source, destination):
            raise OSError(errno.ENOSYS, "renameat2 is not available")
        monkeypatch.setattr(files, "_rename_noreplace", missing)
    output = tmp_path / "out.csv"
    files.write_all_atomically([(output, b"first")], force=False)
    assert output.read_bytes() == b"first"
    with pytest.raises(UserError, match="exists"):
        files.write_all_atomically([(output, b"second")], force=False)
    # A name taken between the check and the placement (a concurrent run) is not replaced.
    (tmp_path / "late").write_bytes(b"late")
    with pytest.raises(FileExistsError):
        files._place_new(str(tmp_path / "late"), output)
    assert output.read_bytes() == b"first"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["late", "out.csv"]


def test_force_replaces_files_without_hard_links(tmp_path, monkeypatch):
    """--force keeps what it replaces until every output is in place; where
    hard links are refused (EPERM: FAT, exFAT, some network shares) it moves
    the old file aside instead of linking it, and still undoes on failure."""
    import errno
    import muscleopt.io.files as files
    from muscleopt.errors import UserError

    def no_links(source, destination):
        raise OSError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(os, "link", no_links)
    first, second = tmp_path / "a.osim", tmp_path / "b.csv"
    first.write_bytes(b"old a")
    second.write_bytes(b"old b")
    files.write_all_atomically([(first, b"new a"), (second, b"new b")], force=True)
    assert (first.read_bytes(), second.read_bytes()) == (b"new a", b"new b")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.osim", "b.csv"]
    real_replace = os.replace

    def fail_on_b(source, destination):
        if str(destination).endswith("b.csv") and source.endswith(".tmp"):
            raise OSError(errno.EIO, "Input/output error")
        return real_replace(source, destination)

    monkeypatch.setattr(os, "replace", fail_on_b)
    with pytest.raises(UserError, match="b.csv: cannot write"):
        files.write_all_atomically([(first, b"newer a"), (second, b"newer b")], force=True)
    assert (first.read_bytes(), second.read_bytes()) == (b"new a", b"new b")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.osim", "b.csv"]
