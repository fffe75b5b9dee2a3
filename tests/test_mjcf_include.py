"""MJCF targets whose muscle actuators live in <include>d files (MyoSuite's
layout): the output is the top-level file with one include redirected, and an
edited copy of the included file beside the original."""
from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import run_cli
from test_mjcf import ARM, ELBOW, assert_lengthranges_are_the_fit, myo_sim_model

mujoco = pytest.importorskip("mujoco")

ACTUATORS = re.search(r"  <actuator>.*</actuator>\n", ARM, re.DOTALL).group(0)
LENGTHRANGE = re.compile(rb"""\slengthrange\s*=\s*(["'])[^"']*\1""")


def two_files(folder: Path, root: str = "mujoco") -> tuple[Path, Path]:
    """ARM with its <actuator> section in parts/muscles.xml."""
    (folder / "parts").mkdir()
    top = folder / "arm.xml"
    top.write_text(ARM.replace(ACTUATORS, '  <include file="parts/muscles.xml"/>\n'))
    included = folder / "parts" / "muscles.xml"
    included.write_text(f"<{root}>\n<!-- the muscles -->\n{ACTUATORS}</{root}>\n")
    return top, included


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def test_muscles_in_an_included_file_are_written_to_an_edited_copy(tmp_path, capsys):
    from muscleopt.mapping.scale import scale

    top, included = two_files(tmp_path)
    before = snapshot(tmp_path)
    output = tmp_path / "arm_opt.xml"
    code, _, err = run_cli(capsys, "scale", top, top, "-o", output, "--n-eval", "3", "-q")
    assert code == 0, err
    copy = tmp_path / "parts" / "arm_opt_muscles.xml"
    after = snapshot(tmp_path)
    assert set(after) == set(before) | {"arm_opt.xml", "parts/arm_opt_muscles.xml"}
    assert all(after[name] == data for name, data in before.items())  # originals untouched
    # The top level differs in the one file= only; the copy in its lengthranges only.
    assert output.read_bytes() == top.read_bytes().replace(
        b'file="parts/muscles.xml"', b'file="parts/arm_opt_muscles.xml"')
    assert copy.read_bytes() != included.read_bytes()
    assert LENGTHRANGE.sub(b"", copy.read_bytes()) == LENGTHRANGE.sub(b"", included.read_bytes())
    result = scale(top, top, n_eval=3)
    assert [(path, data) for path, data in result.model_files(output)] == \
        [(output, output.read_bytes()), (copy, copy.read_bytes())]
    assert_lengthranges_are_the_fit(output, result)


def test_an_include_of_an_include_is_copied_too(tmp_path, capsys):
    """top -> parts/body.xml (<mujocoinclude>) -> muscles.xml beside it: both
    copied, each with only its own change."""
    from muscleopt.mapping.scale import scale

    top, included = two_files(tmp_path, "mujocoinclude")
    middle = tmp_path / "parts" / "body.xml"
    middle.write_text('<mujocoinclude>\n  <include file="muscles.xml"/>\n</mujocoinclude>\n')
    top.write_text(top.read_text().replace("parts/muscles.xml", "parts/body.xml"))
    before = snapshot(tmp_path)
    output = tmp_path / "out.xml"
    code, _, err = run_cli(capsys, "scale", top, top, "-o", output, "--n-eval", "3", "-q")
    assert code == 0, err
    after = snapshot(tmp_path)
    assert set(after) - set(before) == {"out.xml", "parts/out_body.xml", "parts/out_muscles.xml"}
    assert all(after[name] == data for name, data in before.items())
    assert output.read_bytes() == top.read_bytes().replace(b"parts/body.xml", b"parts/out_body.xml")
    assert after["parts/out_body.xml"] == middle.read_bytes().replace(b'"muscles.xml"',
                                                                      b'"out_muscles.xml"')
    assert LENGTHRANGE.sub(b"", after["parts/out_muscles.xml"]) == \
        LENGTHRANGE.sub(b"", included.read_bytes())
    assert_lengthranges_are_the_fit(output, scale(top, top, n_eval=3))


def test_an_output_outside_the_targets_folder_is_refused_in_one_line(tmp_path, capsys):
    (tmp_path / "model").mkdir()
    top, _ = two_files(tmp_path / "model")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    before = snapshot(tmp_path)
    code, out, err = run_cli(capsys, "scale", top, top, "-o", elsewhere / "arm_opt.xml",
                             "--n-eval", "3")
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert "write the output next to the target" in err and "muscles.xml" in err
    assert snapshot(tmp_path) == before


def test_an_existing_copy_is_refused_without_force_and_replaced_with_it(tmp_path, capsys,
                                                                        monkeypatch):
    import muscleopt.cohort.cache

    top, included = two_files(tmp_path)
    copy = tmp_path / "parts" / "arm_opt_muscles.xml"
    copy.write_bytes(b"someone's file")
    before = snapshot(tmp_path)
    args = ["scale", top, top, "-o", tmp_path / "arm_opt.xml", "--n-eval", "3", "-q"]
    with monkeypatch.context() as patch:  # refused before the fit
        patch.setattr(muscleopt.cohort.cache, "cached_plan", lambda *a, **k: pytest.fail("fitted"))
        code, _, err = run_cli(capsys, *args)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "arm_opt_muscles.xml" in err and "exists" in err
    assert snapshot(tmp_path) == before  # nothing written, not even the top level
    code, _, err = run_cli(capsys, *args, "--force")
    assert code == 0, err
    assert LENGTHRANGE.sub(b"", copy.read_bytes()) == LENGTHRANGE.sub(b"", included.read_bytes())


