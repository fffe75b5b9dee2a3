"""Every option and warning of ``scale`` on the shipped sample models (no
../shared needed): the grid, the pose filters, the activation, the muscle and
coordinate patterns, the warnings, the written model and the CLI. Expected
values are computed here independently of mapping/ (grids by hand, equilibria
through ``muscleopt sample``'s path, counts with numpy). Units: metres,
radians (degrees where the CLI takes them)."""
from __future__ import annotations

import itertools
import json
import math
import re

import numpy as np
import pandas as pd
import pytest

from conftest import SAMPLE_MODELS, run_cli as run
from muscleopt.errors import UserError
from muscleopt.io import read_osim
from muscleopt.mapping import scale as scale_module
from muscleopt.mapping.fit import fit_parameters
from muscleopt.mapping.scale import plan_reference, scale
from muscleopt.mechanics import equilibrate
from muscleopt.mapping.sample import sample_model

REFERENCE = SAMPLE_MODELS / "leg_reference.osim"
TARGET = SAMPLE_MODELS / "leg_target.osim"
HIP = ("hip_flexion_r", "hip_adduction_r", "hip_rotation_r")
# What each muscle of the sample leg crosses (make_sample_models.py), distal joints first.
SPANS = {
    "glut_med_r": HIP, "glut_max_r": HIP, "iliopsoas_r": HIP, "add_long_r": HIP,
    "semimem_r": ("knee_angle_r",) + HIP, "bifemlh_r": ("knee_angle_r",) + HIP,
    "rect_fem_r": ("knee_angle_r",) + HIP,
    "vas_lat_r": ("knee_angle_r",), "vas_int_r": ("knee_angle_r",),
    "med_gas_r": ("ankle_angle_r", "knee_angle_r"), "lat_gas_r": ("ankle_angle_r", "knee_angle_r"),
    "soleus_r": ("ankle_angle_r",), "tib_ant_r": ("ankle_angle_r",),
}
# The sample leg's ranges (degrees), as written by make_sample_models.py.
RANGES_DEGREES = {"hip_flexion_r": (-30, 120), "hip_adduction_r": (-50, 30),
                  "hip_rotation_r": (-45, 45), "knee_angle_r": (-120, 10),
                  "ankle_angle_r": (-40, 30)}
VALUE = r"[-+0-9.eE]+"


@pytest.fixture(scope="module")
def baseline():
    return scale(REFERENCE, TARGET, n_eval=4)


def _poses(coordinates, per_coordinate):
    """The full-factorial grid, first coordinate slowest, as a pose table."""
    rows = list(itertools.product(*(per_coordinate[c] for c in coordinates)))
    return pd.DataFrame(rows, columns=list(coordinates))


def _even(coordinates, n):
    return {c: np.linspace(*np.radians(RANGES_DEGREES[c]), n) for c in coordinates}


def _equilibria(model_path, muscle, coordinates, per_coordinate, activation=1.0):
    """The reference's equilibrium over the grid through ``muscleopt sample``."""
    table = sample_model(read_osim(model_path), _poses(coordinates, per_coordinate), activation,
                         [muscle])
    return table[table.muscle == muscle].reset_index(drop=True)


def _copy(tmp_path, source, name, edit):
    text = source.read_text()
    changed = edit(text)
    assert changed != text, "the edit must change the model"
    path = tmp_path / name
    path.write_text(changed)
    return path


def test_spanned_coordinates_and_grid_size_is_n_to_the_k(baseline):
    for n in (3, 4):
        result = baseline if n == 4 else scale(REFERENCE, TARGET, n_eval=n)
        assert [m.muscle for m in result.muscles] == list(SPANS)
        for muscle in result.muscles:
            assert muscle.coordinates == SPANS[muscle.muscle]
            assert muscle.poses_sampled == n ** len(SPANS[muscle.muscle]), muscle.muscle
            assert muscle.status == "optimized"
    # Each distinct coordinate set is sampled once per side.
    sizes = {m.coordinates: m.poses_sampled for m in baseline.muscles}
    assert baseline.poses_evaluated == 2 * sum(sizes.values())


