"""The parameter mapping (issue 5): the peer toolbox's tests and OpenSim's own
numbers."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import opensim_or_skip, shared_model
from opensim_algorithm import opensim_fit, opensim_sample
from muscleopt.mapping.design import coordinate_samples, pose_grid
from muscleopt.mapping.scale import scale


def test_gait2392_onto_itself_returns_its_own_parameters():
    """The toolbox's TEST1: gait2392 onto itself with N=5."""
    path = shared_model("MuscleParamOptimizer-tests/gait2392_simbody.osim")
    result = scale(path, path, n_eval=5)
    assert len(result.optimized) == 92
    for muscle in result.optimized:
        assert muscle.optimal_fiber_length == pytest.approx(
            muscle.reference_optimal_fiber_length, abs=1e-10), muscle.muscle
        assert muscle.tendon_slack_length == pytest.approx(
            muscle.reference_tendon_slack_length, abs=1e-10), muscle.muscle
        assert muscle.method == "lstsq"
        assert muscle.fit.rmse < 1e-10


def test_gait10dof18musc_onto_its_scaled_subject_equals_opensim():
    """Every muscle of OpenSim's own scaled subject equals the same algorithm run
    through OpenSim 4.6's API, within 1e-6 relative."""
    opensim = opensim_or_skip()
    reference = shared_model("opensim-models/gait10dof18musc.osim")
    target = shared_model("opensim-models/gait10dof18musc_subject01.osim")
    result = scale(reference, target, n_eval=10)
    assert len(result.optimized) == 18
    groups: dict[tuple[str, ...], list] = {}
    for muscle in result.optimized:
        groups.setdefault(muscle.coordinates, []).append(muscle)
    worst = 0.0
    for coordinates, muscles in groups.items():
        grid = pose_grid(result.reference, coordinates, 10).given()
        names = [m.muscle for m in muscles]
        ours_sample = opensim_sample(opensim, reference, grid, names, equilibrate=True)
        their_target = opensim_sample(opensim, target, grid, names, equilibrate=False)
        for muscle in muscles:
            described = result.reference.muscles[muscle.muscle]
            solution, used = opensim_fit(ours_sample[muscle.muscle],
                                         their_target[muscle.muscle]["length"],
                                         described.optimal_fiber_length,
                                         described.tendon_slack_length,
                                         described.pennation_angle_at_optimal)
            assert used == muscle.poses_used, muscle.muscle
            ours = np.array([muscle.optimal_fiber_length, muscle.tendon_slack_length])
            relative = np.max(np.abs(ours - solution) / np.abs(solution))
            worst = max(worst, relative)
            assert relative < 1e-6, (muscle.muscle, ours, solution)
    print(f"gait10dof18musc -> subject01: 18 muscles, max relative difference to OpenSim {worst:.2e}")


def test_spanned_coordinates_are_those_that_change_the_length_in_opensim():
    opensim = opensim_or_skip()
    path = shared_model("opensim-models/gait10dof18musc.osim")
    result = scale(path, path, n_eval=3)
    model = result.reference
    for muscle in result.optimized:
        changes = []
        for name, coordinate in model.coordinates.items():
            if coordinate.locked:
                continue
            values = {name: np.linspace(*coordinate.range, 5)}
            length = opensim_sample(opensim, path, values, [muscle.muscle], False)[muscle.muscle]
            if np.ptp(length["length"]) > 1e-9:
                changes.append(name)
        assert set(muscle.coordinates) == set(changes), muscle.muscle


def test_grid_spacing_respects_min_increment():
    values = coordinate_samples(0.0, np.radians(10), 10, np.radians(2.5))
    assert values.size == 5
    assert np.min(np.diff(values)) >= np.radians(2.5) - 1e-12
    assert values[0] == 0.0 and values[-1] == pytest.approx(np.radians(10))
    assert coordinate_samples(0.0, 1.0, 7).size == 7


def test_muscle_spanning_two_branches_through_their_common_ancestor():
    """A muscle from one femur to the other crosses both hips (the peer
    toolbox crashes here): all six hip coordinates, through the pelvis."""
    import dataclasses
    from muscleopt.io import read_osim
    from muscleopt.kinematics.skeleton import build_skeleton
    from muscleopt.mapping.coordinates import spanned_coordinates

    model = read_osim(shared_model("opensim-models/gait2392_thelen2003muscle.osim"))
    right, left = model.muscles["add_long_r"], model.muscles["add_long_l"]
    across = dataclasses.replace(right, name="across", path=(right.path[-1], left.path[-1]))
    model = dataclasses.replace(model, muscles={**model.muscles, "across": across})
    span = spanned_coordinates(build_skeleton(model), "across")
    assert set(span.coordinates) == {"hip_flexion_r", "hip_adduction_r", "hip_rotation_r",
                                     "hip_flexion_l", "hip_adduction_l", "hip_rotation_l"}