def test_myosuite_elbow_scales_onto_itself_with_its_muscles_included(tmp_path, capsys):
    from muscleopt.mapping.scale import scale

    source = myo_sim_model(ELBOW)
    models = tmp_path / "models"
    shutil.copytree(source.parent, models / "legacy" / "elbow")
    for shared in ("meshes", "textures", "scene"):  # meshdir="../../meshes", and so on
        os.symlink(source.parents[2] / shared, models / shared)
    target = models / ELBOW
    before = snapshot(models / "legacy")
    output = target.with_name("elbow_opt.xml")
    code, _, err = run_cli(capsys, "scale", target, target, "-o", output, "--n-eval", "3", "-q")
    assert code == 0, err
    after = snapshot(models / "legacy")
    assert set(after) - set(before) == {
        "elbow/elbow_opt.xml", "elbow/assets/elbow_opt_myoelbow_2dof6muscles_body.xml"}
    assert all(after[name] == data for name, data in before.items())
    original = target.parent / "assets" / "myoelbow_2dof6muscles_body.xml"
    copy = original.with_name("elbow_opt_" + original.name)
    assert LENGTHRANGE.sub(b"", copy.read_bytes()) == LENGTHRANGE.sub(b"", original.read_bytes())
    assert copy.read_bytes() != original.read_bytes()
    assert_lengthranges_are_the_fit(output, scale(target, target, n_eval=3))


def test_includes_resolve_from_the_top_level_folder_first_as_in_mujoco(tmp_path, capsys):
    """parts/body.xml includes "muscles.xml": MuJoCo takes the one beside the
    top-level file over the one beside parts/body.xml (checked with MuJoCo
    3.x), so that one is copied, and the redirect finds its copy the same way."""
    from muscleopt.mapping.scale import scale

    top, decoy = two_files(tmp_path)
    included = tmp_path / "muscles.xml"
    included.write_bytes(decoy.read_bytes())
    decoy.write_text(decoy.read_text().replace('lengthrange="0.28 0.42"', 'lengthrange="0.2 0.5"'))
    (tmp_path / "parts" / "body.xml").write_text('<mujoco><include file="muscles.xml"/></mujoco>')
    top.write_text(top.read_text().replace("parts/muscles.xml", "parts/body.xml"))
    loaded = mujoco.MjModel.from_xml_path(str(top))
    assert loaded.actuator_lengthrange[loaded.actuator("flexor").id][0] == pytest.approx(0.28)
    before = snapshot(tmp_path)
    output = tmp_path / "out.xml"
    code, _, err = run_cli(capsys, "scale", top, top, "-o", output, "--n-eval", "3", "-q")
    assert code == 0, err
    assert set(snapshot(tmp_path)) - set(before) == {"out.xml", "parts/out_body.xml",
                                                     "out_muscles.xml"}
    assert_lengthranges_are_the_fit(output, scale(top, top, n_eval=3))


def test_a_copy_of_a_file_outside_the_targets_folder_goes_next_to_the_output(tmp_path, capsys):
    """An absolute include (e.g. into an installed package): the copy is
    written next to the output, never into the other folder."""
    from muscleopt.mapping.scale import scale

    (tmp_path / "model").mkdir()
    top, included = two_files(tmp_path / "model")
    shared = tmp_path / "package"
    shared.mkdir()
    included = included.rename(shared / "muscles.xml")
    top.write_text(top.read_text().replace('"parts/muscles.xml"', f'"{included}"'))
    before = snapshot(tmp_path)
    output = top.with_name("out.xml")
    code, _, err = run_cli(capsys, "scale", top, top, "-o", output, "--n-eval", "3", "-q")
    assert code == 0, err
    after = snapshot(tmp_path)
    assert set(after) - set(before) == {"model/out.xml", "model/out_muscles.xml"}
    assert output.read_bytes() == top.read_bytes().replace(str(included).encode(),
                                                           b"out_muscles.xml")
    assert LENGTHRANGE.sub(b"", after["model/out_muscles.xml"]) == \
        LENGTHRANGE.sub(b"", included.read_bytes())
    assert_lengthranges_are_the_fit(output, scale(top, top, n_eval=3))
    # Its own include, found beside it only, would be lost in the copy: refused in one line.
    (shared / "more.xml").write_text("<mujoco><worldbody/></mujoco>")
    included.write_text(included.read_text().replace("<!-- the muscles -->",
                                                     '<include file="more.xml"/>'))
    before = snapshot(tmp_path)
    code, _, err = run_cli(capsys, "scale", top, top, "-o", top.with_name("again.xml"),
                           "--n-eval", "3")
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "more.xml relative to its own folder" in err
    assert snapshot(tmp_path) == before