def test_min_increment_takes_fewer_points_on_small_ranges():
    # 25 degrees apart at least: hip flexion (150 deg) keeps 7 points, adduction (80) 4,
    # rotation (90) 4, knee (130) 6, ankle (70) 3; n_eval = 7 caps nothing here but flexion.
    result = scale(REFERENCE, TARGET, n_eval=7, min_increment=math.radians(25))
    points = {"hip_flexion_r": 7, "hip_adduction_r": 4, "hip_rotation_r": 4,
              "knee_angle_r": 6, "ankle_angle_r": 3}
    for muscle in result.muscles:
        assert muscle.poses_sampled == math.prod(points[c] for c in muscle.coordinates), \
            muscle.muscle
    plan = plan_reference(REFERENCE, n_eval=7, min_increment=math.radians(25))
    knee = plan.designs[("knee_angle_r",)].values[0]
    np.testing.assert_allclose(np.degrees(knee), [-120, -94, -68, -42, -16, 10], atol=1e-12)


def test_fiber_range_drops_exactly_the_poses_outside_it():
    low, high = 0.7, 1.3
    plain = scale(REFERENCE, TARGET, n_eval=5)
    ranged = scale(REFERENCE, TARGET, n_eval=5, fiber_range=(low, high))
    dropped_somewhere = False
    for before, after in zip(plain.muscles, ranged.muscles):
        coordinates = SPANS[before.muscle]
        state = _equilibria(REFERENCE, before.muscle, coordinates, _even(coordinates, 5))
        fiber = state.normalized_fiber_length.to_numpy()
        kept = state.converged.to_numpy() & (fiber > 0.5)
        assert before.poses_used == np.count_nonzero(kept), before.muscle
        outside = np.count_nonzero(kept & ((fiber < low) | (fiber > high)))
        assert after.poses_used == before.poses_used - outside, before.muscle
        dropped_somewhere |= outside > 0
        if outside:
            assert after.optimal_fiber_length != before.optimal_fiber_length
    assert dropped_somewhere


def test_the_pennation_limit_raises_the_lowest_fiber_length(tmp_path):
    """Poses are kept only with a normalized fiber length above
    max(0.5, sin(alpha_o) / sin(acos 0.1)): 0.56749 for alpha_o = 0.6 rad, where
    Thelen's fiber floor holds the shortest fibers (a longer tendon makes more)."""
    def more_pennate(text):
        start = text.index('<Thelen2003Muscle name="glut_med_r">')
        head, tail = text[:start], text[start:]
        tail = tail.replace("<pennation_angle_at_optimal>0.14<", "<pennation_angle_at_optimal>0.6<", 1)
        tail = tail.replace("<tendon_slack_length>0.047<", "<tendon_slack_length>0.07<", 1)
        return head + tail
    reference = _copy(tmp_path, REFERENCE, "pennate.osim", more_pennate)
    lowest = math.sin(0.6) / math.sin(math.acos(0.1))
    assert lowest == pytest.approx(0.567487, abs=1e-6)
    result = scale(reference, TARGET, n_eval=5, muscles=["glut_med_r"])
    state = _equilibria(reference, "glut_med_r", HIP, _even(HIP, 5))
    fiber = state.normalized_fiber_length.to_numpy()
    expected = np.count_nonzero(state.converged.to_numpy() & (fiber > lowest))
    assert expected < np.count_nonzero(fiber > 0.5)  # the limit matters here
    assert result.muscles[0].poses_used == expected


def test_activation_changes_the_equilibria_and_the_result():
    activation = 0.2
    plan = plan_reference(REFERENCE, n_eval=5, activation=activation)
    full = scale(REFERENCE, TARGET, n_eval=5)
    low = scale(REFERENCE, TARGET, n_eval=5, activation=activation)
    reference = read_osim(REFERENCE)
    for name in ("vas_lat_r", "med_gas_r", "semimem_r", "tib_ant_r"):
        coordinates = SPANS[name]
        lengths = _equilibria(REFERENCE, name, coordinates, _even(coordinates, 5)).mtl.to_numpy()
        expected = equilibrate(reference.muscles[name], lengths, activation)
        at_full = equilibrate(reference.muscles[name], lengths, 1.0)
        sampled = plan.samples[name]
        np.testing.assert_allclose(sampled.normalized_fiber_length,
                                   expected.normalized_fiber_length, rtol=1e-12, err_msg=name)
        np.testing.assert_allclose(sampled.tendon_length, expected.tendon_length, rtol=1e-12)
        # A lower activation stretches the tendon less: longer fibers in every pose.
        assert np.all(expected.normalized_fiber_length > at_full.normalized_fiber_length), name
        by_name = {m.muscle: m for m in low.muscles}
        assert by_name[name].optimal_fiber_length != \
            next(m for m in full.muscles if m.muscle == name).optimal_fiber_length
    assert low.settings.activation == activation


