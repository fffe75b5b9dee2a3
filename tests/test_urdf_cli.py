"""`muscleopt scale` on URDF models end to end: the sample pair, the report,
the written URDF (only two values per muscle changed), muscles in a separate
file, and one-line errors with exit code 2."""
from __future__ import annotations

import re
import sys

import pandas as pd
import pytest

from conftest import SAMPLE_MODELS, sample_generator
from muscleopt.cli import entry
from muscleopt.io.formats.urdf import read_urdf

REFERENCE = SAMPLE_MODELS / "arm_reference.urdf"
TARGET = SAMPLE_MODELS / "arm_target.urdf"
TAGS = ("optimal_fiber_length", "tendon_slack_length")
_VALUES = re.compile(rb"<(optimal_fiber_length|tendon_slack_length)>[^<]*</\1>")


def _generator():
    return sample_generator("make_sample_urdf")


def _without_values(data: bytes) -> bytes:
    return _VALUES.sub(rb"<\1/>", data)


def _check_only_values_changed(before: bytes, after: bytes, report: pd.DataFrame, muscles) -> None:
    assert after != before
    assert _without_values(after) == _without_values(before)
    assert len(_VALUES.findall(after)) == len(_VALUES.findall(before)) == 2 * len(muscles)
    rows = report.set_index("muscle")
    for name, muscle in muscles.items():
        for tag in TAGS:
            assert getattr(muscle, tag) == rows.loc[name, tag], (name, tag)


def test_scale_sample_pair_end_to_end(tmp_path, capfd):
    output, report = tmp_path / "arm_opt.urdf", tmp_path / "r.csv"
    code = entry(["scale", str(REFERENCE), str(TARGET), "-o", str(output), "--report", str(report)])
    captured = capfd.readouterr()
    assert code == 0, captured.err
    frame = pd.read_csv(report)
    assert len(frame) == 9 and set(frame["status"]) == {"optimized"}
    written = read_urdf(output)
    _check_only_values_changed(TARGET.read_bytes(), output.read_bytes(), frame, written.muscles)
    assert "Error" not in captured.err  # nothing from urdfdom


def test_urdf_files_named_xml_go_by_their_root_element(tmp_path, capfd):
    """ref.xml and target.xml holding URDF (<robot>) are URDF, as a model
    with any other suffix goes by its root element: the values equal those
    of the .urdf files, and the output is URDF."""
    reference, target = tmp_path / "ref.xml", tmp_path / "target.xml"
    reference.write_bytes(REFERENCE.read_bytes())
    target.write_bytes(TARGET.read_bytes())
    reports = tmp_path / "xml.csv", tmp_path / "urdf.csv"
    assert entry(["-q", "scale", str(reference), str(target), "-o", str(tmp_path / "opt.xml"),
                  "--report", str(reports[0]), "--n-eval", "4"]) == 0, capfd.readouterr().err
    assert entry(["-q", "scale", str(REFERENCE), str(TARGET), "-o", str(tmp_path / "opt.urdf"),
                  "--report", str(reports[1]), "--n-eval", "4"]) == 0, capfd.readouterr().err
    a, b = pd.read_csv(reports[0]), pd.read_csv(reports[1])
    assert (a[list(TAGS)] == b[list(TAGS)]).all().all()
    assert (tmp_path / "opt.xml").read_bytes() == (tmp_path / "opt.urdf").read_bytes()
    other = tmp_path / "arm.model"
    other.write_bytes(REFERENCE.read_bytes())
    assert entry(["inspect", str(other)]) == 0
    out = capfd.readouterr().out
    assert "urdf version 1" in out and "9 muscles" in out


def test_scale_with_muscles_files_writes_the_muscles_file(tmp_path):
    """With --muscles-file the values live in the muscles file: scale writes
    that file (to -o), only the two values per muscle changed; the URDF is
    left alone."""
    make = _generator()
    arm = make.target_arm()
    skeleton = tmp_path / "target_skeleton.urdf"
    skeleton.write_text(make.urdf_text(arm, embed_muscles=False))
    muscles = tmp_path / "target_muscles.xml"
    muscles.write_text(make.muscles_text(arm))
    reference_skeleton = tmp_path / "reference_skeleton.urdf"
    reference_skeleton.write_text(make.urdf_text(make.reference_arm(), embed_muscles=False))
    reference_muscles = tmp_path / "reference_muscles.xml"
    reference_muscles.write_text(make.muscles_text(make.reference_arm()))
    skeleton_bytes = skeleton.read_bytes()
    output, report = tmp_path / "target_muscles_opt.xml", tmp_path / "r.csv"
    code = entry(["scale", str(reference_skeleton), str(skeleton), "--muscles-file", str(muscles),
                  "--reference-muscles-file", str(reference_muscles), "-o", str(output),
                  "--report", str(report), "--n-eval", "6"])
    assert code == 0
    assert skeleton.read_bytes() == skeleton_bytes
    written = read_urdf(skeleton, output)
    _check_only_values_changed(muscles.read_bytes(), output.read_bytes(), pd.read_csv(report),
                               written.muscles)
    # The same values as with the muscles embedded.
    embedded_report = tmp_path / "embedded.csv"
    assert entry(["scale", str(REFERENCE), str(TARGET), "-o", str(tmp_path / "e.urdf"),
                  "--report", str(embedded_report), "--n-eval", "6"]) == 0
    a, b = pd.read_csv(report), pd.read_csv(embedded_report)
    assert (a[list(TAGS)] == b[list(TAGS)]).all().all()


