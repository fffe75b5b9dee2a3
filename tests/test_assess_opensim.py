"""muscleopt assess against OpenSim 4.6 itself: the toolbox's metrics
(assessMuscleMapping.m) computed on normalized fiber lengths from OpenSim's
own equilibrateMuscles at the same grids; the Scale-tool baseline against
OpenSim's own Model::scale."""
from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from conftest import opensim_or_skip, shared_model
from opensim_algorithm import opensim_sample

from muscleopt.assess import assess_models, scaletool_parameters
from muscleopt.io.models import read_model
from muscleopt.mapping.design import pose_grid


def toolbox_metrics(reference: np.ndarray, model: np.ndarray, pennation_angle_at_optimal: float):
    """assessMuscleMapping.m on OpenSim's samples: keep poses whose reference
    value is above max(0.5, sin a_o / sin acos 0.1), then its formulas."""
    from scipy import stats

    keep = reference > max(0.5, math.sin(pennation_angle_at_optimal) / math.sin(math.acos(0.1)))
    reference, model = reference[keep], model[keep]
    difference = reference - model
    relative = np.abs(difference) / reference
    r, p = stats.pearsonr(reference, model)
    return {"poses_used": int(keep.sum()),
            "rmse": math.sqrt(np.sum(difference ** 2) / reference.size),
            "max_error_percent": 100 * relative.max(), "min_error_percent": 100 * relative.min(),
            "mean_error_percent": 100 * relative.mean(),
            "sd_error_percent": 100 * np.std(relative, ddof=1),
            "pearson_r": r, "p_value": p}


def _worst(worst, ours, expected):
    worst["rmse"] = max(worst["rmse"], abs(ours.rmse - expected["rmse"]))
    worst["pearson_r"] = max(worst["pearson_r"], abs(ours.pearson_r - expected["pearson_r"]))
    for field in ("mean_error_percent", "sd_error_percent", "max_error_percent",
                  "min_error_percent"):
        worst["percent"] = max(worst["percent"], abs(getattr(ours, field) - expected[field]))


def compare_with_opensim(opensim, reference_path, model_path, n_error, muscles=None):
    """Worst differences of every metric between muscleopt and the toolbox's
    formulas on (a) OpenSim's normalized fiber lengths, (b) muscleopt's
    equilibrium of OpenSim's musculotendon lengths."""
    from muscleopt.mechanics import equilibrate

    options = {"muscles": muscles} if muscles else {}
    assessment = assess_models(reference_path, [model_path], n_error=n_error, **options)
    [result] = assessment.models
    reference = assessment.reference
    groups: dict[tuple[str, ...], list] = {}
    for muscle in result.assessed:
        groups.setdefault(muscle.coordinates, []).append(muscle)
    worst = {"rmse": 0.0, "pearson_r": 0.0, "percent": 0.0}
    worst_lengths = dict(worst)
    for coordinates, assessed in groups.items():
        grid = pose_grid(reference, coordinates, n_error).given()
        names = [m.muscle for m in assessed]
        theirs_reference, theirs_model = (
            opensim_sample(opensim, path, grid, names, equilibrate=True, unclamped=True)
            for path in (reference_path, model_path))
        for muscle in assessed:
            name = muscle.muscle
            pennation = reference.muscles[name].pennation_angle_at_optimal
            expected = toolbox_metrics(theirs_reference[name]["normalized_fiber_length"],
                                       theirs_model[name]["normalized_fiber_length"], pennation)
            assert muscle.metrics.poses_used == expected["poses_used"], name
            _worst(worst, muscle.metrics, expected)
            fibers = [np.asarray(equilibrate(model.muscles[name], sample[name]["length"])
                                 .normalized_fiber_length)
                      for model, sample in ((reference, theirs_reference),
                                            (result.model, theirs_model))]
            _worst(worst_lengths, muscle.metrics, toolbox_metrics(*fibers, pennation))
    return worst, worst_lengths, len(result.assessed)


def test_gait10dof18musc_subject01_metrics_equal_opensim():
    """All 18 muscles at N_error = 3: RMSE and r within 1e-6, percentages
    within 1e-4 points of the same metrics on OpenSim 4.6's equilibria."""
    opensim = opensim_or_skip()
    reference = shared_model("opensim-models/gait10dof18musc.osim")
    target = shared_model("opensim-models/gait10dof18musc_subject01.osim")
    worst, worst_lengths, count = compare_with_opensim(opensim, reference, target, 3)
    assert count == 18
    for differences in (worst, worst_lengths):
        assert (differences["rmse"] < 1e-6 and differences["pearson_r"] < 1e-6
                and differences["percent"] < 1e-4), differences
    print(f"gait10dof18musc -> subject01, N_error 3, 18 muscles: RMSE within "
          f"{worst['rmse']:.1e}, r within {worst['pearson_r']:.1e}, percentages within "
          f"{worst['percent']:.1e} points of OpenSim 4.6 (on its lengths: "
          f"{worst_lengths['rmse']:.1e}, {worst_lengths['pearson_r']:.1e}, "
          f"{worst_lengths['percent']:.1e})")