def test_muscle_and_coordinate_patterns():
    result = scale(REFERENCE, TARGET, n_eval=3, muscles=["*_gas_r", "soleus_r"])
    assert [m.muscle for m in result.muscles] == ["med_gas_r", "lat_gas_r", "soleus_r"]
    result = scale(REFERENCE, TARGET, n_eval=3, coordinates=["knee_*"])
    by_name = {m.muscle: m for m in result.muscles}
    assert by_name["med_gas_r"].coordinates == ("knee_angle_r",)
    assert by_name["med_gas_r"].poses_sampled == 3
    assert by_name["semimem_r"].coordinates == ("knee_angle_r",)
    assert by_name["soleus_r"].status == "skipped"
    assert "ankle_angle_r: not among the requested coordinates" in by_name["soleus_r"].reason
    assert by_name["glut_med_r"].status == "skipped"
    with pytest.raises(UserError, match="'nothing_like_this\\*' matches nothing"):
        scale(REFERENCE, TARGET, muscles=["nothing_like_this*"])
    with pytest.raises(UserError, match="coordinate 'elbow' matches nothing"):
        scale(REFERENCE, TARGET, coordinates=["elbow"])


def test_sample_chooses_muscles_by_the_same_patterns():
    model = read_osim(REFERENCE)
    table = sample_model(model, pd.DataFrame({"knee_angle_r": [0.0, -1.0]}), muscles=["*_gas_r"])
    assert list(table.muscle) == ["med_gas_r", "lat_gas_r"] * 2
    with pytest.raises(UserError, match=f"muscle 'x\\*' matches nothing in {re.escape(model.file)}"):
        sample_model(model, pd.DataFrame({"knee_angle_r": [0.0]}), muscles=["x*"])


def _changed_knee_range(text):
    return text.replace("<range>-2.0943951023931953 0.17453292519943295</range>",
                        "<range>-2 0.2</range>", 1)


def test_a_target_range_that_differs_is_a_warning_on_the_muscles_crossing_it(tmp_path):
    target = _copy(tmp_path, TARGET, "knee_range.osim", _changed_knee_range)
    result = scale(REFERENCE, target, n_eval=3)
    expected = ("knee_angle_r: target range [-2, 0.2] differs from the reference's "
                "[-2.0944, 0.174533]; the reference's is sampled")
    for muscle in result.muscles:
        if "knee_angle_r" in muscle.coordinates:
            assert muscle.warnings == (expected,), muscle.muscle
        else:
            assert muscle.warnings == (), muscle.muscle


def test_poses_without_a_target_length_are_dropped_with_a_warning(monkeypatch, baseline):
    """The target's path has no length (NaN, as OpenSim's WrapEllipsoid gives
    for some constrained wraps) at chosen poses of vas_lat_r and semimem_r."""
    chosen = {"vas_lat_r": [0, 2, 3], "semimem_r": list(range(0, 256, 7))}
    original = scale_module.design_lengths
    target_file = str(TARGET)

    def with_holes(skeleton, grid, names, *args, **kwargs):
        lengths = original(skeleton, grid, names, *args, **kwargs)
        if skeleton.model.file == target_file:
            for name, poses in chosen.items():
                if name in lengths:
                    lengths[name] = lengths[name].copy()
                    lengths[name][poses] = np.nan
        return lengths

    monkeypatch.setattr(scale_module, "design_lengths", with_holes)
    result = scale(REFERENCE, TARGET, n_eval=4)
    plan = plan_reference(REFERENCE, n_eval=4)
    before = {m.muscle: m for m in baseline.muscles}
    for muscle in result.muscles:
        if muscle.muscle not in chosen:
            assert muscle.warnings == () and muscle.poses_used == before[muscle.muscle].poses_used
            assert muscle.optimal_fiber_length == before[muscle.muscle].optimal_fiber_length
            continue
        used = plan.samples[muscle.muscle].used
        holes = np.zeros_like(used)
        holes[chosen[muscle.muscle]] = True
        lost = int(np.count_nonzero(used & holes))
        assert lost > 0
        assert muscle.poses_used == before[muscle.muscle].poses_used - lost
        assert muscle.warnings == (f"{lost} poses where the target's path has no length were "
                                   "dropped",)
        assert np.isfinite(muscle.optimal_fiber_length)
        assert muscle.optimal_fiber_length != before[muscle.muscle].optimal_fiber_length


