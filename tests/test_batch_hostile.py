"""Hostile cohorts (issue 26): manifests that would block or exhaust memory,
huge manifests, NUL bytes, options batch must check as scale does, and a
reference without muscles. Each case runs the command line in its own
process (tests/test_hostile.py's harness): exit 2, one line, nothing written."""
from __future__ import annotations

import os

import pytest

import hostile_inputs as make
from muscleopt.io import files as files_module
from muscleopt.io.limits import MAX_MANIFEST_ROWS
from test_hostile import muscleopt, refused, state

TIMEOUT = 60


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "work").mkdir()
    return tmp_path / "work"


def refuse(folder, *args, words=()):
    before = state(folder)
    result = muscleopt(*args, cwd=folder, timeout=TIMEOUT)
    line = refused(result, *words)
    assert state(folder) == before
    return line


def batch(manifest, folder, *more):
    return ("batch", make.LEG_REFERENCE, "--manifest", manifest, "--out-dir", folder / "out",
            "--no-cache", "--n-eval", "2", *more)


@pytest.mark.parametrize("kind", ["fifo", "link to a fifo", "/dev/zero"])
def test_a_manifest_that_is_not_a_regular_file(folder, kind):
    manifest = folder / "cohort.csv"
    if kind == "fifo":
        os.mkfifo(manifest)
        said = "is a FIFO"
    elif kind == "link to a fifo":
        os.mkfifo(folder.parent / "fifo")
        os.symlink(folder.parent / "fifo", manifest)
        said = "is a FIFO"
    else:
        os.symlink("/dev/zero", manifest)
        said = "is a character device"
    refuse(folder, *batch(manifest, folder), words=(str(manifest), said, "regular files only"))


@pytest.mark.parametrize("row", ["{target}\0x.osim,a", "{target},a\0b", "{target},a,,1.7\0"])
def test_a_nul_byte_in_a_manifest(folder, row):
    manifest = folder / "cohort.csv"
    manifest.write_text("target,id,muscles_file,height\n" + row.format(target=make.LEG_TARGET)
                        + "\n")
    refuse(folder, *batch(manifest, folder), words=(f"{manifest}:2:", "NUL byte"))


def test_a_manifest_over_the_row_limit(folder):
    manifest = folder / "cohort.csv"
    rows = "".join(f"{make.LEG_TARGET},s{i}\n" for i in range(MAX_MANIFEST_ROWS + 1))
    manifest.write_text("target,id\n" + rows)
    refuse(folder, *batch(manifest, folder),
           words=(str(manifest), f"more than {MAX_MANIFEST_ROWS:,} manifest rows"))


def test_a_manifest_over_the_size_limit(folder):
    manifest = folder / "cohort.csv"
    manifest.write_text(f"target\n{make.LEG_TARGET}\n")
    os.truncate(manifest, 64 * 1024 * 1024)  # sparse: no disk used
    refuse(folder, *batch(manifest, folder), words=(str(manifest), "64 MiB", "larger than"))


def test_output_checks_are_linear(tmp_path, monkeypatch):
    """Every output against every input once, not pairwise: at 10,000 rows
    the pairwise checks took minutes."""
    calls = []
    real = files_module._resolved
    monkeypatch.setattr(files_module, "_resolved", lambda path: calls.append(path) or real(path))
    count = 300
    inputs = [tmp_path / f"in{i}.osim" for i in range(count)]
    for path in inputs:
        path.write_text("x")
    outputs = [("--out-dir", tmp_path / f"out{i}.osim") for i in range(count)]
    files_module.check_outputs(outputs, inputs)
    assert len(calls) <= 3 * count + 2
    # ... and still find an output that is an input, through a link or a hard link.
    os.symlink(inputs[-1], tmp_path / "link.osim")
    os.link(inputs[-2], tmp_path / "hard.osim")
    for name in ("link.osim", "hard.osim"):
        with pytest.raises(files_module.UserError, match="would overwrite the input"):
            files_module.check_outputs(outputs + [("--out-dir", tmp_path / name)], inputs,
                                       force=True)
    with pytest.raises(files_module.UserError, match="given as both --out-dir and -o"):
        files_module.check_outputs(outputs + [("-o", tmp_path / "x" / ".." / "out7.osim")],
                                   inputs)


@pytest.mark.parametrize("value", ["nan", "-1", "0", "inf"])
def test_specific_tension_is_checked_as_scale_checks_it(folder, value):
    scale = muscleopt("scale", make.LEG_REFERENCE, make.LEG_TARGET, "-o", folder / "o.osim",
                      "--specific-tension", value, cwd=folder, timeout=TIMEOUT)
    expected = refused(scale, "--specific-tension", "positive, finite")
    line = refuse(folder, "batch", make.LEG_REFERENCE, make.LEG_TARGET, "--out-dir",
                  folder / "out", "--specific-tension", value)
    assert line == expected


def test_a_batch_reference_without_muscles(folder):
    empty = make.no_muscles(folder)
    refuse(folder, "batch", empty, make.LEG_TARGET, "--out-dir", folder / "out", "--no-cache",
           words=(str(empty), "the reference has no muscles"))


def test_a_dangling_symlink_as_out_dir(folder):
    os.symlink(folder / "nowhere", folder / "out")
    refuse(folder, "batch", make.LEG_REFERENCE, make.LEG_TARGET, "--out-dir", folder / "out",
           "--no-cache", "--n-eval", "2", words=(str(folder / "out"), "symlink to nothing"))


# -- assess ------------------------------------------------------------------------------

def test_a_dangling_symlink_as_plots(folder):
    os.symlink(folder / "nowhere", folder / "figs")
    refuse(folder, "assess", make.LEG_REFERENCE, make.LEG_TARGET, "--n-error", "2", "--plots",
           folder / "figs", words=(str(folder / "figs"), "symlink to nothing"))


def test_a_300_character_muscle_name_in_assess_plots(folder):
    """The figure's file name is too long for the file system: one line, and
    neither figs/ nor the report is left behind."""
    long = "soleus_" + "r" * 293
    pair = ('Muscle name="soleus_r"', f'Muscle name="{long}"')
    reference = make.replaced(folder, "reference.osim", make.LEG_REFERENCE, pair)
    target = make.replaced(folder, "target.osim", make.LEG_TARGET, pair)
    refuse(folder, "assess", reference, target, "--n-error", "2", "--plots", folder / "figs",
           "--report", folder / "r.csv", words=("File name too long",))


def test_assess_convergence_has_a_limit(folder):
    from muscleopt.io.limits import MAX_CONVERGENCE_STEPS

    refuse(folder, "assess", make.LEG_REFERENCE, make.LEG_TARGET, "--convergence", "3:1000000",
           words=("--convergence 3:1000000", "999,998 scalings",
                  f"more than the {MAX_CONVERGENCE_STEPS}", "MAX_CONVERGENCE_STEPS"))
    refuse(folder, "assess", make.LEG_REFERENCE, make.LEG_TARGET, "--convergence",
           f"2:{MAX_CONVERGENCE_STEPS + 2}", words=(f"{MAX_CONVERGENCE_STEPS + 1} scalings",))


def test_assess_convergence_at_the_limit_is_accepted():
    from muscleopt.assess.convergence import parse_range
    from muscleopt.io.limits import MAX_CONVERGENCE_STEPS

    assert len(parse_range(f"2:{MAX_CONVERGENCE_STEPS + 1}")) == MAX_CONVERGENCE_STEPS
    assert parse_range("3:1000000:40000") == tuple(range(3, 1000001, 40000))
