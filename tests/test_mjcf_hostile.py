"""Hostile MJCF files (issue 26): includes that would block MuJoCo, NaN muscle
attributes, DTDs, and MuJoCo's own warnings (one note, no MUJOCO_LOG.TXT).
Each case runs the command line in its own process (tests/test_hostile.py's
harness: memory-limited, one line on stderr, nothing written)."""
from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from test_hostile import muscleopt, refused, state
from test_mjcf import ARM

pytest.importorskip("mujoco")

ACTUATORS = re.search(r"  <actuator>.*</actuator>\n", ARM, re.DOTALL).group(0)
TIMEOUT = 60


def arm_with_include(folder: Path, included: str = "parts/muscles.xml") -> Path:
    top = folder / "arm.xml"
    top.write_text(ARM.replace(ACTUATORS, f'  <include file="{included}"/>\n'))
    return top


def refuse(folder: Path, *args, words=()):
    before = state(folder)
    result = muscleopt(*args, cwd=folder, timeout=TIMEOUT)
    line = refused(result, *words)
    assert state(folder) == before
    return line


def commands(model: Path, folder: Path):
    """inspect, scale (as reference and as target) and batch, each reading ``model``."""
    good = folder / "good.xml"
    good.write_text(ARM)
    return [("inspect", model),
            ("scale", good, model, "-o", folder / "o.xml", "--n-eval", "2"),
            ("scale", model, good, "-o", folder / "o.xml", "--n-eval", "2"),
            ("batch", model, good, "--out-dir", folder / "out", "--no-cache", "--n-eval", "2")]


@pytest.mark.parametrize("kind", ["fifo", "link to a fifo", "device"])
def test_an_include_that_is_not_a_regular_file(tmp_path, kind):
    (tmp_path / "parts").mkdir()
    included = tmp_path / "parts" / "muscles.xml"
    if kind == "fifo":
        os.mkfifo(included)
        said = "is a FIFO"
    elif kind == "link to a fifo":
        os.mkfifo(tmp_path / "fifo")
        os.symlink(tmp_path / "fifo", included)
        said = "is a FIFO"
    else:
        os.symlink("/dev/zero", included)
        said = "is a character device"
    top = arm_with_include(tmp_path)
    for args in commands(top, tmp_path):
        refuse(tmp_path, *args, words=(str(included), said,
                                                        "regular files only"))


def test_an_include_of_an_include_that_is_a_fifo(tmp_path):
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "muscles.xml").write_text(
        '<mujoco><include file="parts/more.xml"/></mujoco>\n')
    os.mkfifo(tmp_path / "parts" / "more.xml")
    top = arm_with_include(tmp_path)
    refuse(tmp_path, "inspect", top, words=("more.xml", "is a FIFO"))


@pytest.mark.parametrize("old, new, said", [
    ('range="0.5 1.5"', 'range="nan 1.5"', "range='nan 1.5'"),
    ("force='300'", "force='NaN'", "force='NaN'"),
    ('lengthrange="-1 1"', 'lengthrange="-1 1" fpmax="nan"', "fpmax='nan'"),
    ('lengthrange="0.28 0.42"', 'lengthrange="0.28 inf"', "lengthrange='0.28 inf'"),
    ('<muscle range="0.7 1.1" lmin="0.4"/>', '<muscle range="0.7 1.1" lmin="-nan"/>',
     "lmin='-nan'"),  # in a default class
])
def test_non_finite_muscle_attributes_are_refused(tmp_path, old, new, said):
    assert old in ARM
    model = tmp_path / "arm.xml"
    model.write_text(ARM.replace(old, new, 1))
    line_number = ARM.replace(old, new, 1)[:ARM.replace(old, new, 1).index(new)].count("\n") + 1
    for args in commands(model, tmp_path)[:2]:  # read as every model is: inspect and a target
        refuse(tmp_path, *args, words=(f"{model}:{line_number}:", said, "not a finite number"))


def test_a_muscle_named_nan_is_fine(tmp_path):
    model = tmp_path / "arm.xml"
    model.write_text(ARM.replace('name="flexor"', 'name="nan"'))
    result = muscleopt("inspect", model, cwd=tmp_path, timeout=TIMEOUT)
    assert result.returncode == 0 and " nan " in result.stdout, result.stderr


@pytest.mark.parametrize("declaration", [
    '<!DOCTYPE mujoco [<!ENTITY big "0.1">]>\n',
    '<!DOCTYPE mujoco SYSTEM "http://example.com/mujoco.dtd">\n',
])
def test_a_dtd_is_refused(tmp_path, declaration):
    model = tmp_path / "arm.xml"
    model.write_text(declaration + ARM)
    for args in commands(model, tmp_path)[:2]:
        refuse(tmp_path, *args, words=(f"{model}:1:", "DTD"))


def test_a_dtd_in_an_included_file_is_refused(tmp_path):
    (tmp_path / "parts").mkdir()
    included = tmp_path / "parts" / "muscles.xml"
    included.write_text(f'<!-- muscles -->\n<!DOCTYPE mujoco>\n<mujoco>\n{ACTUATORS}</mujoco>\n')
    top = arm_with_include(tmp_path)
    refuse(tmp_path, "inspect", top, words=(f"{included}:2:", "DTD"))


def test_a_dtd_inside_a_comment_is_only_a_comment(tmp_path):
    model = tmp_path / "arm.xml"
    model.write_text(ARM.replace("<!-- a test model -->", "<!-- no <!DOCTYPE x> here -->"))
    result = muscleopt("inspect", model, cwd=tmp_path, timeout=TIMEOUT)
    assert result.returncode == 0, result.stderr


def test_mujocos_warnings_are_one_note_and_no_log_file(tmp_path):
    """MuJoCo warns about a NaN outside the muscles (a colour): the warning is a
    note of the model, stderr stays empty and no MUJOCO_LOG.TXT is written."""
    model = tmp_path / "arm.xml"
    model.write_text(ARM.replace('<geom type="sphere" size="0.03"',
                                 '<geom type="sphere" rgba="nan 0 0 1" size="0.03"'))
    result = muscleopt("inspect", model, cwd=tmp_path, timeout=TIMEOUT)
    assert result.returncode == 0 and result.stderr == "", result.stderr
    assert result.stdout.count("MuJoCo warned: XML contains a 'NaN'") == 1, result.stdout
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    result = muscleopt("scale", model, model, "-o", tmp_path / "o.xml", "--n-eval", "2",
                       cwd=tmp_path, timeout=TIMEOUT)
    assert result.returncode == 0, result.stderr
    assert "MuJoCo warned" not in result.stderr and "NaN" not in result.stderr
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_the_warning_handler_is_restored():
    import mujoco

    from muscleopt.io.formats.mjcf import mujoco_warnings

    seen = []
    mujoco.set_mju_user_warning(seen.append)
    try:
        notes = []
        with mujoco_warnings(mujoco, notes):
            mujoco.MjSpec.from_string(ARM.replace('size="0.03" mass="0.3"',
                                                  'size="0.03" rgba="nan 0 0 1" mass="0.3"'))
        assert notes == ["MuJoCo warned: XML contains a 'NaN'. Please check it carefully."]
        mujoco.MjSpec.from_string(ARM.replace('size="0.03" mass="0.3"',
                                              'size="0.03" rgba="nan 0 0 1" mass="0.3"'))
        assert len(seen) == 1
    finally:
        mujoco.set_mju_user_warning(None)