def test_a_target_path_without_length_in_every_pose_is_the_reason_given(monkeypatch):
    """When the target's path has no length in (nearly) every pose the
    reference keeps, the muscle is skipped for that reason, not for the
    reference's fiber-length rule (which kept plenty of poses)."""
    original = scale_module.design_lengths
    target_file = str(TARGET)

    def without_length(skeleton, grid, names, *args, **kwargs):
        lengths = original(skeleton, grid, names, *args, **kwargs)
        if skeleton.model.file == target_file and "vas_lat_r" in lengths:
            lengths["vas_lat_r"] = lengths["vas_lat_r"].copy()
            lengths["vas_lat_r"][1:] = np.nan  # one pose left
        return lengths

    monkeypatch.setattr(scale_module, "design_lengths", without_length)
    muscle = {m.muscle: m for m in scale(REFERENCE, TARGET, n_eval=4).muscles}["vas_lat_r"]
    assert muscle.status == "skipped" and muscle.poses_used == 1
    assert muscle.reason == ("only 1 of the 4 poses the reference keeps has a length of the "
                             "target's path"), muscle.reason


def test_poses_without_an_equilibrium_are_dropped_with_a_warning(monkeypatch, baseline):
    """The equilibrium solver finds no equilibrium (converged False) at chosen
    poses of the reference's soleus_r: they leave the fit, with a warning."""
    import dataclasses
    import muscleopt.mechanics

    original = muscleopt.mechanics.equilibrate
    failing = [0, 3]

    def failing_soleus(muscle, length, *args, **kwargs):
        result = original(muscle, length, *args, **kwargs)
        if muscle.name != "soleus_r":
            return result
        converged = np.array(result.converged, dtype=bool)
        converged[failing] = False
        return dataclasses.replace(result, converged=converged)

    monkeypatch.setattr(muscleopt.mechanics, "equilibrate", failing_soleus)
    result = scale(REFERENCE, TARGET, n_eval=4)
    before = {m.muscle: m for m in baseline.muscles}
    for muscle in result.muscles:
        if muscle.muscle != "soleus_r":
            assert muscle.warnings == () and muscle.poses_used == before[muscle.muscle].poses_used
            continue
        assert before["soleus_r"].poses_used == 4  # every pose was used before
        assert muscle.poses_used == 2
        assert muscle.warnings == ("2 poses without an equilibrium were dropped",)
        assert muscle.optimal_fiber_length != before["soleus_r"].optimal_fiber_length


def test_an_ill_conditioned_system_is_a_warning(tmp_path):
    """Over a knee range of 0.1 microradian the columns of the system hardly
    change: the condition number explodes."""
    tiny = "<range>-1e-07 0</range>"

    def tiny_knee(text):
        return text.replace("<range>-2.0943951023931953 0.17453292519943295</range>", tiny, 1)
    reference = _copy(tmp_path, REFERENCE, "tiny_reference.osim", tiny_knee)
    target = _copy(tmp_path, TARGET, "tiny_target.osim", tiny_knee)
    result = scale(reference, target, n_eval=5, muscles=["vas_lat_r", "soleus_r"])
    vasti, soleus = result.muscles
    assert vasti.coordinates == ("knee_angle_r",)
    assert vasti.fit.condition_number > 1e8
    assert f"the system is ill-conditioned (condition number {vasti.fit.condition_number:.3g})" \
        in vasti.warnings
    assert soleus.fit.condition_number < 1e3 and soleus.warnings == ()


