"""ScaleSettings: every value checked in one place, said in each front end's words."""
from __future__ import annotations

import math

import pytest

from muscleopt.cli import entry
from muscleopt.errors import UserError
from muscleopt.mapping.setup import read_setup
from muscleopt.mapping.scale import plan_reference
from muscleopt.mapping.settings import ScaleSettings, SettingError, pattern_list, resolve_settings
from conftest import SAMPLE_MODELS

LEG = SAMPLE_MODELS / "leg_reference.osim"


@pytest.mark.parametrize("field, value", [
    ("n_eval", 1), ("n_eval", 2.5), ("n_eval", True), ("n_eval", "10"), ("n_eval", -3),
    ("min_increment", 0.0), ("min_increment", -0.1), ("min_increment", math.nan),
    ("min_increment", math.inf), ("activation", 0.0), ("activation", 1.5), ("activation", -1),
    ("activation", math.nan), ("fiber_range", (1.5, 0.5)), ("fiber_range", (0, 1)),
    ("fiber_range", (0.5, math.inf)), ("fiber_range", (0.5,)), ("muscles", [3]),
    ("sampling", "random"), ("sampling", None), ("max_poses", 1), ("max_poses", 2.0),
    ("max_poses", True),
])
def test_invalid_settings_name_their_field(field, value):
    with pytest.raises(SettingError) as raised:
        ScaleSettings(**{field: value})
    assert raised.value.field == field
    assert str(raised.value).startswith(f"{field} must be ")


def test_settings_are_normalized():
    settings = ScaleSettings(n_eval=4, activation=1, muscles="soleus_r",
                             coordinates=["ALL"], fiber_range=[0.5, 1.5])
    assert settings.muscles == ("soleus_r",) and settings.coordinates is None
    assert settings.fiber_range == (0.5, 1.5) and isinstance(settings.activation, float)
    assert resolve_settings(settings, {"n_eval": 7}).n_eval == 7
    assert resolve_settings(None, {}) == ScaleSettings()
    assert pattern_list(["a,b", " c ", ""]) == ("a", "b", "c") and pattern_list([]) is None
    with pytest.raises(TypeError, match="unknown scale settings: n_evals"):
        resolve_settings(None, {"n_evals": 3})


def test_library_validates_before_reading_the_model(tmp_path):
    # The settings fail first: the missing model file is never reached.
    with pytest.raises(SettingError, match="n_eval must be an integer of at least 2, got 1"):
        plan_reference(tmp_path / "missing.osim", n_eval=1)


@pytest.mark.parametrize("option, value, message", [
    ("--n-eval", "1", "--n-eval must be an integer of at least 2, got 1"),
    ("--min-increment", "-5", "--min-increment must be a positive, finite angle, got -5.0"),
    ("--min-increment", "nan", "--min-increment must be a positive, finite angle, got nan"),
    ("--activation", "nan", "--activation must be a number in (0, 1], got nan"),
    ("--activation", "2", "--activation must be a number in (0, 1], got 2.0"),
    ("--fiber-range", "1.5,0.5", "--fiber-range must be two finite numbers 0 < LO < HI"),
    ("--max-poses", "1", "--max-poses must be an integer of at least 2, got 1"),
])
def test_cli_says_setting_errors_as_its_options(tmp_path, capsys, option, value, message):
    code = entry(["scale", str(LEG), str(LEG), "-o", str(tmp_path / "out.osim"), option, value])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "out.osim").exists()


def test_setup_file_says_setting_errors_as_its_elements(tmp_path):
    setup = tmp_path / "setup.xml"
    setup.write_text("<OpenSimDocument>\n<MuscleOptimizeTool>\n<model>t.osim</model>\n"
                     "<reference_model>r.osim</reference_model>\n<MuscleOptimizer>\n"
                     "<n_evaluation_points>10</n_evaluation_points>\n"
                     "<min_degrees_increment>nan</min_degrees_increment>\n"
                     "</MuscleOptimizer>\n</MuscleOptimizeTool>\n</OpenSimDocument>\n")
    with pytest.raises(UserError) as raised:
        read_setup(setup)
    assert str(raised.value) == (f"{setup}:7: <min_degrees_increment> must be a positive, "
                                 "finite angle, got nan")