def test_arnold_onto_lhdl_matches_the_published_toolbox_output():
    """The toolbox's TEST2: Arnold 2010 (reference) -> LHDL (target), N=10,
    against its published output; pect_r goes through the tendon-fraction
    fallback (published: 0.14995 / 0.0010021)."""
    from muscleopt.io import read_osim

    reference = shared_model("MuscleParamOptimizer-tests/test2_reference.osim")
    target = shared_model("MuscleParamOptimizer-tests/test2_target.osim")
    expected = read_osim(shared_model("MuscleParamOptimizer-tests/test2_expected.osim"))
    result = scale(reference, target, n_eval=10)
    assert len(result.optimized) == len(expected.muscles) == 27
    worst_lo = worst_ls = 0.0
    for muscle in result.optimized:
        published = expected.muscles[muscle.muscle]
        lo_error = abs(muscle.optimal_fiber_length / published.optimal_fiber_length - 1)
        ls_error = abs(muscle.tendon_slack_length - published.tendon_slack_length)
        worst_lo, worst_ls = max(worst_lo, lo_error), max(worst_ls, ls_error)
        assert lo_error < 0.002, muscle.muscle
        assert ls_error < max(0.005 * published.tendon_slack_length, 0.3e-3), muscle.muscle
    pect = next(m for m in result.muscles if m.muscle == "pect_r")
    assert pect.method == "tendon_fraction"
    assert [a[0] for a in pect.fit.attempts] == ["lstsq", "nnls", "tendon_fraction"]
    # The toolbox's log: lstsq l_s = -0.0084691 (ours -0.0084237), lsqnonneg l_s = 0.
    assert pect.fit.attempts[0][2] == pytest.approx(-0.0084691, abs=6e-5)
    assert pect.fit.attempts[1][2] == 0
    assert pect.optimal_fiber_length == pytest.approx(0.14995, rel=5e-4)
    assert pect.tendon_slack_length == pytest.approx(0.0010021, abs=5e-6)
    others = {m.method for m in result.optimized if m.muscle != "pect_r"}
    assert others == {"lstsq"}
    print(f"test2: 27 muscles, max l_o deviation {100 * worst_lo:.3f}%, "
          f"max l_s deviation {1000 * worst_ls:.3f} mm from the published output")