def test_a_muscle_type_that_differs_is_a_warning(tmp_path):
    def thelen_tibialis(text):
        start = text.index('<Millard2012EquilibriumMuscle name="tib_ant_r">')
        end = text.index("</Millard2012EquilibriumMuscle>", start) + len(
            "</Millard2012EquilibriumMuscle>")
        element = text[start:end].replace("Millard2012EquilibriumMuscle", "Thelen2003Muscle")
        return text[:start] + element + text[end:]
    target = _copy(tmp_path, TARGET, "thelen_tibialis.osim", thelen_tibialis)
    result = scale(REFERENCE, target, n_eval=3, muscles=["tib_ant_r", "soleus_r"])
    soleus, tibialis = result.muscles
    assert tibialis.type == "Thelen2003Muscle"
    assert tibialis.warnings == ("the target's muscle type Thelen2003Muscle differs from the "
                                 "reference's Millard2012EquilibriumMuscle: the target's own "
                                 "model splits its length",)
    assert tibialis.split == "target" and soleus.split == "reference"
    assert tibialis.status == "optimized" and soleus.warnings == ()


def test_no_positive_solution_is_skipped_and_keeps_its_fit(monkeypatch):
    def negative(*args, **options):
        fit = fit_parameters(*args, **options)
        return type(fit)(fit.optimal_fiber_length, -0.01, "tendon_fraction", "constructed",
                         fit.sum_of_squares, fit.rmse, fit.condition_number, fit.attempts)
    monkeypatch.setattr(scale_module, "fit_parameters", negative)
    result = scale(REFERENCE, TARGET, n_eval=3, muscles=["soleus_r"])
    soleus = result.muscles[0]
    assert soleus.status == "skipped" and soleus.reason == "no positive solution (constructed)"
    assert soleus.fit.tendon_slack_length == -0.01 and soleus.method == "tendon_fraction"
    assert soleus.optimal_fiber_length == 0.05 and soleus.tendon_slack_length == 0.233
    row = result.report().iloc[0]
    assert row.status == "skipped" and row.method == "tendon_fraction"
    assert row.rmse_mm == pytest.approx(1000 * soleus.fit.rmse)
    assert row.condition_number == soleus.fit.condition_number
    assert result.parameters() == {}
    assert result.model_bytes() == TARGET.read_bytes()


def test_model_bytes_change_only_the_new_values(tmp_path, baseline):
    data = baseline.model_bytes()
    original = TARGET.read_bytes()
    written = tmp_path / "written.osim"
    written.write_bytes(data)
    after = read_osim(written)
    for muscle in baseline.muscles:
        assert after.muscles[muscle.muscle].optimal_fiber_length == muscle.optimal_fiber_length
        assert after.muscles[muscle.muscle].tendon_slack_length == muscle.tendon_slack_length
        assert muscle.optimal_fiber_length != muscle.target_optimal_fiber_length_before
    # Blank out the two values everywhere: then the files are the same, byte for byte.
    pattern = rb"<(optimal_fiber_length|tendon_slack_length)>[^<]*<"
    assert re.sub(pattern, rb"<\1>?<", data) == re.sub(pattern, rb"<\1>?<", original)
    new, old = ([m.group(0) for m in re.finditer(pattern, text)] for text in (data, original))
    assert len(old) == len(new) == 2 * 13
    assert all(a != b for a, b in zip(new, old))


def test_optimized_model_carries_the_new_values_and_nothing_else(baseline):
    model = baseline.optimized_model()
    assert model.coordinates == baseline.target.coordinates
    for muscle in baseline.muscles:
        new, old = model.muscles[muscle.muscle], baseline.target.muscles[muscle.muscle]
        assert new.optimal_fiber_length == muscle.optimal_fiber_length
        assert new.tendon_slack_length == muscle.tendon_slack_length
        assert new.max_isometric_force == old.max_isometric_force
        assert new.pennation_angle_at_optimal == old.pennation_angle_at_optimal
        assert new.path == old.path
    # Mapping the optimized target onto itself gives its own values back.
    again = scale(model, model, n_eval=3, muscles=["vas_lat_r", "soleus_r"])
    for muscle in again.muscles:
        assert muscle.optimal_fiber_length == pytest.approx(
            model.muscles[muscle.muscle].optimal_fiber_length, rel=1e-12)
        assert muscle.tendon_slack_length == pytest.approx(
            model.muscles[muscle.muscle].tendon_slack_length, rel=1e-12)


