"""User mistakes end in one line on stderr naming the file (and the element and
its line where known) and exit code 2, never a traceback; internal errors exit
1 with a short message; outputs are written atomically; XML with a DTD is
refused."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import SAMPLE_MODELS
from muscleopt.cli import entry
from muscleopt.errors import ModelError, UnsupportedError, UserError
from muscleopt.io import read_osim

REFERENCE = SAMPLE_MODELS / "leg_reference.osim"
TEXT = REFERENCE.read_text()


def run(capsys, *args):
    code = entry([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def one_line_error(capsys, *args, code=2) -> str:
    """Run the CLI, check exit code and a single-line message, return the message."""
    got, _, err = run(capsys, *args)
    assert got == code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def variant(tmp_path, *replacements, name="model.osim") -> tuple[Path, int]:
    """The sample reference with (old, new) text replacements (each old once);
    returns the path and the line where the first replacement starts."""
    text = TEXT
    line = None
    for old, new in replacements:
        assert text.count(old) >= 1, old
        if line is None:
            line = text[:text.index(old)].count("\n") + 1
        text = text.replace(old, new, 1)
    path = tmp_path / name
    path.write_text(text)
    return path, line


def located(message: str, path: Path, line: int | None, element: str | None = None) -> None:
    prefix = f"muscleopt: error: {path}" + (f":{line}" if line is not None else "") + ": "
    assert message.startswith(prefix), (message, prefix)
    if element is not None:
        assert message[len(prefix):].startswith(element), message


# -- files that are not models --------------------------------------------------------------

def test_missing_file(capsys, tmp_path):
    message = one_line_error(capsys, "inspect", tmp_path / "missing.osim")
    assert message == f"muscleopt: error: {tmp_path / 'missing.osim'}: no such file"


def test_folder_instead_of_file(capsys, tmp_path):
    folder = tmp_path / "model.osim"
    folder.mkdir()
    assert "is a folder" in one_line_error(capsys, "inspect", folder)


def test_unreadable_file(capsys, tmp_path, monkeypatch):
    path = tmp_path / "model.osim"
    path.write_text(TEXT)
    original = os.open

    def refuse(name, *args, **kwargs):
        if Path(name) == path:
            raise PermissionError(13, "Permission denied", str(name))
        return original(name, *args, **kwargs)

    monkeypatch.setattr(os, "open", refuse)
    message = one_line_error(capsys, "inspect", path)
    assert message == f"muscleopt: error: {path}: cannot read (Permission denied)"


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root reads files whatever their permissions")
def test_unreadable_file_for_real(capsys, tmp_path):
    path = tmp_path / "model.osim"
    path.write_text(TEXT)
    path.chmod(0)
    try:
        assert "cannot read" in one_line_error(capsys, "inspect", path)
    finally:
        path.chmod(0o644)


@pytest.mark.parametrize("content, expected", [
    (b"", "not well-formed XML"),
    (bytes(range(256)), "not well-formed XML"),
    (b"just some words\n", "not well-formed XML"),
    (b"\xff\xfe\x00<\x00a", "not well-formed XML"),
    (b'<?xml version="1.0"?>\n<OpenSimDocument Version="40000">\n<Model name="m">\n',
     "not well-formed XML"),
])
def test_not_xml(capsys, tmp_path, content, expected):
    path = tmp_path / "model.osim"
    path.write_bytes(content)
    message = one_line_error(capsys, "inspect", path)
    assert message.startswith(f"muscleopt: error: {path}") and expected in message


def test_truncated_xml_names_the_line(capsys, tmp_path):
    path = tmp_path / "model.osim"
    path.write_text("\n".join(TEXT.splitlines()[:500]))
    message = one_line_error(capsys, "inspect", path)
    assert re.match(rf"muscleopt: error: {re.escape(str(path))}:\d+: not well-formed XML", message)


@pytest.mark.parametrize("content, expected", [
    ("<robot name='r'><link name='a'/></robot>", "not an OpenSim model (root element is <robot>"),
    ("<OpenSimDocument Version='40000'/>", "expected exactly one <Model> element"),
    ("<OpenSimDocument Version='40000'><Model/><Model/></OpenSimDocument>",
     "expected exactly one <Model> element"),
    ("<OpenSimDocument Version='four'><Model/></OpenSimDocument>", "Version is not a number"),
])
def test_not_an_opensim_model(capsys, tmp_path, content, expected):
    path = tmp_path / "model.osim"
    path.write_text(content)
    message = one_line_error(capsys, "inspect", path)
    located(message, path, 1)
    assert expected in message


def test_unknown_model_format(capsys, tmp_path):
    """A suffix no format has goes by the root element; neither known: one line."""
    path = tmp_path / "model.txt"
    path.write_text(TEXT)
    code, out, err = run(capsys, "inspect", path)
    assert code == 0 and "muscles" in out, err  # <OpenSimDocument>: an OpenSim model
    path.write_text("<?xml version='1.0'?>\n<scene><thing/></scene>\n")
    assert "unknown model format" in one_line_error(capsys, "inspect", path)


# -- DTDs and entities ------------------------------------------------------------------------

BILLION_LAUGHS = """<?xml version="1.0"?>
<!DOCTYPE lolz [
 <!ENTITY lol "lol">
 <!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
 <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
 <!ENTITY lol9 "&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;">
]>
<OpenSimDocument Version="40000"><Model name="&lol9;"><credits>&lol9;</credits></Model></OpenSimDocument>
"""
EXTERNAL_ENTITY = """<?xml version="1.0"?>
<!DOCTYPE m [<!ENTITY secret SYSTEM "file:///etc/passwd">]>
<OpenSimDocument Version="40000"><Model name="m"><credits>&secret;</credits></Model></OpenSimDocument>
"""
EXTERNAL_ENTITY_IN_ATTRIBUTE = EXTERNAL_ENTITY.replace('name="m"', 'name="&secret;"')
EXTERNAL_DTD = """<?xml version="1.0"?>
<!DOCTYPE OpenSimDocument SYSTEM "http://example.invalid/model.dtd">
<OpenSimDocument Version="40000"><Model name="m"/></OpenSimDocument>
"""
PARAMETER_ENTITY = """<?xml version="1.0"?>
<!DOCTYPE m [<!ENTITY % remote SYSTEM "http://example.invalid/x.dtd"> %remote;]>
<OpenSimDocument Version="40000"><Model name="m"/></OpenSimDocument>
"""


@pytest.mark.parametrize("content", [BILLION_LAUGHS, EXTERNAL_ENTITY, EXTERNAL_ENTITY_IN_ATTRIBUTE,
                                     EXTERNAL_DTD, PARAMETER_ENTITY],
                         ids=["billion-laughs", "external-entity", "external-entity-attribute",
                              "external-dtd", "parameter-entity"])
def test_dtd_and_entities_are_refused(capsys, tmp_path, content):
    path = tmp_path / "model.osim"
    path.write_text(content)
    message = one_line_error(capsys, "inspect", path)
    located(message, path, 2)
    assert "refusing an XML file with a DTD or entity declarations" in message
    assert "root:" not in message and "lol" not in message


def test_doctype_in_a_comment_is_not_a_dtd(tmp_path):
    path, _ = variant(tmp_path, ("<Model name=\"leg_reference\">",
                                 "<Model name=\"leg_reference\"><!-- <!DOCTYPE x> -->"))
    assert len(read_osim(path).muscles) == 13


# -- model content ---------------------------------------------------------------------------

def test_unknown_joint_type(capsys, tmp_path):
    path, line = variant(tmp_path, ('<PinJoint name="ankle_r">', '<HingeJoint name="ankle_r">'),
                         ("</PinJoint>", "</HingeJoint>"))
    message = one_line_error(capsys, "inspect", path)
    located(message, path, line, "<HingeJoint name='ankle_r'>: ")
    assert "joint type HingeJoint is not supported" in message


def test_unknown_function_type(capsys, tmp_path):
    old = '<LinearFunction name="function">\n\t\t\t\t\t\t\t\t<coefficients>1 0</coefficients>'
    path, line = variant(tmp_path, (old, '<GaussianFunction name="function">\n<sigma>1</sigma>'),
                         ("</LinearFunction>", "</GaussianFunction>"))
    message = one_line_error(capsys, "inspect", path)
    located(message, path, line, "<GaussianFunction name='function'>: ")
    assert "function type GaussianFunction is not supported" in message


def test_known_but_unsupported_function_type(capsys, tmp_path):
    old = '<SimmSpline name="function">'
    path, line = variant(tmp_path, (old, '<GCVSpline name="function">'))
    path.write_text(path.read_text().replace("</SimmSpline>\n\t\t\t\t\t\t</TransformAxis>",
                                             "</GCVSpline>\n\t\t\t\t\t\t</TransformAxis>", 1))
    message = one_line_error(capsys, "inspect", path)
    located(message, path, line, "<GCVSpline name='function'>: ")


def test_unknown_muscle_type(capsys, tmp_path):
    path, line = variant(tmp_path, ('<Thelen2003Muscle name="soleus_r">', '<Hill3Muscle name="soleus_r">'))
    text = path.read_text()
    start = text.index('<Hill3Muscle name="soleus_r">')
    end = text.index("</Thelen2003Muscle>", start)
    path.write_text(text[:end] + "</Hill3Muscle>" + text[end + len("</Thelen2003Muscle>"):])
    message = one_line_error(capsys, "inspect", path)
    located(message, path, line, "<Hill3Muscle name='soleus_r'>: ")
    assert "muscle type Hill3Muscle is not supported" in message


def test_other_forces_are_not_muscles(tmp_path):
    actuator = ('<CoordinateActuator name="hip_motor"><coordinate>hip_flexion_r</coordinate>'
                '<optimal_force>100</optimal_force></CoordinateActuator>\n')
    path, _ = variant(tmp_path, ('<Thelen2003Muscle name="glut_med_r">',
                                 actuator + '<Thelen2003Muscle name="glut_med_r">'))
    assert len(read_osim(path).muscles) == 13


def test_unknown_wrap_type_used_by_a_path(capsys, tmp_path):
    path, _ = variant(tmp_path, ('<WrapCylinder name="KnExt_at_fem_r">',
                                 '<WrapCylinderObst name="KnExt_at_fem_r">'),
                      ("</WrapCylinder>", "</WrapCylinderObst>"))
    line = path.read_text().splitlines().index('\t\t\t\t\t\t\t\t<PathWrap name="vas_int_r-KnExt_at_fem_r">') + 1
    message = one_line_error(capsys, "inspect", path)
    located(message, path, line, "<PathWrap name='vas_int_r-KnExt_at_fem_r'>: ")
    assert "is a WrapCylinderObst, which is not supported" in message


def test_unused_unknown_wrap_type_is_only_a_note(tmp_path):
    extra = '<WrapCone name="spare"><translation>0 0 0</translation></WrapCone>\n'
    path, _ = variant(tmp_path, ('<WrapCylinder name="KnExt_at_fem_r">',
                                 extra + '<WrapCylinder name="KnExt_at_fem_r">'))
    model = read_osim(path)
    assert any("WrapCone" in note for note in model.unsupported)


def test_wrap_object_that_does_not_exist(capsys, tmp_path):
    path, line = variant(tmp_path, ("<wrap_object>Gas_at_condyles_r</wrap_object>",
                                    "<wrap_object>Gas_at_knee</wrap_object>"))
    message = one_line_error(capsys, "inspect", path)
    assert "wrap object 'Gas_at_knee' does not exist" in message and f"{path}:{line - 1}" in message


@pytest.mark.parametrize("old, new, expected", [
    ("<max_isometric_force>1365</max_isometric_force>",
     "<max_isometric_force>NaN</max_isometric_force>", "not finite"),
    ("<max_isometric_force>1365</max_isometric_force>",
     "<max_isometric_force>-1365</max_isometric_force>", "must be positive"),
    ("<optimal_fiber_length>0.067</optimal_fiber_length>",
     "<optimal_fiber_length>0</optimal_fiber_length>", "must be positive"),
    ("<tendon_slack_length>0.047</tendon_slack_length>",
     "<tendon_slack_length>-0.047</tendon_slack_length>", "must be positive"),
    ("<tendon_slack_length>0.047</tendon_slack_length>",
     "<tendon_slack_length>inf</tendon_slack_length>", "not finite"),
    ("<tendon_slack_length>0.047</tendon_slack_length>",
     "<tendon_slack_length>short</tendon_slack_length>", "must hold numbers"),
    ("<pennation_angle_at_optimal>0.14</pennation_angle_at_optimal>",
     "<pennation_angle_at_optimal>2</pennation_angle_at_optimal>", "pennation angle"),
    ("<FmaxTendonStrain>0.033</FmaxTendonStrain>", "<FmaxTendonStrain>nan</FmaxTendonStrain>",
     "not finite"),
    ("<FmaxTendonStrain>0.033</FmaxTendonStrain>", "<FmaxTendonStrain>-1e12</FmaxTendonStrain>",
     "larger than"),
    ("<FmaxTendonStrain>0.033</FmaxTendonStrain>", "<FmaxTendonStrain>0</FmaxTendonStrain>",
     "must be greater than 0"),
    ("<KshapeActive>0.5</KshapeActive>", "<KshapeActive>stiff</KshapeActive>", "must be a number"),
    ("<Flen>1.4</Flen>", "<Flen>0.9</Flen>", "must be greater than 1"),
    ("<location>-0.045 0.035 0.118</location>", "<location>-0.045 nan 0.118</location>",
     "not finite"),
    ("<location>-0.045 0.035 0.118</location>", "<location>-0.045 0.035</location>",
     "must hold 3 numbers"),
    ("<location>-0.045 0.035 0.118</location>", "<location>-0.045 1e300 0.118</location>",
     "larger than"),
    ("<radius>0.029</radius>", "<radius>-0.029</radius>", "must be positive"),
    ("<dimensions>0.026 0.03 0.055</dimensions>", "<dimensions>0.026 0 0.055</dimensions>",
     "must be positive"),
    ("<range>-2.0943951023931953 0.17453292519943295</range>",
     "<range>0.17453292519943295 -2.0943951023931953</range>", "exceeds maximum"),
])
def test_bad_values(capsys, tmp_path, old, new, expected):
    path, line = variant(tmp_path, (old, new))
    message = one_line_error(capsys, "inspect", path)
    assert message.startswith(f"muscleopt: error: {path}:"), message
    assert expected in message
    reported = int(message[len(f"muscleopt: error: {path}:"):].split(":")[0])
    assert line - 5 <= reported <= line  # the element itself, or its owner just above


def test_cycle_in_the_body_tree(capsys, tmp_path):
    # hip_r's parent frame on the tibia: femur -> tibia -> femur, cut off from ground.
    hip_frame = ('<PhysicalOffsetFrame name="pelvis_offset">\n\t\t\t\t\t\t\t'
                 '<socket_parent>/bodyset/pelvis</socket_parent>\n\t\t\t\t\t\t\t<translation>-0.07')
    path, _ = variant(tmp_path, (hip_frame, hip_frame.replace("/bodyset/pelvis", "/bodyset/tibia_r")))
    message = one_line_error(capsys, "inspect", path)
    assert "a cycle in the body tree" in message
    located(message, path, TEXT.splitlines().index('\t\t\t\t<CustomJoint name="knee_r">') + 1
            if "'tibia_r'" in message else
            TEXT.splitlines().index('\t\t\t\t<CustomJoint name="hip_r">') + 1)


def test_body_child_of_two_joints(capsys, tmp_path):
    path, _ = variant(tmp_path, ("<socket_child_frame>foot_r_offset</socket_child_frame>",
                                 "<socket_child_frame>tibia_r_offset</socket_child_frame>"))
    assert "child of two joints" in one_line_error(capsys, "inspect", path)


def test_path_point_on_a_body_that_does_not_exist(capsys, tmp_path):
    old = ("<socket_parent_frame>/bodyset/pelvis</socket_parent_frame>\n"
           "\t\t\t\t\t\t\t\t\t<location>-0.045 0.035 0.118</location>")
    path, line = variant(tmp_path, (old, old.replace("/bodyset/pelvis", "/bodyset/patella_r")))
    message = one_line_error(capsys, "inspect", path)
    located(message, path, line - 1, "<PathPoint name='glut_med_r-P1'>: ")
    assert "frame '/bodyset/patella_r' does not exist" in message


def test_path_point_on_a_body_without_joint(capsys, tmp_path):
    # Cut the ankle off: the foot still carries path points.
    text = TEXT
    start = text.index('\t\t\t\t<PinJoint name="ankle_r">')
    end = text.index("</PinJoint>\n", start) + len("</PinJoint>\n")
    path = tmp_path / "model.osim"
    path.write_text(text[:start] + text[end:])
    message = one_line_error(capsys, "inspect", path)
    assert "body 'foot_r' of this path point has no joint" in message
    assert re.match(rf"muscleopt: error: {re.escape(str(path))}:\d+: <PathPoint name='\w+-P\d'>: ",
                    message)


def test_duplicate_names(capsys, tmp_path):
    path, _ = variant(tmp_path, ('<Thelen2003Muscle name="soleus_r">',
                                 '<Thelen2003Muscle name="glut_med_r">'))
    assert "duplicate muscle name 'glut_med_r'" in one_line_error(capsys, "inspect", path)


def test_reader_errors_are_model_errors(tmp_path):
    path, line = variant(tmp_path, ('<PinJoint name="ankle_r">', '<HingeJoint name="ankle_r">'),
                         ("</PinJoint>", "</HingeJoint>"))
    with pytest.raises(UnsupportedError) as caught:
        read_osim(path)
    assert caught.value.file == str(path) and caught.value.line == line
    assert caught.value.element == "<HingeJoint name='ankle_r'>"
    assert isinstance(caught.value, ModelError) and isinstance(caught.value, UserError)


# -- outputs -----------------------------------------------------------------------------------

@pytest.fixture
def poses(tmp_path):
    path = tmp_path / "poses.csv"
    path.write_text("knee_angle_r,hip_flexion_r\n-0.5,0.2\n0,0\n")
    return path


def test_output_in_a_missing_folder(capsys, tmp_path, poses):
    output = tmp_path / "no" / "such" / "lengths.csv"
    message = one_line_error(capsys, "sample", REFERENCE, "--poses", poses, "-o", output)
    assert message == f"muscleopt: error: {output}: the folder {output.parent} does not exist"
    assert not (tmp_path / "no").exists()


def test_existing_output_needs_force(capsys, tmp_path, poses):
    output = tmp_path / "lengths.csv"
    output.write_text("precious")
    message = one_line_error(capsys, "sample", REFERENCE, "--poses", poses, "-o", output)
    assert f"{output}: exists (use --force to overwrite)" in message
    assert output.read_text() == "precious"
    assert run(capsys, "sample", REFERENCE, "--poses", poses, "-o", output, "--force")[0] == 0
    assert output.read_text().startswith("pose,muscle,mtl")


def test_output_that_is_a_folder(capsys, tmp_path, poses):
    output = tmp_path / "lengths.csv"
    output.mkdir()
    message = one_line_error(capsys, "sample", REFERENCE, "--poses", poses, "-o", output, "--force")
    assert str(output) in message and "folder" in message


def test_failed_run_leaves_no_output_and_keeps_the_old_one(capsys, tmp_path):
    bad_poses = tmp_path / "poses.csv"
    bad_poses.write_text("knee_angle_r\n-0.5\nbent\n")
    output = tmp_path / "lengths.csv"
    message = one_line_error(capsys, "sample", REFERENCE, "--poses", bad_poses, "-o", output)
    assert message.startswith(f"muscleopt: error: {bad_poses}:3: column 'knee_angle_r'")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["poses.csv"]
    output.write_text("precious")
    one_line_error(capsys, "sample", REFERENCE, "--poses", bad_poses, "-o", output, "--force")
    assert output.read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lengths.csv", "poses.csv"]


def test_failure_while_writing_is_atomic(capsys, tmp_path, poses, monkeypatch):
    output = tmp_path / "lengths.csv"
    output.write_text("precious")

    def full_disk(descriptor):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full_disk)
    message = one_line_error(capsys, "sample", REFERENCE, "--poses", poses, "-o", output, "--force")
    assert message == f"muscleopt: error: {output}: cannot write (No space left on device)"
    assert output.read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lengths.csv", "poses.csv"]  # no temporary


def test_interrupted_write_leaves_nothing(tmp_path, monkeypatch):
    from muscleopt.io.xml import write_atomically

    def interrupted(source, destination):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", interrupted)
    monkeypatch.setattr(os, "link", interrupted)  # a new file is placed by a hard link
    with pytest.raises(KeyboardInterrupt):
        write_atomically(tmp_path / "out.csv", b"data")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("content, expected", [
    ("", "not a CSV table of poses"),
    ("knee_angle_r\n", "no poses"),
    ("knee_angle_r,elbow_flex\n0,0\n", "'elbow_flex' is not a coordinate"),
    ("knee_angle_r\nnan\n", ":2: column 'knee_angle_r' holds"),
])
def test_bad_poses(capsys, tmp_path, content, expected):
    path = tmp_path / "poses.csv"
    path.write_text(content)
    message = one_line_error(capsys, "sample", REFERENCE, "--poses", path, "-o", tmp_path / "o.csv")
    assert message.startswith(f"muscleopt: error: {path}") and expected in message
    assert not (tmp_path / "o.csv").exists()


# -- internal errors and the command line ---------------------------------------------------------

def test_internal_error_is_short_and_debug_shows_it(capsys, monkeypatch):
    import muscleopt.mapping.inspection

    def broken(model):
        raise RuntimeError("something inside broke")

    monkeypatch.setattr(muscleopt.mapping.inspection, "describe", broken)
    message = one_line_error(capsys, "inspect", REFERENCE, code=1)
    assert message == ("muscleopt: internal error: RuntimeError: something inside broke "
                       "(run with --debug for the traceback)")
    with pytest.raises(RuntimeError, match="something inside broke"):
        entry(["--debug", "inspect", str(REFERENCE)])


@pytest.mark.parametrize("args", [["inspect"], ["inspect", str(REFERENCE), "--format", "xml"],
                                  ["no-such-command"]])
def test_usage_errors_are_one_line(capsys, args):
    one_line_error(capsys, *args)


def test_usage_errors_exit_2_without_traceback(capsys):
    code, _, err = run(capsys, "inspect", REFERENCE, "--format", "xml")
    assert code == 2 and "Traceback" not in err and "'xml' is not one of" in err


def _command(*args):
    program = "import sys; from muscleopt.cli import console; sys.argv[0] = 'muscleopt'; console()"
    return subprocess.run([sys.executable, "-c", program, *map(str, args)], capture_output=True,
                          text=True, timeout=120)


def test_end_to_end_exit_codes(tmp_path):
    ok = _command("inspect", REFERENCE)
    assert ok.returncode == 0 and "13 muscles" in ok.stdout, ok.stderr
    missing = _command("inspect", tmp_path / "missing.osim")
    assert missing.returncode == 2 and missing.stdout == ""
    assert missing.stderr == f"muscleopt: error: {tmp_path / 'missing.osim'}: no such file\n"
    laughs = tmp_path / "laughs.osim"
    laughs.write_text(BILLION_LAUGHS)
    refused = _command("inspect", laughs)
    assert refused.returncode == 2 and len(refused.stderr.splitlines()) == 1
    assert "DTD" in refused.stderr


def test_end_to_end_scale_keeps_outputs_on_failure(tmp_path):
    target, line = variant(tmp_path, ("<tendon_slack_length>0.047</tendon_slack_length>",
                                      "<tendon_slack_length>-1</tendon_slack_length>"),
                           name="target.osim")
    output = tmp_path / "out.osim"
    output.write_text("precious")
    result = _command("scale", REFERENCE, target, "-o", output, "--force", "--n-eval", "2")
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith(f"muscleopt: error: {target}:{line}: <tendon_slack_length>: ")
    assert len(result.stderr.splitlines()) == 1
    assert output.read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.osim", "target.osim"]


def test_model_and_report_are_written_together_or_not_at_all(tmp_path, monkeypatch, capsys):
    """If the report cannot be written, the optimized model is not written either."""
    from muscleopt.cli import entry
    real_link = os.link  # new files are placed by a hard link (which fails if the name exists)
    calls = []

    def second_rename_fails(source, destination):
        calls.append(destination)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real_link(source, destination)

    monkeypatch.setattr(os, "link", second_rename_fails)
    output, report = tmp_path / "out.osim", tmp_path / "report.csv"
    code = entry(["scale", str(REFERENCE), str(REFERENCE.with_name("leg_target.osim")), "-o", str(output), "--report", str(report),
                  "--n-eval", "2"])
    assert code == 2
    assert "No space left" in capsys.readouterr().err
    assert not report.exists() and not output.exists()
    assert list(tmp_path.iterdir()) == []


def test_a_failed_second_rename_restores_the_first_file(tmp_path, monkeypatch):
    from muscleopt.io.xml import write_all_atomically
    first, second = tmp_path / "a.txt", tmp_path / "b.txt"
    first.write_text("old a")
    real_link = os.link

    def fail_on_b(source, destination):  # b.txt is new: placed by a hard link
        if Path(destination) == second:
            raise OSError(5, "Input/output error")
        return real_link(source, destination)

    monkeypatch.setattr(os, "link", fail_on_b)
    with pytest.raises(UserError, match="b.txt: cannot write"):
        write_all_atomically([(first, b"new a"), (second, b"new b")])
    assert first.read_text() == "old a" and not second.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_muscle_properties_missing_in_the_file_come_from_its_defaults(tmp_path):
    """OpenSim registers the <defaults> objects of a file as the default of
    their type: a muscle that leaves out a property takes the default's."""
    from muscleopt.io import read_osim
    text = REFERENCE.read_text()
    start = text.index("<Thelen2003Muscle name=")
    end = text.index("</Thelen2003Muscle>", start)
    muscle = text[start:end]
    name = muscle.split('"')[1]
    stripped = muscle.replace(re.search(r"<max_isometric_force>[^<]*</max_isometric_force>",
                                        muscle).group(0), "")
    defaults = ('<defaults><Thelen2003Muscle name="default"><max_isometric_force>777'
                '</max_isometric_force><FmaxTendonStrain>0.05</FmaxTendonStrain>'
                '</Thelen2003Muscle></defaults>')
    model_start = text.index(">", text.index("<Model ")) + 1
    edited = text[:model_start] + defaults + text[model_start:start] + stripped + text[end:]
    path = tmp_path / "defaults.osim"
    path.write_text(edited)
    read = read_osim(path).muscles[name]
    assert read.max_isometric_force == 777
    original = read_osim(REFERENCE).muscles[name]
    expected = original.properties.get("FmaxTendonStrain", 0.05)
    assert read.properties["FmaxTendonStrain"] == expected  # its own value wins
    assert read.optimal_fiber_length == original.optimal_fiber_length
    try:
        import opensim
    except ImportError:
        return
    opensim.Logger.setLevelString("error")
    assert opensim.Model(str(path)).getMuscles().get(name).getMaxIsometricForce() == 777