def _one_line_error(capfd, code) -> str:
    captured = capfd.readouterr()
    assert code == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("muscleopt: error: ")
    return lines[0]


def test_muscle_naming_a_missing_link_fails_in_one_line(tmp_path, capfd):
    bad = tmp_path / "bad_link.urdf"
    text = TARGET.read_text().replace('<PathPoint name="BRA-P1" link="humerus">',
                                      '<PathPoint name="BRA-P1" link="humerus_typo">')
    bad.write_text(text)
    line_number = next(i for i, line in enumerate(text.splitlines(), 1) if "humerus_typo" in line)
    message = _one_line_error(capfd, entry(["scale", str(REFERENCE), str(bad),
                                            "-o", str(tmp_path / "o.urdf")]))
    assert f"bad_link.urdf:{line_number}:" in message
    assert "<PathPoint name='BRA-P1'>" in message and "'humerus_typo' does not exist" in message
    assert not (tmp_path / "o.urdf").exists()


@pytest.mark.parametrize("edit, expected", [
    (lambda t: t.replace("</GeometryPath>", "", 1), "not well-formed XML"),
    (lambda t: t.replace("<radius>0.016</radius>", "<radius>-0.016</radius>"),
     "<WrapCylinder name='TRI_cyl'>/radius: The value '-0.016' must be greater than '0'"),
    (lambda t: t.replace("<location>0.007 -0.17 -0.002</location>", "<location>0.007 -0.17</location>"),
     "<PathPoint name='BRA-P1'>/location"),
    (lambda t: t.replace("<tendon_slack_length>0.0535</tendon_slack_length>",
                         "<tendon_slack_length>nan</tendon_slack_length>"),
     "<Thelen2003Muscle name='BRA'>/tendon_slack_length: 'nan' is not a positive number"),
    (lambda t: t.replace('<Thelen2003Muscle name="BRA">', '<Thelen2003Musle name="BRA">')
     .replace('</Thelen2003Muscle>\n  <Millard2012EquilibriumMuscle name="PT">',
              '</Thelen2003Musle>\n  <Millard2012EquilibriumMuscle name="PT">'),
     "<Thelen2003Musle name='BRA'>: this element is not allowed here"),
    (lambda t: t.replace("<wrap_object>TRI_cyl</wrap_object>", "<wrap_object>TRI</wrap_object>"),
     "wrap object 'TRI' does not exist"),
    (lambda t: t.replace("<coordinate>shoulder_elv</coordinate>", "<coordinate>elbow</coordinate>"),
     "coordinate 'elbow' does not exist"),
    (lambda t: t.replace("<max_isometric_force>987.3</max_isometric_force>", ""),
     "<Thelen2003Muscle name='BRA'>: missing <max_isometric_force>"),
    (lambda t: t.replace('<muscles version="1">', '<muscle version="1">').replace("</muscles>",
                                                                                  "</muscle>"),
     "not a muscles document"),
])
def test_malformed_muscles_file_fails_in_one_line(tmp_path, capfd, edit, expected):
    make = _generator()
    arm = make.reference_arm()
    skeleton = tmp_path / "arm.urdf"
    skeleton.write_text(make.urdf_text(arm, embed_muscles=False))
    muscles = tmp_path / "muscles.xml"
    text = edit(make.muscles_text(arm))
    assert text != make.muscles_text(arm)
    muscles.write_text(text)
    message = _one_line_error(capfd, entry(["scale", str(REFERENCE), str(skeleton), "--muscles-file",
                                            str(muscles), "-o", str(tmp_path / "o.xml")]))
    assert re.search(r"muscles\.xml:\d+: ", message), message
    assert expected in message


def test_muscles_both_embedded_and_in_a_file_fail(tmp_path, capfd):
    muscles = tmp_path / "m.xml"
    muscles.write_text(_generator().muscles_text(_generator().target_arm()))
    message = _one_line_error(capfd, entry(["inspect", str(TARGET), "--muscles-file", str(muscles)]))
    assert "give the muscles once" in message


def test_broken_urdf_skeleton_fails_in_one_line_without_urdfdom_noise(tmp_path, capfd):
    bad = tmp_path / "bad.urdf"
    bad.write_text(TARGET.read_text().replace('<parent link="humerus"/>', '<parent link="humerus2"/>'))
    message = _one_line_error(capfd, entry(["inspect", str(bad)]))
    assert "bad.urdf:" in message and "parent link 'humerus2' does not exist" in message
    bad.write_text(TARGET.read_text().replace('<limit lower="0" upper="2.4"', '<limot lower="0" upper="2.4"'))
    message = _one_line_error(capfd, entry(["inspect", str(bad)]))
    assert "<joint name='elbow_flexion'>: a revolute joint needs <limit" in message
    # A mistake only urdfdom finds: its message (captured from stderr) becomes the one line.
    bad.write_text(TARGET.read_text().replace('effort="100" velocity="10"', ""))
    message = _one_line_error(capfd, entry(["inspect", str(bad)]))
    assert "Pinocchio cannot load the URDF" in message and "limit has no effort" in message


def test_inspect_urdf(capfd):
    assert entry(["inspect", str(REFERENCE), "--format", "json"]) == 0
    out = capfd.readouterr().out
    assert '"format": "urdf"' in out and '"scapula_rotation"' in out and '"coupled_to": "shoulder_elv"' in out


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
