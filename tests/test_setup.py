"""The OpenSim MuscleOptimizer plugin's setup file: run it, write it."""
from __future__ import annotations

import math

import pandas as pd
import pytest

from conftest import SAMPLE_MODELS, shared_model
from muscleopt.cli import entry
from muscleopt.io import read_osim
from muscleopt.mapping.setup import read_setup

SETUP = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="30000">
\t<MuscleOptimizeTool name="subject_optimized">
\t\t<model>{target}</model>
\t\t<reference_model>{reference}</reference_model>
\t\t<MuscleOptimizer>
\t\t\t<apply>true</apply>
\t\t\t<coordinates />
\t\t\t<muscles> soleus_r tib_ant_r </muscles>
\t\t\t<n_evaluation_points>4</n_evaluation_points>
\t\t\t<min_degrees_increment>5</min_degrees_increment>
\t\t\t<output_model_file>out/optimized.osim</output_model_file>
\t\t</MuscleOptimizer>
\t</MuscleOptimizeTool>
</OpenSimDocument>
"""


def _setup(tmp_path):
    folder = tmp_path / "models"
    folder.mkdir()
    (tmp_path / "out").mkdir()
    for name in ("gait10dof18musc.osim", "gait10dof18musc_subject01.osim"):
        (folder / name).write_bytes(shared_model(f"opensim-models/{name}").read_bytes())
    setup = tmp_path / "setup.xml"
    setup.write_text(SETUP.format(target="models/gait10dof18musc_subject01.osim",
                                  reference="models/gait10dof18musc.osim"))
    return setup


def test_read_setup_resolves_paths_relative_to_the_file(tmp_path):
    setup_file = read_setup(_setup(tmp_path))
    assert setup_file.model == tmp_path / "models" / "gait10dof18musc_subject01.osim"
    assert setup_file.reference_model == tmp_path / "models" / "gait10dof18musc.osim"
    assert setup_file.settings.muscles == ("soleus_r", "tib_ant_r")
    assert setup_file.settings.coordinates is None  # empty means all
    assert setup_file.settings.n_eval == 4
    assert setup_file.settings.min_increment == pytest.approx(math.radians(5))
    assert setup_file.output_model_file == tmp_path / "out" / "optimized.osim"


def test_run_setup_equals_scale_with_the_same_options(tmp_path, capsys):
    setup = _setup(tmp_path)
    assert entry(["-q", "run", str(setup)]) == 0, capsys.readouterr().err
    written = read_osim(tmp_path / "out" / "optimized.osim")
    from muscleopt.mapping.scale import scale
    expected = scale(tmp_path / "models" / "gait10dof18musc.osim",
                     tmp_path / "models" / "gait10dof18musc_subject01.osim", n_eval=4,
                     min_increment=math.radians(5), muscles=["soleus_r", "tib_ant_r"])
    for muscle in expected.optimized:
        assert written.muscles[muscle.muscle].optimal_fiber_length == pytest.approx(
            muscle.optimal_fiber_length, rel=1e-14)
        assert written.muscles[muscle.muscle].tendon_slack_length == pytest.approx(
            muscle.tendon_slack_length, rel=1e-14)
    untouched = read_osim(tmp_path / "models" / "gait10dof18musc_subject01.osim")
    assert written.muscles["vasti_r"].optimal_fiber_length == \
        untouched.muscles["vasti_r"].optimal_fiber_length


def test_write_setup_round_trips(tmp_path, capsys):
    reference = shared_model("opensim-models/gait10dof18musc.osim")
    target = shared_model("opensim-models/gait10dof18musc_subject01.osim")
    setup, output = tmp_path / "written_setup.xml", tmp_path / "opt.osim"
    code = entry(["-q", "scale", str(reference), str(target), "-o", str(output), "--n-eval", "3",
                  "--muscles", "soleus_r", "--min-increment", "4", "--write-setup", str(setup)])
    assert code == 0, capsys.readouterr().err
    setup_file = read_setup(setup)
    assert setup_file.model.resolve() == target.resolve()
    assert setup_file.reference_model.resolve() == reference.resolve()
    assert setup_file.output_model_file.resolve() == output.resolve()
    assert setup_file.settings.muscles == ("soleus_r",) and setup_file.settings.n_eval == 3
    assert setup_file.settings.min_increment == pytest.approx(math.radians(4))


def test_setup_without_model_is_one_clear_line(tmp_path, capsys):
    setup = tmp_path / "bad.xml"
    setup.write_text("<OpenSimDocument><MuscleOptimizeTool><reference_model>x.osim"
                     "</reference_model></MuscleOptimizeTool></OpenSimDocument>")
    assert entry(["run", str(setup)]) == 2
    err = capsys.readouterr().err
    assert "<model> is missing" in err and "bad.xml:1" in err and len(err.splitlines()) == 1


LEG_REFERENCE = SAMPLE_MODELS / "leg_reference.osim"
LEG_TARGET = SAMPLE_MODELS / "leg_target.osim"


@pytest.mark.parametrize("options, sampling, max_poses, designs", [
    (["--sampling", "sobol", "--max-poses", "256"], "sobol", 256, {"sobol"}),
    (["--sampling", "grid", "--max-poses", "20000"], "grid", 20000, {"grid"}),
    # auto: the 3- and 4-coordinate groups (5^3, 5^4 poses) are over the budget, go Sobol
    (["--n-eval", "5", "--max-poses", "100"], "auto", 100, {"grid", "sobol"}),
    # the other settings a setup holds: activation, fiber range, increment, muscles, coordinates
    (["--n-eval", "4", "--activation", "0.3", "--fiber-range", "0.6,1.4", "--min-increment", "7",
      "--muscles", "glut*,soleus_r", "--coordinates", "hip_*,ankle_angle_r"], "auto", 65536,
     {"grid"}),
])
def test_write_setup_records_the_pose_design_and_run_reproduces_scale(tmp_path, capsys, options,
                                                                      sampling, max_poses,
                                                                      designs):
    """`scale --write-setup` records --sampling and --max-poses; `run` of that
    setup writes the same model and report as the scale run did."""
    folder = tmp_path / "models"
    folder.mkdir()
    reference, target = folder / "reference.osim", folder / "target.osim"
    reference.write_bytes(LEG_REFERENCE.read_bytes())
    target.write_bytes(LEG_TARGET.read_bytes())
    setup, output = tmp_path / "setup.xml", tmp_path / "opt.osim"
    code = entry(["-q", "scale", str(reference), str(target), "-o", str(output), "--report",
                  str(tmp_path / "scale.csv"), "--write-setup", str(setup), "--no-cache",
                  *options])
    assert code == 0, capsys.readouterr().err
    settings = read_setup(setup).settings
    assert (settings.sampling, settings.max_poses) == (sampling, max_poses)
    scaled, report = output.read_bytes(), (tmp_path / "scale.csv").read_text()
    assert set(pd.read_csv(tmp_path / "scale.csv").sampling) == designs
    output.unlink()
    code = entry(["-q", "run", str(setup), "--report", str(tmp_path / "run.csv")])
    assert code == 0, capsys.readouterr().err
    assert output.read_bytes() == scaled
    assert (tmp_path / "run.csv").read_text() == report


def test_a_setup_without_the_pose_design_runs_the_defaults(tmp_path):
    path = tmp_path / "setup.xml"
    path.write_text(SETUP.format(target="t.osim", reference="r.osim"))
    settings = read_setup(path).settings
    assert (settings.sampling, settings.max_poses) == ("auto", 65536)
    assert (settings.activation, settings.fiber_range) == (1.0, None)


def test_a_setup_has_an_element_for_every_setting():
    """A setting added to ScaleSettings must be given an element (else
    --write-setup would drop it and `run` would not reproduce `scale`)."""
    from muscleopt.mapping.setup import ELEMENTS
    from muscleopt.mapping.settings import ScaleSettings

    assert set(ELEMENTS) == set(ScaleSettings.names())


@pytest.mark.parametrize("element, message", [
    ("<sampling>random</sampling>", "setup.xml:12: <sampling> must be one of auto, grid, sobol"),
    ("<max_poses>1e6</max_poses>", "setup.xml:12: <max_poses> '1e6' is not a whole number"),
    ("<max_poses>1</max_poses>", "setup.xml:12: <max_poses> must be an integer of at least 2"),
    ("<activation>0</activation>", "setup.xml:12: <activation> must be a number in (0, 1]"),
    ("<activation>full</activation>", "setup.xml:12: <activation> 'full' is not 1 number"),
    ("<fiber_range>1.5</fiber_range>", "setup.xml:12: <fiber_range> '1.5' is not 2 numbers"),
    ("<fiber_range>1.5 0.5</fiber_range>",
     "setup.xml:12: <fiber_range> must be two finite numbers 0 < LO < HI"),
])
def test_a_bad_muscleopt_setting_in_a_setup_is_one_line(tmp_path, capsys, element, message):
    path = tmp_path / "setup.xml"
    (tmp_path / "out").mkdir()
    path.write_text(SETUP.format(target="t.osim", reference="r.osim").replace(
        "\t\t\t<output_model_file>", f"\t\t\t{element}\n\t\t\t<output_model_file>"))
    assert entry(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.splitlines()) == 1, err


def test_the_typed_child_readers_say_one_thing_the_same_way():
    """muscleopt.io.xml's child readers: one wording for every setup and force
    file, located at the child's line (the element's when it is absent)."""
    from lxml import etree

    from muscleopt.errors import ModelError
    from muscleopt.io.xml import child_flag, child_integer, child_number, child_numbers

    root = etree.fromstring(b"<A name='a'>\n<n>1.5</n>\n<i>7</i>\n<v>1 2 inf</v>\n<f>TRUE</f>\n"
                            b"<bad>x</bad>\n</A>")
    assert child_number(root, "n", None) == 1.5 and child_number(root, "missing", 3.0) == 3.0
    assert child_integer(root, "i", None) == 7 and child_flag(root, "f", False) is True
    assert child_numbers(root, "v", 3, None) == (1.0, 2.0, float("inf"))
    cases = [(lambda: child_number(root, "bad", 0, "f.xml", "a"), "f.xml:6: a: <bad> 'x' is not a number"),
             (lambda: child_integer(root, "n", 0, "f.xml"), "f.xml:2: <n> '1.5' is not a whole number"),
             (lambda: child_flag(root, "bad", 0, "f.xml"), "f.xml:6: <bad> 'x' is not true or false"),
             (lambda: child_numbers(root, "v", 3, None, "f.xml", finite=True),
              "f.xml:4: <v> '1 2 inf' is not 3 finite numbers"),
             (lambda: child_numbers(root, "n", 2, None, "f.xml"), "f.xml:2: <n> '1.5' is not 2 numbers")]
    for read, message in cases:
        with pytest.raises(ModelError) as error:
            read()
        assert str(error.value) == message
