"""muscleopt assess: the toolbox's metrics, the Scale-tool baseline, the
convergence profile, the figures and the command (OpenSim comparisons are in
test_assess_opensim.py)."""
from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from conftest import SAMPLE_MODELS, sample_generator, shared_model
from muscleopt.assess import (assess_models, assessment_plan, convergence, gate_failures,
                              mapping_metrics, range_summary, scaletool_parameters)
from muscleopt.assess.baseline import default_pose_lengths, scaletool_model_bytes
from muscleopt.assess.convergence import converged_from, parse_range, relative_changes
from muscleopt.assess.metrics import REPORT_COLUMNS, pearson
from muscleopt.assess.plots import (convergence_figure, fiber_length_figure, figures,
                                    parameter_change_figure, png_bytes, summary_figure)
from muscleopt.cli import entry
from muscleopt.errors import UserError
from muscleopt.io.models import read_model
from muscleopt.mapping.scale import scale

LEG_REFERENCE = SAMPLE_MODELS / "leg_reference.osim"
LEG_TARGET = SAMPLE_MODELS / "leg_target.osim"
ARM_REFERENCE = SAMPLE_MODELS / "arm_reference.urdf"
ARM_TARGET = SAMPLE_MODELS / "arm_target.urdf"


def run(capsys, *args):
    code = entry([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture(scope="module")
def leg_assessment():
    """The leg target optimized by scale at N=4, and the Scale-tool baseline,
    assessed at N_error = 3."""
    optimized = scale(LEG_REFERENCE, LEG_TARGET, n_eval=4).optimized_model()
    return assess_models(LEG_REFERENCE, [optimized], n_error=3, baseline="scaletool")


# --- metrics ----------------------------------------------------------------

def test_metrics_are_the_toolbox_formulas_on_known_values():
    reference = np.array([1.0, 2.0, 4.0, 0.8])
    model = np.array([1.1, 1.8, 4.4, 0.8])
    metrics = mapping_metrics(reference, model)
    assert metrics.poses_used == 4
    assert metrics.rmse == pytest.approx(math.sqrt((0.01 + 0.04 + 0.16 + 0) / 4), rel=1e-14)
    # |d| / reference: 10 %, 10 %, 10 %, 0 %
    assert metrics.mean_error_percent == pytest.approx(7.5, rel=1e-13)
    assert metrics.sd_error_percent == pytest.approx(5.0, rel=1e-13)  # n - 1, as MATLAB's std
    assert metrics.max_error_percent == pytest.approx(10.0, rel=1e-13)
    assert metrics.min_error_percent == 0.0


def test_pearson_and_p_value_equal_scipy_stats(rng):
    from scipy import stats

    for count in (3, 4, 10, 1000):
        x = rng.uniform(0.5, 1.5, count)
        y = x + rng.normal(0, 0.3, count)
        r, p = pearson(x, y)
        expected = stats.pearsonr(x, y)
        assert r == pytest.approx(expected.statistic, abs=1e-14)
        assert p == pytest.approx(expected.pvalue, rel=1e-9, abs=1e-300)


def test_a_constant_series_has_no_correlation_and_identical_ones_track():
    assert math.isnan(mapping_metrics(np.ones(5), np.linspace(1, 2, 5)).pearson_r)
    same = mapping_metrics(np.ones(5), np.ones(5))
    assert same.pearson_r == 1.0 and same.rmse == 0.0


@pytest.mark.parametrize("path, n_error", [
    (LEG_REFERENCE, 4), (ARM_REFERENCE, 4),
    ("opensim-models/gait10dof18musc.osim", 5),
    ("MuscleParamOptimizer-tests/test2_reference.osim", 3)])
def test_the_reference_against_itself_tracks_exactly(path, n_error):
    """Property: every muscle of a reference assessed against itself has RMSE
    0, every error 0 and r 1."""
    if isinstance(path, str):
        path = shared_model(path)
    assessment = assess_models(path, [path], n_error=n_error)
    [model] = assessment.models
    assert len(model.assessed) == len(model.muscles) > 0
    for muscle in model.assessed:
        metrics = muscle.metrics
        assert metrics.rmse == 0.0 and metrics.max_error_percent == 0.0, muscle.muscle
        assert metrics.pearson_r == pytest.approx(1.0, abs=1e-12), muscle.muscle
        assert muscle.optimal_fiber_length_change_percent == 0.0


def test_poses_follow_the_scale_rule_and_the_models_equilibria(leg_assessment):
    """The poses used are the reference's (above max(0.5, sin a_o / sin acos
    0.1), with an equilibrium) where the model also has an equilibrium."""
    plan = assessment_plan(LEG_REFERENCE, n_error=3)
    for model in leg_assessment.models:
        for muscle in model.assessed:
            sample = plan.samples[muscle.muscle]
            assert np.array_equal(muscle.reference_fiber_length,
                                  sample.normalized_fiber_length)
            assert not np.any(muscle.used & ~sample.used)
            assert np.all(muscle.reference_fiber_length[muscle.used]
                          > sample.minimum_normalized_fiber_length)
            assert muscle.metrics.poses_used == np.count_nonzero(muscle.used)


def test_muscles_the_model_lacks_are_skipped_with_a_reason():
    reference = read_model(LEG_REFERENCE)
    muscles = dict(reference.muscles)
    del muscles["soleus_r"]
    assessment = assess_models(reference, [replace(reference, muscles=muscles)], n_error=3)
    soleus = assessment.models[0].muscle("soleus_r")
    assert soleus.status == "skipped" and soleus.reason == "not in the model"
    row = assessment.report().set_index("muscle").loc["soleus_r"]
    assert row.status == "skipped" and math.isnan(row.rmse)


def test_muscles_over_a_coordinate_the_model_locks_are_skipped_with_a_reason():
    """A locked coordinate stays at its default in the model: its muscles'
    lengths are not those of the reference's poses, so they are not compared."""
    reference = read_model(LEG_REFERENCE)
    coordinates = dict(reference.coordinates)
    coordinates["ankle_angle_r"] = replace(coordinates["ankle_angle_r"], locked=True)
    assessment = assess_models(reference, [replace(reference, coordinates=coordinates)],
                               n_error=3)
    soleus = assessment.models[0].muscle("soleus_r")
    assert soleus.status == "skipped"
    assert soleus.reason == "spans ankle_angle_r, which is locked in the model"
    assert assessment.models[0].muscle("vas_lat_r").metrics.rmse < 1e-12  # itself


def test_a_fiber_range_that_leaves_too_few_poses_is_named_in_the_reason():
    """The reference's fiber range [0.9, 1.1] keeps one knee pose of three of
    vas_int_r (normalized fiber lengths 0.58, 1.05, 1.43): the reason says so."""
    assessment = assess_models(LEG_REFERENCE, [LEG_TARGET], n_error=3,
                               muscles=("vas_int_r",), fiber_range=(0.9, 1.1))
    (muscle,) = assessment.models[0].muscles
    assert muscle.status == "skipped"
    assert muscle.reason == ("only 1 poses with the reference's normalized fiber length within "
                             "the fiber range [0.9, 1.1]")


def test_a_model_without_equilibria_is_skipped_saying_so():
    """The shared LHDL target carries placeholder parameters (l_s longer than
    its paths for some muscles): no equilibrium, so those muscles are skipped."""
    reference = shared_model("MuscleParamOptimizer-tests/test2_reference.osim")
    target = shared_model("MuscleParamOptimizer-tests/test2_target.osim")
    assessment = assess_models(reference, [target], n_error=2, muscles=("add_brev_r", "sar_r"))
    brevis, sartorius = assessment.models[0].muscles
    assert brevis.status == "skipped"
    assert brevis.reason == "the model has an equilibrium in only 0 of the 8 poses the reference keeps"
    assert sartorius.status == "assessed"


def test_report_has_the_issue_columns_one_row_per_muscle_and_model(leg_assessment):
    frame = leg_assessment.report()
    assert list(frame.columns) == REPORT_COLUMNS
    assert len(frame) == 2 * 13
    assert list(frame.model.unique()) == ["leg_target.osim", "scaletool:leg_target.osim"]


def test_parameter_changes_are_relative_to_the_reference(leg_assessment):
    """l_o and l_s change % = (model - reference) / reference x 100, with both
    values read from the files themselves; the report carries the same."""
    reference = read_model(LEG_REFERENCE)
    [optimized, baseline] = leg_assessment.models
    frame = leg_assessment.report().set_index(["model", "muscle"])
    checked = 0
    for model in (optimized, baseline):
        for muscle in model.assessed:
            own, theirs = model.model.muscles[muscle.muscle], reference.muscles[muscle.muscle]
            for field in ("optimal_fiber_length", "tendon_slack_length"):
                expected = 100.0 * (getattr(own, field) - getattr(theirs, field)) / getattr(theirs, field)
                got = getattr(muscle, f"{field}_change_percent")
                assert got == pytest.approx(expected, rel=1e-12, abs=1e-12), (muscle.muscle, field)
                assert frame.loc[(model.name, muscle.muscle), f"{field}_change_percent"] == got
            checked += 1
    # The leg's target differs from the reference: the changes are not all zero.
    assert checked == 26 and frame.optimal_fiber_length_change_percent.abs().max() > 1


def test_models_can_be_named_in_the_report():
    assessment = assess_models(LEG_REFERENCE, [LEG_TARGET], n_error=2, names=["as scaled"],
                               baseline="scaletool")
    assert list(assessment.report().model.unique()) == ["as scaled", "scaletool:leg_target.osim"]
    with pytest.raises(UserError, match="2 names for 1 models"):
        assess_models(LEG_REFERENCE, [LEG_TARGET], n_error=2, names=["a", "b"])


def test_range_summary_names_the_muscle_at_each_end():
    frame = pd.DataFrame({"model": ["m"] * 3, "muscle": ["a", "b", "c"],
                          "status": ["assessed", "assessed", "skipped"],
                          "rmse": [0.2, 0.1, 0.0]})
    for column in REPORT_COLUMNS:
        if column not in frame:
            frame[column] = 1.0
    summary = range_summary(frame).set_index("metric")
    assert summary.loc["rmse", "minimum_muscle"] == "b"  # c is skipped
    assert summary.loc["rmse", "maximum_muscle"] == "a"
    assert summary.loc["rmse", "minimum"] == 0.1 and summary.loc["rmse", "muscles"] == 2


def test_gates_name_each_muscle_over_a_limit(leg_assessment):
    frame = leg_assessment.report()
    assessed = frame[frame.status == "assessed"]
    limit = float(assessed.rmse.median())
    failures = gate_failures(frame, max_rmse=limit)
    assert {(f.model, f.muscle) for f in failures} == {
        (row.model, row.muscle) for row in assessed.itertuples() if row.rmse > limit}
    assert all(f.metric == "rmse" and f.value > limit for f in failures)
    assert gate_failures(frame, max_rmse=1.0, max_mean_error_percent=100.0) == ()
    worst = assessed.mean_error_percent.max()
    [failure] = gate_failures(frame, max_mean_error_percent=worst * (1 - 1e-9))
    assert failure.value == worst


# --- baseline ---------------------------------------------------------------

def test_scaletool_rule_is_the_default_pose_length_ratio():
    reference, target = read_model(LEG_REFERENCE), read_model(LEG_TARGET)
    ours = scaletool_parameters(reference, target)
    defaults = {n: c.default_value for n, c in reference.coordinates.items()}
    before = default_pose_lengths(reference, defaults, ours)
    after = default_pose_lengths(target, defaults, ours)
    for name, values in ours.items():
        factor = after[name] / before[name]
        assert values["optimal_fiber_length"] == pytest.approx(
            reference.muscles[name].optimal_fiber_length * factor, rel=1e-15)
        assert values["tendon_slack_length"] == pytest.approx(
            reference.muscles[name].tendon_slack_length * factor, rel=1e-15)
    assert len({round(after[n] / before[n], 6) for n in ours}) > 5  # per-muscle factors


def test_scaletool_leaves_rigid_tendon_muscles_and_uses_the_reference_defaults():
    """RigidTendonMuscle has no extendPostScale in OpenSim: the reference's
    values. The target's own saved defaults (marker placement may change
    them) do not matter: OpenSim scales at the unscaled model's defaults."""
    reference, target = read_model(LEG_REFERENCE), read_model(LEG_TARGET)
    rigid = dict(reference.muscles)
    rigid["soleus_r"] = replace(rigid["soleus_r"], type="RigidTendonMuscle")
    coordinates = dict(target.coordinates)
    coordinates["knee_angle_r"] = replace(coordinates["knee_angle_r"], default_value=-1.0)
    ours = scaletool_parameters(replace(reference, muscles=rigid),
                                replace(target, coordinates=coordinates))
    plain = scaletool_parameters(reference, target)
    assert ours["soleus_r"]["optimal_fiber_length"] == reference.muscles["soleus_r"].optimal_fiber_length
    assert ours["soleus_r"]["tendon_slack_length"] == reference.muscles["soleus_r"].tendon_slack_length
    assert plain["soleus_r"]["optimal_fiber_length"] != reference.muscles["soleus_r"].optimal_fiber_length
    for name in ("rect_fem_r", "med_gas_r"):  # they cross the knee
        assert ours[name] == plain[name]


def test_baseline_assessment_equals_assessing_the_baseline_model_itself(leg_assessment):
    """The baseline reuses the first model's lengths (same geometry): the
    same metrics as assessing the baseline model from scratch."""
    from muscleopt.assess import scaletool_model
    from muscleopt.assess.metrics import assess_model

    reference, target = read_model(LEG_REFERENCE), leg_assessment.models[0].model
    plan = assessment_plan(reference, n_error=3)
    alone = assess_model(plan, scaletool_model(reference, target))
    shared = leg_assessment.models[1]
    for muscle in shared.muscles:
        assert alone.muscle(muscle.muscle).metrics == muscle.metrics, muscle.muscle


def test_assessment_progress_counts_the_plan_then_each_model_up_to_its_total():
    """As scale's: one total, never backwards, the reference's plan the first
    half (its spans and samples along the way), each model (and the
    baseline) a step of the second."""
    from muscleopt.mapping.scale import PROGRESS_STEPS

    calls = []
    optimized = scale(LEG_REFERENCE, LEG_TARGET, n_eval=3).optimized_model()
    assess_models(LEG_REFERENCE, [optimized, LEG_TARGET], n_error=3, baseline="scaletool",
                  progress=lambda done, total: calls.append((done, total)))
    done = [d for d, _ in calls]
    assert done == sorted(done) and {t for _, t in calls} == {2 * PROGRESS_STEPS}
    assert calls[-1][0] == 2 * PROGRESS_STEPS and done[0] < PROGRESS_STEPS // 2
    second = [d for d in done if d > PROGRESS_STEPS]
    assert second == [PROGRESS_STEPS + round(PROGRESS_STEPS * k / 3) for k in (1, 2, 3)]


def test_assess_command_shows_progress_for_the_convergence_and_the_assessment(capsys,
                                                                              monkeypatch):
    """The command hands a progress bar (shown on a terminal after a second)
    to each long step, and closes it."""
    import importlib

    command = importlib.import_module("muscleopt.cli.assess")  # the package's name is the command
    bars = []

    class Recording:
        def __init__(self, enabled, label):
            self.enabled, self.label, self.calls, self.closed = enabled, label, [], False
            bars.append(self)

        def __call__(self, done, total):
            self.calls.append((done, total))

        def close(self):
            self.closed = True

    monkeypatch.setattr(command, "Progress", Recording)
    code, _, err = run(capsys, "assess", LEG_REFERENCE, LEG_TARGET, "--n-error", "3",
                       "--convergence", "3:4")
    assert code == 0, err
    assert [(b.label, b.enabled, b.closed) for b in bars] == [("convergence", True, True),
                                                              ("assessing", True, True)]
    assert bars[0].calls[-1] == (2, 2) and bars[1].calls[-1][0] == bars[1].calls[-1][1] > 0
    code, _, err = run(capsys, "-q", "assess", LEG_REFERENCE, LEG_TARGET, "--n-error", "3")
    assert code == 0 and bars[-1].enabled is False


def test_written_baseline_reads_back_with_the_rule_values(tmp_path):
    reference, target = read_model(LEG_REFERENCE), read_model(LEG_TARGET)
    path = tmp_path / "baseline.osim"
    path.write_bytes(scaletool_model_bytes(reference, target))
    written = read_model(path)
    for name, values in scaletool_parameters(reference, target).items():
        assert written.muscles[name].optimal_fiber_length == pytest.approx(
            values["optimal_fiber_length"], rel=1e-15)
        assert written.muscles[name].tendon_slack_length == pytest.approx(
            values["tendon_slack_length"], rel=1e-15)


# --- convergence ------------------------------------------------------------

def test_convergence_helpers():
    assert parse_range("5:15") == tuple(range(5, 16))
    assert parse_range("4:10:2") == (4, 6, 8, 10)
    for bad in ("5", "15:5", "1:4", "a:b", "4:8:0"):
        with pytest.raises(UserError):
            parse_range(bad)
    values = np.array([[1.0, 1.1, 1.1, 1.1], [1e-12, 2e-12, 1.0, 1.0]])
    changes = relative_changes(values, floor=1e-9)
    assert changes[0] == pytest.approx([10.0, 0.0, 0.0])
    assert changes[1, 0] == 0.0 and changes[1, 1] == pytest.approx(100 * (1 - 2e-12) / 2e-12)
    n_evals = (5, 6, 7, 8)
    assert converged_from(n_evals, np.array([1.0, 0.01, 0.01]), 0.1) == 6
    assert converged_from(n_evals, np.array([0.01, 0.01, 0.01]), 0.1) == 5
    assert converged_from(n_evals, np.array([0.01, 1.0, 0.01]), 0.1) == 7
    assert converged_from(n_evals, np.array([0.01, 0.01, 1.0]), 0.1) is None
    assert converged_from(n_evals, np.array([0.01, np.nan, 0.01]), 0.1) == 7


def test_convergence_profile_follows_scale_at_each_n_eval():
    profile = convergence(LEG_REFERENCE, LEG_TARGET, [3, 4, 5], n_error=3, tolerance=0.5)
    assert profile.n_evals == (3, 4, 5) and len(profile.muscles) == 13
    for j, n_eval in enumerate(profile.n_evals):
        result = scale(LEG_REFERENCE, LEG_TARGET, n_eval=n_eval)
        for i, name in enumerate(profile.muscles):
            muscle = next(m for m in result.muscles if m.muscle == name)
            assert profile.values["optimal_fiber_length"][i, j] == muscle.optimal_fiber_length
    lo = profile.values["optimal_fiber_length"]
    assert np.allclose(profile.changes["optimal_fiber_length"],
                       100 * np.abs(lo[:, 1:] - lo[:, :-1]) / lo[:, :-1], rtol=1e-14)
    frame = profile.report()
    assert len(frame) == 13 * 3 and frame.optimal_fiber_length_change_percent.isna().sum() == 13


# --- figures ----------------------------------------------------------------

def _is_png(data: bytes) -> tuple[int, int]:
    import matplotlib.image
    import io

    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    image = matplotlib.image.imread(io.BytesIO(data), format="png")
    return image.shape[:2]


def test_summary_figure_has_one_bar_per_muscle_and_model(leg_assessment):
    figure = summary_figure(leg_assessment)
    top, bottom = figure.axes[:2]
    for axes in (top, bottom):
        assert len(axes.containers) >= 2
        bars = [c for c in axes.containers if hasattr(c, "patches")]
        assert [len(c.patches) for c in bars] == [13, 13]
    assert [t.get_text() for t in bottom.get_xticklabels()][:2] == ["glut_med_r", "glut_max_r"]
    assert top.get_ylabel() == "RMSE of normalized fiber length [-]"
    assert bottom.get_ylabel() == "mean error ± SD [%]"
    rmse = [m.metrics.rmse for m in leg_assessment.models[0].muscles]
    heights = [p.get_height() for p in top.containers[0].patches]
    assert heights == pytest.approx(rmse, rel=1e-12)
    height, width = _is_png(png_bytes(figure))
    assert width > height > 300


def test_parameter_and_fiber_length_figures_show_what_they_say(leg_assessment):
    figure = parameter_change_figure(leg_assessment)
    assert [a.get_ylabel() for a in figure.axes] == ["optimal fiber length change [%]",
                                                    "tendon slack length change [%]"]
    baseline = leg_assessment.models[1].muscle("glut_max_r")
    bars = figure.axes[0].containers[1].patches
    assert bars[1].get_height() == pytest.approx(baseline.optimal_fiber_length_change_percent)
    # soleus spans the ankle only: against the coordinate, in degrees
    single = fiber_length_figure(leg_assessment, "soleus_r")
    axes = single.axes[0]
    assert axes.get_xlabel().endswith("[deg]") and axes.get_ylabel() == "normalized fiber length [-]"
    assert "RMSE" in axes.get_title(loc="left")
    labels = [line.get_label() for line in axes.get_lines()]
    assert labels == ["leg_target.osim", "Scale tool baseline (leg_target.osim)", "reference"]
    used = leg_assessment.models[0].muscle("soleus_r").used
    assert axes.get_lines()[-1].get_xydata().shape[0] == np.count_nonzero(used)
    several = fiber_length_figure(leg_assessment, "glut_med_r").axes[0]
    assert several.get_xlabel().startswith("pose, ordered by the reference's value")
    _is_png(png_bytes(single))


def test_convergence_figure_and_the_list_of_figures(leg_assessment):
    profile = convergence(LEG_REFERENCE, LEG_TARGET, [3, 4, 5], n_error=3)
    figure = convergence_figure(profile)
    assert len(figure.axes) == 3
    assert [a.get_title(loc="left") for a in figure.axes] == [
        "Optimal fiber length", "Tendon slack length", "RMSE"]
    assert all(a.get_xlabel() == "evaluation points per coordinate (n_eval)" for a in figure.axes)
    assert figure.axes[0].get_ylabel() == "change from previous n_eval [%]"
    muscle_lines = [line for line in figure.axes[0].get_lines() if line.get_gid()]
    assert [line.get_gid() for line in muscle_lines] == list(profile.muscles)
    assert np.array_equal(muscle_lines[0].get_ydata(), profile.changes["optimal_fiber_length"][0])
    # One colour a muscle (not all grey), and each muscle named in the legend.
    assert len({line.get_color() for line in muscle_lines}) == len(profile.muscles)
    legend = figure.axes[-1].get_legend()
    assert [t.get_text() for t in legend.get_texts()] == list(profile.muscles)
    names = [name for name, _ in figures(leg_assessment, profile)]
    assert names[:2] == ["summary.png", "parameter_changes.png"] and names[-1] == "convergence.png"
    assert len(names) == 2 + 13 + 1


# --- the command ------------------------------------------------------------

def test_assess_command_table_reports_baseline_and_plots(tmp_path, capsys):
    report, baseline, plots = tmp_path / "m.csv", tmp_path / "b.osim", tmp_path / "figures"
    code, out, err = run(capsys, "assess", LEG_REFERENCE, LEG_TARGET, "--n-error", "3",
                         "--baseline", "scaletool", "--report", report,
                         "--write-baseline", baseline, "--plots", plots)
    assert code == 0, err
    assert "scaletool:leg_target.osim" in out and "ranges across 13 muscles" in out
    frame = pd.read_csv(report)
    assert list(frame.columns) == REPORT_COLUMNS and len(frame) == 26
    assert read_model(baseline).muscles["glut_max_r"].optimal_fiber_length == pytest.approx(
        frame.set_index(["model", "muscle"]).loc[("scaletool:leg_target.osim", "glut_max_r"),
                                                 "optimal_fiber_length"], rel=1e-12)
    pngs = sorted(p.name for p in plots.iterdir())
    assert len(pngs) == 15 and "summary.png" in pngs
    for name in pngs:
        _is_png((plots / name).read_bytes())
    # the same outputs again are refused without --force, and nothing is overwritten
    code, _, err = run(capsys, "assess", LEG_REFERENCE, LEG_TARGET, "--report", report)
    assert code == 2 and "exists" in err and err.count("\n") == 1


def test_assess_command_json_and_json_report(tmp_path, capsys):
    report = tmp_path / "m.json"
    code, out, err = run(capsys, "assess", LEG_REFERENCE, LEG_TARGET, "--n-error", "3",
                         "--format", "json", "--report", report)
    assert code == 0, err
    document = json.loads(out)
    assert len(document["muscles"]) == 13 and document["summary"][0]["metric"] == "rmse"
    written = json.loads(report.read_text())
    assert written["n_error"] == 3 and len(written["muscles"]) == 13


def test_assess_command_gates_fail_after_writing_the_report(tmp_path, capsys):
    report = tmp_path / "m.csv"
    code, out, err = run(capsys, "assess", LEG_REFERENCE, LEG_TARGET, "--n-error", "3",
                         "--report", report, "--max-rmse", "0.05")
    assert code == 1  # a breached gate is a result (as in batch); 2 is a user's mistake
    assert "muscle metrics above the limits" in err.splitlines()[-1]
    frame = pd.read_csv(report)
    assert err.count("gate: ") == int((frame.rmse > 0.05).sum()) > 0
    code, _, _ = run(capsys, "assess", LEG_REFERENCE, LEG_TARGET, "--n-error", "3",
                     "--max-rmse", "1", "--max-mean-error-percent", "100")
    assert code == 0


def test_a_breached_gate_exits_1_even_quiet(capsys):
    code, out, err = run(capsys, "-q", "assess", LEG_REFERENCE, LEG_TARGET, "--n-error", "3",
                         "--max-mean-error-percent", "0")
    assert code == 1 and out == ""
    assert "muscle metrics above the limits" in err and err.count("\n") == 1, err


def test_assess_and_batch_share_one_definition_of_the_mapping_gates(capsys):
    """The same options, help and validation in both commands; --help says exit 1."""
    from muscleopt.cli.assess import assess
    from muscleopt.cli.batch import batch

    def gate(command, name):
        return next(p for p in command.params if p.name == name)

    for name in ("max_rmse", "max_mean_error_percent"):
        a, b = gate(assess, name), gate(batch, name)
        assert (a.opts, a.help, a.callback) == (b.opts, b.help, b.callback)
        assert "exit 1" in a.help
    for command in ("assess", "batch"):
        code, out, _ = run(capsys, command, "--help")
        assert code == 0 and "exit 1" in " ".join(out.split())
    code, out, _ = run(capsys, "assess", "--help")
    assert "--convergence FIRST:LAST[:STEP]" in out  # as parse_range takes it


def test_assess_and_scale_share_the_definitions_of_their_common_options():
    """--sampling, --max-poses, --muscles-file and --reference-muscles-file are
    scale's (one definition in cli_options; --muscles-file repeats in assess)."""
    from muscleopt.cli.assess import assess
    from muscleopt.cli.scale import scale_command

    def option(command, name):
        return next(p for p in command.params if p.name == name)

    for name in ("sampling", "max_poses", "reference_muscles_file", "muscles_file"):
        a, s = option(assess, name), option(scale_command, name)
        assert (a.opts, type(a.type), a.callback) == (s.opts, type(s.type), s.callback), name
        if name != "muscles_file":
            assert (a.help, a.default, a.type) == (s.help, s.default, s.type), name
    assert option(assess, "muscles_file").multiple and not option(scale_command,
                                                                  "muscles_file").multiple


def test_assess_command_samples_as_sampling_and_max_poses_say(tmp_path, capsys):
    """Sobol with a budget of 64 poses: every muscle group of more than one
    coordinate gets 64 Sobol poses (the 3^k grid would have 27 or 81), the
    one-coordinate groups their grid of 3; as the library computes it."""
    report = tmp_path / "m.csv"
    code, _, err = run(capsys, "assess", LEG_REFERENCE, LEG_TARGET, "--n-error", "3",
                       "--sampling", "sobol", "--max-poses", "64", "--report", report)
    assert code == 0, err
    frame = pd.read_csv(report).set_index("muscle")
    assert set(frame.poses_sampled) == {64}
    expected = assess_models(LEG_REFERENCE, [LEG_TARGET], n_error=3, sampling="sobol",
                             max_poses=64).report().set_index("muscle")
    np.testing.assert_allclose(frame.rmse, expected.rmse, rtol=1e-12)
    grid = assess_models(LEG_REFERENCE, [LEG_TARGET], n_error=3).report().set_index("muscle")
    assert not np.allclose(frame.rmse, grid.rmse, rtol=1e-6)
    # An explicit grid over the budget is refused in one line.
    code, out, err = run(capsys, "assess", LEG_REFERENCE, LEG_TARGET, "--n-error", "3",
                         "--sampling", "grid", "--max-poses", "26")
    assert (code, out) == (2, "") and "over the pose budget of 26" in err, err
    assert err.count("\n") == 1


def _urdf_pair_with_muscles_files(folder):
    """The sample arms with their muscles in files of their own."""
    make = sample_generator("make_sample_urdf")
    files = {}
    for side, arm in (("reference", make.reference_arm()), ("target", make.target_arm())):
        skeleton, muscles = folder / f"{side}_skeleton.urdf", folder / f"{side}_muscles.xml"
        skeleton.write_text(make.urdf_text(arm, embed_muscles=False))
        muscles.write_text(make.muscles_text(arm))
        files[side] = (skeleton, muscles)
    return files


def test_assess_command_reads_muscles_files(tmp_path, capsys):
    """URDF models whose muscles are in separate files: the target before and
    after scale (one skeleton, two muscles files, named by them) give the
    metrics of the same models with their muscles embedded."""
    files = _urdf_pair_with_muscles_files(tmp_path)
    (reference, reference_muscles), (skeleton, muscles) = files["reference"], files["target"]
    optimized = tmp_path / "target_muscles_opt.xml"
    assert entry(["-q", "scale", str(reference), str(skeleton), "--muscles-file", str(muscles),
                  "--reference-muscles-file", str(reference_muscles), "-o", str(optimized),
                  "--n-eval", "4"]) == 0
    report, baseline = tmp_path / "separate.csv", tmp_path / "baseline_muscles.xml"
    code, _, err = run(capsys, "assess", reference, skeleton, skeleton, "--n-error", "3",
                       "--reference-muscles-file", reference_muscles, "--muscles-file", muscles,
                       "--muscles-file", optimized, "--report", report,
                       "--baseline", "scaletool", "--write-baseline", baseline)
    assert code == 0, err
    embedded_optimized = tmp_path / "arm_opt.urdf"
    assert entry(["-q", "scale", str(ARM_REFERENCE), str(ARM_TARGET), "-o",
                  str(embedded_optimized), "--n-eval", "4"]) == 0
    embedded = tmp_path / "embedded.csv"
    code, _, err = run(capsys, "assess", ARM_REFERENCE, ARM_TARGET, embedded_optimized,
                       "--n-error", "3", "--report", embedded, "--baseline", "scaletool")
    assert code == 0, err
    separate, together = pd.read_csv(report), pd.read_csv(embedded)
    assert list(separate.model.unique()) == ["target_muscles.xml", "target_muscles_opt.xml",
                                             "scaletool:target_skeleton.urdf"]
    assert (separate.status == "assessed").all() and len(separate) == len(together) == 27
    for column in ("rmse", "max_error_percent", "optimal_fiber_length", "tendon_slack_length"):
        np.testing.assert_allclose(separate[column], together[column], rtol=1e-12, atol=1e-15)
    # The baseline is written as the first MODEL's muscles file.
    written = read_model(skeleton, baseline)
    scaletool = separate[separate.model == "scaletool:target_skeleton.urdf"].set_index("muscle")
    for name, muscle in written.muscles.items():
        assert muscle.optimal_fiber_length == pytest.approx(
            scaletool.optimal_fiber_length[name], rel=1e-12)
    # One muscles file serves every MODEL; another count is a mistake.
    code, _, err = run(capsys, "assess", reference, skeleton, skeleton, "--n-error", "2",
                       "--reference-muscles-file", reference_muscles, "--muscles-file", muscles)
    assert code == 0, err
    code, out, err = run(capsys, "assess", reference, skeleton, skeleton, skeleton,
                         "--reference-muscles-file", reference_muscles, "--muscles-file", muscles,
                         "--muscles-file", optimized)
    assert (code, out) == (2, "")
    assert err == ("muscleopt: error: --muscles-file given 2 times for 3 MODELs: give it once "
                   "(for every MODEL) or once per MODEL\n")
    # A muscles file is an input: never an output, even with --force.
    before = muscles.read_bytes()
    for given in (muscles, reference_muscles):
        code, _, err = run(capsys, "assess", reference, skeleton, "--muscles-file", muscles,
                           "--reference-muscles-file", reference_muscles, "--baseline",
                           "scaletool", "--write-baseline", given, "--force")
        assert (code, err) == (2, f"muscleopt: error: {given}: --write-baseline would overwrite "
                                  f"the input {given}\n")
    assert muscles.read_bytes() == before


def test_assess_command_convergence(tmp_path, capsys):
    code, out, err = run(capsys, "assess", LEG_REFERENCE, LEG_TARGET, "--n-error", "3",
                         "--convergence", "3:5", "--tolerance", "0.5", "--plots", tmp_path)
    assert code == 0, err
    assert "convergence over n_eval 3..5 (tolerance 0.5 %" in out
    assert (tmp_path / "convergence.png").exists()


@pytest.mark.parametrize("args, message", [
    (["--convergence", "9:5"], "--convergence must be FIRST:LAST"),
    (["--n-error", "1"], "--n-error must be an integer of at least 2"),
    (["--tolerance", "0"], "--tolerance must be a positive percentage"),
    (["--max-rmse", "-1"], "--max-rmse must be a non-negative finite number"),
    (["--max-mean-error-percent", "nan"], "--max-mean-error-percent must be a non-negative"),
    (["--report", "x.txt"], "--report must end in .csv or .json"),
    (["--muscles", "nothing*"], "matches nothing"),
])
def test_assess_command_mistakes_are_one_line(capsys, args, message):
    code, out, err = run(capsys, "assess", LEG_REFERENCE, LEG_TARGET, *args)
    assert code == 2 and message in err and err.count("\n") == 1, err
    assert out == ""


def test_plots_must_be_a_folder(tmp_path, capsys):
    afile = tmp_path / "file.png"
    afile.write_bytes(b"")
    code, _, err = run(capsys, "assess", LEG_REFERENCE, LEG_TARGET, "--plots", afile)
    assert code == 2 and "--plots must be a folder" in err and err.count("\n") == 1


def test_convergence_needs_exactly_one_model(capsys):
    code, _, err = run(capsys, "assess", LEG_REFERENCE, LEG_TARGET, LEG_TARGET,
                       "--convergence", "3:5")
    assert code == 2 and "exactly one MODEL" in err


def test_assess_never_writes_over_an_input_even_with_force(tmp_path, capsys):
    """As every command: an output that is an input is refused before any work,
    --force or not (it would replace the model being assessed)."""
    target = tmp_path / "target.osim"
    target.write_bytes(LEG_TARGET.read_bytes())
    before = target.read_bytes()
    code, out, err = run(capsys, "assess", LEG_REFERENCE, target, "--n-error", "2",
                         "--write-baseline", target, "--force")
    assert code == 2 and "would overwrite the input" in err and err.count("\n") == 1, err
    assert target.read_bytes() == before and out == ""


def test_assess_refuses_one_path_for_two_outputs_and_a_baseline_in_another_format(
        tmp_path, capsys):
    both = tmp_path / "both.csv"
    code, _, err = run(capsys, "assess", LEG_REFERENCE, LEG_TARGET, "--n-error", "2",
                       "--report", both, "--write-baseline", both)
    assert code == 2 and "given as both --report and --write-baseline" in err, err
    code, _, err = run(capsys, "assess", LEG_REFERENCE, LEG_TARGET, "--n-error", "2",
                       "--write-baseline", tmp_path / "baseline.csv")
    assert code == 2 and "give a name ending in .osim" in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


def test_every_muscle_gets_its_own_figure_file_whatever_its_name():
    """Muscle names that differ only in characters a file name cannot hold
    (spaces, non-ASCII letters) or in case (one file on macOS and Windows)
    must not share a figure file: the plots would be refused, or one lost."""
    from types import SimpleNamespace

    names = ["glut max", "glut_max", "μ1", "ν1", "Soleus", "soleus", "a/b", "a:b", "plain_r"]
    assessment = SimpleNamespace(models=[SimpleNamespace(
        muscles=[SimpleNamespace(muscle=name) for name in names])])
    files = [file for file, _ in figures(assessment)][2:]
    assert len({file.lower() for file in files}) == len(names), files
    assert files[-1] == "fiber_length_plain_r.png" and files[0] == "fiber_length_glut_max.png"
    assert "fiber_length_μ1.png" in files
    assert all("/" not in file and ":" not in file and file.endswith(".png") for file in files)