def test_test2_published_output_metrics_equal_opensim():
    """A few Schutte1993 muscles of Arnold (test2_reference) against the
    toolbox's published output, N_error = 4, through OpenSim 4.6: RMSE and r
    within 1e-6, percentages within 1e-4 points, both on OpenSim's equilibria
    and on muscleopt's equilibrium of OpenSim's lengths. (The poses are set in
    OpenSim unclamped: its assembler, which runs because Arnold has couplers,
    moves clamped coordinates at their range limits 2e-5 rad inwards.)"""
    opensim = opensim_or_skip()
    reference = shared_model("MuscleParamOptimizer-tests/test2_reference.osim")
    expected = shared_model("MuscleParamOptimizer-tests/test2_expected.osim")
    worst, worst_lengths, count = compare_with_opensim(
        opensim, reference, expected, 4, muscles=("sar_r", "quad_fem_r", "glut_min1_r"))
    assert count == 3
    for differences in (worst, worst_lengths):
        assert (differences["rmse"] < 1e-6 and differences["pearson_r"] < 1e-6
                and differences["percent"] < 1e-4), differences
    print(f"test2 reference -> published output, N_error 4, 3 muscles: on OpenSim's lengths "
          f"RMSE within {worst_lengths['rmse']:.1e}, r within {worst_lengths['pearson_r']:.1e}, "
          f"percentages within {worst_lengths['percent']:.1e} points; on OpenSim's equilibria "
          f"{worst['rmse']:.1e}, {worst['pearson_r']:.1e}, {worst['percent']:.1e}")


# OpenSim's Model::scale (what its Scale tool calls) in its own process:
# scaling through the Python bindings can crash the interpreter afterwards.
SCALE_SCRIPT = textwrap.dedent("""
    import sys
    import opensim
    from lxml import etree
    opensim.Logger.setLevelString("error")
    reference, scaled, output = sys.argv[1:4]
    scale_set = opensim.ScaleSet()
    for body in etree.parse(scaled).iter("Body"):
        factors = body.find(".//attached_geometry/Mesh/scale_factors")
        if factors is None:
            continue
        scale = opensim.Scale()
        scale.setSegmentName(body.get("name"))
        scale.setScaleFactors(opensim.Vec3(*[float(v) for v in factors.text.split()]))
        scale.setApply(True)
        scale_set.cloneAndAppend(scale)
    model = opensim.Model(reference)
    state = model.initSystem()
    model.scale(state, scale_set, True, -1.0)
    model.printToXML(output)
""")


def test_scaletool_baseline_equals_opensims_model_scale(tmp_path):
    """gait10dof18musc scaled by OpenSim 4.6's Model::scale with the body
    scale factors of OpenSim's subject01: muscleopt's rule, applied to the
    scaled geometry, gives OpenSim's l_o and l_s within 1e-9 relative."""
    opensim_or_skip()
    reference_path = shared_model("opensim-models/gait10dof18musc.osim")
    subject = shared_model("opensim-models/gait10dof18musc_subject01.osim")
    scaled_path = tmp_path / "scaled_by_opensim.osim"
    subprocess.run([sys.executable, "-c", SCALE_SCRIPT, str(reference_path), str(subject),
                    str(scaled_path)], check=True, timeout=300)
    reference, scaled = read_model(reference_path), read_model(scaled_path)
    ours = scaletool_parameters(reference, scaled)
    assert len(ours) == 18
    worst = 0.0
    for name, values in ours.items():
        for field in ("optimal_fiber_length", "tendon_slack_length"):
            theirs = getattr(scaled.muscles[name], field)
            worst = max(worst, abs(values[field] / theirs - 1))
    assert worst < 1e-9, worst
    print(f"Scale-tool rule vs OpenSim 4.6 Model::scale: 18 muscles within {worst:.1e} relative")


def test_scaletool_baseline_on_the_shared_subject01_file():
    """The shared subject01 file was made by the Scale tool but stores its
    scaled geometry (path points, joint frames, scale factors) with 6
    significant digits while l_o and l_s kept full precision: the rule on the
    stored geometry is within 3e-6 of the file's values (OpenSim 4.6 reading
    both files gives the same ratios), l_o and l_s with one factor per muscle."""
    reference = read_model(shared_model("opensim-models/gait10dof18musc.osim"))
    subject = read_model(shared_model("opensim-models/gait10dof18musc_subject01.osim"))
    ours = scaletool_parameters(reference, subject)
    worst = 0.0
    for name, values in ours.items():
        lo = values["optimal_fiber_length"] / subject.muscles[name].optimal_fiber_length
        ls = values["tendon_slack_length"] / subject.muscles[name].tendon_slack_length
        assert lo == pytest.approx(ls, rel=1e-12)  # one factor per muscle, as in the file
        worst = max(worst, abs(lo - 1))
    assert 1e-7 < worst < 3e-6, worst