def test_the_reference_onto_itself_returns_its_own_parameters():
    """The toolbox's TEST1 on the sample leg: l_mt = l~m cos(alpha) l_o + l~t l_s
    holds exactly in every pose, so the fit returns the reference's values."""
    result = scale(REFERENCE, REFERENCE, n_eval=4)
    reference = read_osim(REFERENCE)
    for muscle in result.muscles:
        assert muscle.method == "lstsq" and muscle.fit.rmse < 1e-12, muscle.muscle
        own = reference.muscles[muscle.muscle]
        assert muscle.optimal_fiber_length == pytest.approx(own.optimal_fiber_length, rel=1e-12)
        assert muscle.tendon_slack_length == pytest.approx(own.tendon_slack_length, rel=1e-12)


def _result_values(result):
    return {m.muscle: m for m in result.muscles}


@pytest.mark.parametrize("suffix", ["csv", "json"])
def test_cli_scale_end_to_end(tmp_path, capsys, suffix, baseline):
    output, report = tmp_path / "out.osim", tmp_path / f"report.{suffix}"
    code, out, err = run(capsys, "scale", REFERENCE, TARGET, "-o", output, "--report", report,
                         "--n-eval", "4")
    assert code == 0, err
    lines = out.strip().splitlines()
    assert lines[0].split()[:3] == ["muscle", "method", "poses"]
    assert re.fullmatch(r"13 of 13 muscles optimized in \d+\.\d\d s", lines[-1])
    expected = _result_values(baseline)
    for line in lines[1:-1]:
        name, method, used = line.split()[:3]
        muscle = expected[name]
        assert method == "lstsq" and used == f"{muscle.poses_used}/{muscle.poses_sampled}"
        assert float(line.split()[3]) == pytest.approx(muscle.optimal_fiber_length, abs=5e-6)
    assert output.read_bytes() == baseline.model_bytes()
    if suffix == "csv":
        frame = pd.read_csv(report)
    else:
        document = json.loads(report.read_text())
        assert document["settings"]["n_eval"] == 4
        frame = pd.DataFrame(document["muscles"])
    assert list(frame.columns) == list(baseline.report().columns)
    assert len(frame) == 13
    for row in frame.itertuples():
        muscle = expected[row.muscle]
        assert row.status == "optimized" and row.method == "lstsq"
        assert row.coordinates == " ".join(SPANS[row.muscle])
        assert (row.poses_sampled, row.poses_used) == (muscle.poses_sampled, muscle.poses_used)
        assert row.optimal_fiber_length == pytest.approx(muscle.optimal_fiber_length, rel=1e-14)
        assert row.tendon_slack_length == pytest.approx(muscle.tendon_slack_length, rel=1e-14)
        assert row.rmse_mm == pytest.approx(1000 * muscle.fit.rmse, rel=1e-12)
        assert row.condition_number == pytest.approx(muscle.fit.condition_number, rel=1e-12)
        assert row.optimal_fiber_length_change_percent == pytest.approx(
            100 * (muscle.optimal_fiber_length / muscle.target_optimal_fiber_length_before - 1),
            rel=1e-9)


def test_cli_verbose_prints_the_warnings_and_quiet_prints_nothing(tmp_path, capsys):
    target = _copy(tmp_path, TARGET, "knee_range.osim", _changed_knee_range)
    args = ["scale", REFERENCE, target, "-o", tmp_path / "out.osim", "--n-eval", "3",
            "--muscles", "vas_lat_r,soleus_r", "--force"]
    code, out, err = run(capsys, "-v", *args)
    assert code == 0, err
    warnings = [line for line in err.splitlines() if line.startswith("warning:")]
    assert warnings == ["warning: vas_lat_r: knee_angle_r: target range [-2, 0.2] differs from "
                        "the reference's [-2.0944, 0.174533]; the reference's is sampled"]
    code, out, err = run(capsys, *args)
    assert code == 0 and "warning" not in err and "2 of 2 muscles optimized" in out
    # Without -v the table's notes say it, muscle first.
    assert out.splitlines()[-2:] == [
        "notes:", "  vas_lat_r: knee_angle_r: target range [-2, 0.2] differs from the "
        "reference's [-2.0944, 0.174533]; the reference's is sampled"]
    code, out, err = run(capsys, "-q", *args)
    assert code == 0 and out == "" and err == ""
    assert (tmp_path / "out.osim").exists()