def test_scale_many_samples_the_reference_once_and_equals_scale():
    from muscleopt.mapping import scale as scale_module

    reference = shared_model("opensim-models/gait10dof18musc.osim")
    targets = [shared_model("opensim-models/gait10dof18musc_subject01.osim"), reference]
    calls = []
    original = scale_module.sample_reference

    def counting(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    scale_module.sample_reference = counting
    try:
        results = list(scale_module.scale_many(reference, targets, n_eval=4))
    finally:
        scale_module.sample_reference = original
    groups = len({m.coordinates for m in results[0].optimized})
    assert len(calls) == groups  # one sampling per coordinate group, shared by both targets
    single = scale(reference, targets[0], n_eval=4)
    for a, b in zip(results[0].muscles, single.muscles):
        assert a.optimal_fiber_length == b.optimal_fiber_length
        assert a.tendon_slack_length == b.tendon_slack_length
    for muscle in results[1].optimized:  # onto itself: its own values back
        assert muscle.optimal_fiber_length == pytest.approx(muscle.reference_optimal_fiber_length,
                                                            abs=1e-12)


def test_progress_counts_up_to_its_total_once():
    from muscleopt.mapping.scale import PROGRESS_STEPS

    path = shared_model("opensim-models/gait10dof18musc.osim")
    calls = []
    scale(path, path, n_eval=3, progress=lambda done, total: calls.append((done, total)))
    done = [d for d, _ in calls]
    assert done == sorted(done) and len({t for _, t in calls}) == 1
    assert calls[-1][0] == calls[-1][1] == 2 * PROGRESS_STEPS
    # Both halves report along the way: the reference's spans and samples, then each fit.
    assert len(calls) >= 2 * 18 and calls[0][0] < PROGRESS_STEPS // 2


def test_arnold_onto_lhdl_equals_the_algorithm_through_opensim():
    """Same job through OpenSim 4.6's API, at the grid's own poses (unclamped:
    OpenSim's assembler moves a clamped coordinate set at its range limit
    ~2e-5 rad inwards, which alone made 3.2e-5 of l_o and 12 um of l_s).
    Measured: l_o within 2.3e-6 relative, l_s within 1.2 um (sar_r, both), the
    rest of Schutte1993's 0.01 N stop in OpenSim's equilibria; both differ from
    the toolbox's published output (made with OpenSim 3) by the same few
    hundredths of a percent."""
    opensim = opensim_or_skip()
    reference = shared_model("MuscleParamOptimizer-tests/test2_reference.osim")
    target = shared_model("MuscleParamOptimizer-tests/test2_target.osim")
    result = scale(reference, target, n_eval=10)
    plain = [m for m in result.optimized if m.method == "lstsq"]
    coordinates = {m.coordinates for m in plain}
    assert len(coordinates) == 1  # every Arnold muscle here spans the hip only
    grid = pose_grid(result.reference, coordinates.pop(), 10).given()
    names = [m.muscle for m in plain]
    theirs = opensim_sample(opensim, reference, grid, names, equilibrate=True, unclamped=True)
    their_target = opensim_sample(opensim, target, grid, names, equilibrate=False,
                                  unclamped=True)
    worst_lo = worst_ls = 0.0
    for muscle in plain:
        described = result.reference.muscles[muscle.muscle]
        solution, used = opensim_fit(theirs[muscle.muscle], their_target[muscle.muscle]["length"],
                                     described.optimal_fiber_length,
                                     described.tendon_slack_length,
                                     described.pennation_angle_at_optimal)
        assert used == muscle.poses_used
        lo = abs(muscle.optimal_fiber_length / solution[0] - 1)
        ls = abs(muscle.tendon_slack_length - solution[1])
        worst_lo, worst_ls = max(worst_lo, lo), max(worst_ls, ls)
        # Just above the measured 2.3e-6 and 1.19e-6 m: OpenSim's 0.01 N stop, nothing else.
        assert lo < 3e-6 and ls < 1.5e-6, muscle.muscle
    print(f"test2 through OpenSim 4.6: {len(plain)} muscles, l_o within {worst_lo:.2e} relative, "
          f"l_s within {1e6 * worst_ls:.2f} um")


def test_muscles_the_target_lacks_or_cannot_move_are_skipped_with_a_reason(tmp_path):
    import re
    from muscleopt.io import read_osim

    reference = shared_model("opensim-models/gait10dof18musc.osim")
    text = shared_model("opensim-models/gait10dof18musc_subject01.osim").read_text()
    # The target loses soleus_l, and its right ankle coordinate has another name.
    text = re.sub(r'<Millard2012EquilibriumMuscle name="soleus_l">.*?</Millard2012EquilibriumMuscle>',
                  "", text, flags=re.S)
    text = text.replace("ankle_angle_r", "ankle_r_renamed")
    target = tmp_path / "target.osim"
    target.write_text(text)
    result = scale(reference, target, n_eval=3)
    by_name = {m.muscle: m for m in result.muscles}
    assert by_name["soleus_l"].status == "skipped"
    assert by_name["soleus_l"].reason == "not in the target model"
    for name in ("soleus_r", "tib_ant_r", "gastroc_r"):
        assert by_name[name].status == "skipped"
        assert "ankle_angle_r" in by_name[name].reason and "target lacks" in by_name[name].reason
    assert by_name["soleus_r"].fit is None
    assert by_name["hamstrings_r"].status == "optimized"
    written = target.with_name("written.osim")
    written.write_bytes(result.model_bytes())
    original, after = read_osim(target), read_osim(written)
    for name in ("soleus_r", "tib_ant_r", "gastroc_r"):  # left as they were
        assert after.muscles[name].optimal_fiber_length == original.muscles[name].optimal_fiber_length
    assert after.muscles["hamstrings_r"].optimal_fiber_length != \
        original.muscles["hamstrings_r"].optimal_fiber_length


def test_a_coordinate_whose_effect_vanishes_in_the_default_pose_is_still_spanned():
    """A path from a pelvis point on the hip-rotation axis (in the default
    pose) to an off-axis femur point: hip rotation leaves its length unchanged
    at the default pose, not once the hip is flexed."""
    import dataclasses
    from conftest import SAMPLE_MODELS
    from muscleopt.io import read_osim
    from muscleopt.kinematics.skeleton import build_skeleton
    from muscleopt.mapping.coordinates import spanned_coordinates

    model = read_osim(SAMPLE_MODELS / "leg_reference.osim")
    hip = next(j for j in model.joints if j.name == "hip_r")
    assert tuple(hip.rotations[2].axis) == (0.0, 1.0, 0.0)
    offset = hip.parent.offset
    on_axis = offset.translation + offset.rotation @ np.array([0.0, 0.15, 0.0])
    template = model.muscles["glut_med_r"]
    start = dataclasses.replace(template.path[0], location=on_axis, frame=hip.parent.__class__(
        hip.parent.body))
    end = dataclasses.replace(template.path[-1], location=np.array([0.04, -0.2, 0.03]))
    probe = dataclasses.replace(template, name="probe", path=(start, end), wraps=())
    model = dataclasses.replace(model, muscles={**model.muscles, "probe": probe})
    span = spanned_coordinates(build_skeleton(model), "probe")
    assert "hip_rotation_r" in span.coordinates
    assert set(span.coordinates) == {"hip_flexion_r", "hip_adduction_r", "hip_rotation_r"}


def test_rajagopal_onto_itself_returns_its_own_parameters():
    """80 Millard muscles over 40 wrap cylinders and two patella couplers,
    spanning up to 4 coordinates."""
    path = shared_model("opensim-models/Rajagopal2016.osim")
    result = scale(path, path, n_eval=3)
    assert len(result.optimized) == 80
    assert max(len(m.coordinates) for m in result.optimized) == 4
    for muscle in result.optimized:
        assert muscle.optimal_fiber_length == pytest.approx(
            muscle.reference_optimal_fiber_length, abs=1e-12), muscle.muscle
        assert muscle.tendon_slack_length == pytest.approx(
            muscle.reference_tendon_slack_length, abs=1e-12), muscle.muscle


def test_rajagopal_glmax1_residual_is_opensims_far_side_wrap(tmp_path):
    """Rajagopal2016's glmax1_r onto a copy scaled by OpenSim's Model::scale leaves an
    11 mm rms residual at N=10 (the next worst muscle 2.2 mm). Not the fit: in 5 of the
    1000 poses, all at a range limit, one model's path goes round the far side of its
    quadrant-constrained (-x) cylinder Gmax1_at_pelvis_r, 5 to 19 cm longer than the
    straight path, and the other model's does not. OpenSim's lengths there are ours;
    without those 5 poses the residual is 2.4 mm."""
    import dataclasses

    from opensim_scaling import opensim_scaled_copy
    from muscleopt.io import read_osim
    from muscleopt.mapping.fit import fit_parameters
    from muscleopt.mapping.scale import plan_reference
    from muscleopt.mapping.settings import ScaleSettings
    from muscleopt.mapping.sample import sample_model

    opensim = opensim_or_skip()
    source = shared_model("opensim-models/Rajagopal2016.osim")
    # benchmarks/convergence.py's factors for the two bodies glmax1_r's path and wrap are on
    scaled = opensim_scaled_copy(opensim, source, {"pelvis": (1.04, 0.96, 1.09),
                                                   "femur_r": (1.08, 1.12, 1.05)},
                                 tmp_path / "scaled.osim")
    name = "glmax1_r"
    reference, target = read_osim(source), read_osim(scaled)
    settings = ScaleSettings(muscles=(name,), n_eval=10)
    result = scale(reference, target, settings)
    assert result.muscles[0].fit.rmse == pytest.approx(11.03e-3, abs=0.05e-3)
    # The report says so: a few poses carry the residual.
    assert any(w.startswith("10 of 1000 poses dominate the residual (11 mm RMS")
               for w in result.muscles[0].warnings), result.muscles[0].warnings

    sample = plan_reference(reference, settings).samples[name]
    poses = sample.design.given()

    def lengths(model, wrapped=True):
        if not wrapped:
            muscle = dataclasses.replace(model.muscles[name], wraps=())
            model = dataclasses.replace(model, muscles={**model.muscles, name: muscle})
        return sample_model(model, poses, muscles=[name], equilibrium=False).mtl.to_numpy()

    ours = {"reference": lengths(reference), "target": lengths(target)}
    far = {key: ours[key] - lengths(model, wrapped=False) > 0.05
           for key, model in (("reference", reference), ("target", target))}
    flips = far["reference"] ^ far["target"]
    assert np.count_nonzero(flips) == 5
    at_limit = np.zeros(flips.size, dtype=bool)
    for coordinate, values in poses.items():
        low, high = reference.coordinates[coordinate].range
        at_limit |= np.isclose(values, low, atol=1e-12) | np.isclose(values, high, atol=1e-12)
    assert at_limit[flips].all()
    extra = (ours["reference"] - lengths(reference, wrapped=False))[far["reference"]]
    assert 0.05 < extra.min() and extra.max() < 0.2
    flipped = {coordinate: values[flips] for coordinate, values in poses.items()}
    for key, path in (("reference", source), ("target", scaled)):
        theirs = opensim_sample(opensim, path, flipped, [name], False, unclamped=True)[name]
        np.testing.assert_allclose(ours[key][flips], theirs["length"], rtol=0, atol=1e-12)

    keep = sample.used & ~flips
    without = fit_parameters(sample.fiber_on_tendon[keep], sample.normalized_tendon_length[keep],
                             ours["target"][keep], sample.tendon_length[keep],
                             sample.musculotendon_length[keep])
    assert without.rmse == pytest.approx(2.39e-3, abs=0.02e-3)


def test_muscles_over_a_coordinate_the_target_locks_or_couples_are_skipped():
    """A coordinate the reference samples but the target locks (it stays at its
    default) or drives by a coupler (it follows another coordinate) cannot take
    the sampled values in the target: fitting its muscles would map the
    reference's range onto lengths of other poses. They are skipped, saying why;
    the other muscles get the values they get without the change."""
    from dataclasses import replace

    from muscleopt.io.models import read_model
    from muscleopt.model.description import CoordinateCoupler, Source
    from muscleopt.model.functions import LinearFunction

    reference = read_model("sample_models/leg_reference.osim")
    target = read_model("sample_models/leg_target.osim")
    plain = {m.muscle: m for m in scale(reference, target, n_eval=4).muscles}
    coordinates = dict(target.coordinates)
    coordinates["knee_angle_r"] = replace(coordinates["knee_angle_r"], locked=True)
    locked = replace(target, coordinates=coordinates)
    coupler = CoordinateCoupler("ankle_follows_knee", "ankle_angle_r", ("knee_angle_r",),
                                LinearFunction(0.1, 0.0), Source("test"))
    coupled = replace(target, couplers=target.couplers + (coupler,))
    for model, coordinate, words in ((locked, "knee_angle_r", "is locked in the target"),
                                     (coupled, "ankle_angle_r", "a coupler drives in the target")):
        result = {m.muscle: m for m in scale(reference, model, n_eval=4).muscles}
        for name, muscle in result.items():
            if coordinate in muscle.coordinates or coordinate in plain[name].coordinates:
                assert muscle.status == "skipped", name
                assert coordinate in muscle.reason and words in muscle.reason, muscle.reason
            else:
                assert muscle.status == "optimized", name
                assert muscle.optimal_fiber_length == plain[name].optimal_fiber_length
    assert result["soleus_r"].status == "skipped" and result["vas_lat_r"].status == "optimized"


def test_a_skipped_muscle_of_the_target_reports_the_values_it_keeps():
    """A muscle skipped before its fit (here: its coordinate is locked in the
    target) still has its reference and target values in the report: the new
    values of a skipped muscle are the target's own, as written."""
    from dataclasses import replace

    from muscleopt.io.models import read_model

    reference = read_model("sample_models/leg_reference.osim")
    target = read_model("sample_models/leg_target.osim")
    coordinates = dict(target.coordinates)
    coordinates["ankle_angle_r"] = replace(coordinates["ankle_angle_r"], locked=True)
    result = scale(reference, replace(target, coordinates=coordinates), n_eval=3,
                   muscles=("soleus_r", "vas_lat_r"))
    row = result.report().set_index("muscle").loc["soleus_r"]
    own, theirs = target.muscles["soleus_r"], reference.muscles["soleus_r"]
    assert row.status == "skipped" and "locked" in row.reason
    assert row.target_optimal_fiber_length_before == own.optimal_fiber_length
    assert row.optimal_fiber_length == own.optimal_fiber_length
    assert row.tendon_slack_length == own.tendon_slack_length
    assert row.reference_optimal_fiber_length == theirs.optimal_fiber_length
    assert row.optimal_fiber_length_change_percent == 0.0
    assert row.coordinates == "ankle_angle_r"