def test_cli_options_reach_the_library(tmp_path, capsys):
    report = tmp_path / "report.csv"
    code, _, err = run(capsys, "-q", "scale", REFERENCE, TARGET, "-o", tmp_path / "o.osim",
                       "--report", report, "--n-eval", "7", "--min-increment", "25",
                       "--fiber-range", "0.7,1.3", "--activation", "0.5",
                       "--muscles", "semimem_r,vas_*", "--coordinates", "knee_angle_r,hip_*")
    assert code == 0, err
    frame = pd.read_csv(report).set_index("muscle")
    expected = scale(REFERENCE, TARGET, n_eval=7, min_increment=math.radians(25),
                     fiber_range=(0.7, 1.3), activation=0.5,
                     muscles=["semimem_r", "vas_*"], coordinates=["knee_angle_r", "hip_*"])
    assert list(frame.index) == ["semimem_r", "vas_lat_r", "vas_int_r"]
    for muscle in expected.muscles:
        row = frame.loc[muscle.muscle]
        assert row.poses_used == muscle.poses_used and row.poses_sampled == muscle.poses_sampled
        assert row.optimal_fiber_length == pytest.approx(muscle.optimal_fiber_length, rel=1e-14)


SETUP = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="30000">
\t<MuscleOptimizeTool name="leg_optimized">
\t\t<model>leg_target.osim</model>
\t\t<reference_model>leg_reference.osim</reference_model>
\t\t<MuscleOptimizer>
\t\t\t<coordinates> knee_angle_r ankle_angle_r </coordinates>
\t\t\t<muscles> med_gas_r vas_lat_r soleus_r </muscles>
\t\t\t<n_evaluation_points>6</n_evaluation_points>
\t\t\t<min_degrees_increment>30</min_degrees_increment>
\t\t\t<output_model_file>out/leg_optimized.osim</output_model_file>
\t\t</MuscleOptimizer>
\t</MuscleOptimizeTool>
</OpenSimDocument>
"""


def test_run_setup_file_on_the_sample_models(tmp_path, capsys):
    for path in (REFERENCE, TARGET):
        (tmp_path / path.name).write_bytes(path.read_bytes())
    (tmp_path / "out").mkdir()
    setup = tmp_path / "setup.xml"
    setup.write_text(SETUP)
    code, out, err = run(capsys, "run", setup, "--report", tmp_path / "report.csv")
    assert code == 0, err
    assert "3 of 3 muscles optimized" in out
    # 30 degrees apart at least: knee (130 deg) 5 points, ankle (70 deg) 3.
    frame = pd.read_csv(tmp_path / "report.csv").set_index("muscle")
    assert frame.poses_sampled.to_dict() == {"med_gas_r": 15, "vas_lat_r": 5, "soleus_r": 3}
    expected = scale(REFERENCE, TARGET, n_eval=6, min_increment=math.radians(30),
                     muscles=["med_gas_r", "vas_lat_r", "soleus_r"],
                     coordinates=["knee_angle_r", "ankle_angle_r"])
    written = read_osim(tmp_path / "out" / "leg_optimized.osim")
    assert expected.model_bytes() == (tmp_path / "out" / "leg_optimized.osim").read_bytes()
    for muscle in expected.muscles:
        assert written.muscles[muscle.muscle].optimal_fiber_length == muscle.optimal_fiber_length
    untouched = read_osim(TARGET).muscles["semimem_r"]
    assert written.muscles["semimem_r"].optimal_fiber_length == untouched.optimal_fiber_length


def test_the_sample_leg_equals_the_algorithm_run_through_opensim():
    """The same job through OpenSim 4.6's API (equilibria, lengths, the
    published tool's fit) on the sample models."""
    from conftest import opensim_or_skip
    from opensim_algorithm import opensim_fit, opensim_sample

    opensim = opensim_or_skip()
    result = scale(REFERENCE, TARGET, n_eval=3)
    worst = 0.0
    groups: dict[tuple[str, ...], list] = {}
    for muscle in result.muscles:
        groups.setdefault(muscle.coordinates, []).append(muscle)
    for coordinates, muscles in groups.items():
        poses = _poses(coordinates, _even(coordinates, 3))
        grid = {c: poses[c].to_numpy() for c in coordinates}
        names = [m.muscle for m in muscles]
        theirs = opensim_sample(opensim, REFERENCE, grid, names, equilibrate=True)
        their_target = opensim_sample(opensim, TARGET, grid, names, equilibrate=False)
        for muscle in muscles:
            own = result.reference.muscles[muscle.muscle]
            solution, used = opensim_fit(theirs[muscle.muscle], their_target[muscle.muscle]["length"],
                                         own.optimal_fiber_length, own.tendon_slack_length,
                                         own.pennation_angle_at_optimal)
            assert used == muscle.poses_used, muscle.muscle
            ours = np.array([muscle.optimal_fiber_length, muscle.tendon_slack_length])
            relative = float(np.max(np.abs(ours / solution - 1)))
            worst = max(worst, relative)
            assert relative < 1e-9, (muscle.muscle, ours, solution)  # measured 4.4e-11
    print(f"sample leg, N=3: 13 muscles within {worst:.1e} relative of OpenSim 4.6")


def test_a_skip_reason_names_the_rules_that_dropped_the_poses():
    """At n_eval 3 with fiber range [0.9, 1.1], the knee and ankle muscles keep
    fewer than 2 poses. A reason names the fiber range (with its bounds) where
    it dropped poses the 0.5 rule keeps, and the 0.5 rule where that dropped
    any: lat_gas_r has a pose below 0.5 as well."""
    low, high = 0.9, 1.1
    result = scale(REFERENCE, TARGET, n_eval=3, fiber_range=(low, high))
    reasons = {}
    for muscle in result.muscles:
        coordinates = SPANS[muscle.muscle]
        state = _equilibria(REFERENCE, muscle.muscle, coordinates, _even(coordinates, 3))
        fiber = state.normalized_fiber_length.to_numpy()
        kept = state.converged.to_numpy() & (fiber > 0.5) & (fiber >= low) & (fiber <= high)
        assert (muscle.status == "skipped") == (np.count_nonzero(kept) < 2), muscle.muscle
        if muscle.status == "skipped":
            reasons[muscle.muscle] = muscle.reason
    within = "normalized fiber length within the fiber range [0.9, 1.1]"
    assert reasons == {
        "vas_lat_r": f"only 0 poses with {within}",
        "vas_int_r": f"only 1 poses with {within}",
        "lat_gas_r": "only 1 poses with normalized fiber length above 0.5 and within the fiber "
                     "range [0.9, 1.1]",
        "soleus_r": f"only 1 poses with {within}",
        "tib_ant_r": f"only 1 poses with {within}",
    }


@pytest.mark.parametrize("fiber_range", [None, (0.3, 2.0)])
def test_a_skip_reason_names_only_the_minimum_when_the_range_drops_nothing(tmp_path, fiber_range):
    """A 3.5 cm longer tendon leaves vas_lat_r one pose of three above 0.5; a
    fiber range that drops no pose the 0.5 rule keeps is not named."""
    def longer_tendon(text):
        start = text.index('<Thelen2003Muscle name="vas_lat_r">')
        return text[:start] + text[start:].replace("<tendon_slack_length>0.23<",
                                                   "<tendon_slack_length>0.265<", 1)
    reference = _copy(tmp_path, REFERENCE, "long_tendon.osim", longer_tendon)
    (muscle,) = scale(reference, TARGET, n_eval=3, muscles=["vas_lat_r"],
                      fiber_range=fiber_range).muscles
    fiber = _equilibria(reference, "vas_lat_r", ("knee_angle_r",),
                        _even(("knee_angle_r",), 3)).normalized_fiber_length.to_numpy()
    assert np.count_nonzero(fiber > 0.5) == 1
    # The range drops a pose below 0.5 too (0.245), but none that the 0.5 rule keeps.
    assert np.count_nonzero(fiber < 0.3) == 1 and np.all(fiber[fiber > 0.5] < 2.0)
    assert muscle.reason == "only 1 poses with normalized fiber length above 0.5"


def test_the_summary_notes_are_bounded():
    from types import SimpleNamespace

    from muscleopt.mapping.report import notes_lines

    result = SimpleNamespace(muscles=[SimpleNamespace(muscle=f"m{i}", warnings=("w1", "w2"))
                                      for i in range(15)])
    lines = notes_lines(result, limit=20)
    assert lines[0] == "notes:" and lines[1] == "  m0: w1" and len(lines) == 22
    assert lines[-1] == "  ... and 10 more (the report's warnings column)"
    assert notes_lines(SimpleNamespace(muscles=[SimpleNamespace(muscle="a", warnings=())])) == []
