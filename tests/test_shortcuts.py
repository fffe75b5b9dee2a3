"""The speed shortcuts of issue 29 (mapping, mechanics) give the values of the
long way, bit for bit: spans probed for many muscles at once, spline curves
evaluated at x, x ± h in one call, a rigid tendon's fiber length without its
forces, the dominant-poses check without a sort."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import SAMPLE_MODELS, shared_model


def _leg_with_probe():
    """The sample leg with a muscle whose hip rotation shows only away from
    the default pose (the second, random-background pass), among muscles
    with the same candidates (test_scale's probe)."""
    from muscleopt.io import read_osim

    model = read_osim(SAMPLE_MODELS / "leg_reference.osim")
    hip = next(j for j in model.joints if j.name == "hip_r")
    offset = hip.parent.offset
    on_axis = offset.translation + offset.rotation @ np.array([0.0, 0.15, 0.0])
    template = model.muscles["glut_med_r"]
    start = dataclasses.replace(template.path[0], location=on_axis,
                                frame=hip.parent.__class__(hip.parent.body))
    end = dataclasses.replace(template.path[-1], location=np.array([0.04, -0.2, 0.03]))
    probe = dataclasses.replace(template, name="probe", path=(start, end), wraps=())
    # Hip centre to hip centre: no coordinate changes its length (all skipped).
    Frame = hip.parent.__class__
    still = dataclasses.replace(template, name="still", wraps=(), path=(
        dataclasses.replace(template.path[0], location=offset.translation,
                            frame=Frame(hip.parent.body)),
        dataclasses.replace(template.path[-1], location=hip.child.offset.translation,
                            frame=Frame(hip.child.body))))
    return dataclasses.replace(model, muscles={**model.muscles, "probe": probe, "still": still})


@pytest.mark.parametrize("which", ["leg+probe", "gait2392"])
def test_spans_probed_together_are_each_muscles_own(which):
    from muscleopt.io import read_osim
    from muscleopt.kinematics.skeleton import build_skeleton
    from muscleopt.mapping.coordinates import (candidate_coordinates, spanned_coordinates,
                                               spanned_coordinates_of)

    model = (_leg_with_probe() if which == "leg+probe"
             else read_osim(shared_model("MuscleParamOptimizer-tests/gait2392_simbody.osim")))
    skeleton = build_skeleton(model)
    names = list(model.muscles)
    known = []
    together = spanned_coordinates_of(skeleton, names, known=known.append)
    assert sorted(known) == sorted(names)  # each muscle reported once
    alone = {name: spanned_coordinates(skeleton, name) for name in names}
    assert together == alone
    groups = {tuple(candidate_coordinates(model, model.muscles[n])[0]) for n in names}
    assert len(groups) < len(names)  # muscles did share their probes
    if which == "leg+probe":
        assert "hip_rotation_r" in together["probe"].coordinates
        assert together["still"].coordinates == ()
        assert together["glut_med_r"].coordinates == together["probe"].coordinates


def test_spans_of_restricted_coordinates_probed_together():
    from muscleopt.kinematics.skeleton import build_skeleton
    from muscleopt.mapping.coordinates import spanned_coordinates, spanned_coordinates_of

    model = _leg_with_probe()
    skeleton = build_skeleton(model)
    restrict = {"hip_flexion_r", "knee_angle_r"}
    together = spanned_coordinates_of(skeleton, list(model.muscles), restrict)
    assert together == {n: spanned_coordinates(skeleton, n, restrict) for n in model.muscles}
    assert ("hip_adduction_r", "not among the requested coordinates") in together["probe"].skipped


def _spline_curves():
    from muscleopt.mechanics.curves import FunctionCurve
    from muscleopt.mechanics.muscles import DEFAULT_ACTIVE_FORCE_LENGTH, DEFAULT_TENDON_FORCE_LENGTH
    from muscleopt.model.functions import GCVSpline, MultiplierFunction, SimmSpline

    active = SimmSpline.fit(*DEFAULT_ACTIVE_FORCE_LENGTH)
    tendon = SimmSpline.fit(*DEFAULT_TENDON_FORCE_LENGTH)
    gcv = GCVSpline.fit(*DEFAULT_ACTIVE_FORCE_LENGTH, half_order=3)
    return [FunctionCurve(active, lower=0.0), FunctionCurve(tendon, shift=1.0, zero_below=1.0),
            FunctionCurve(MultiplierFunction(active, 2.0), lower=0.1, upper=1.5),
            FunctionCurve(active), FunctionCurve(active, zero_below=0.8),
            FunctionCurve(gcv, lower=0.0)]


@pytest.mark.parametrize("shape", [(), (7,), (3, 5), (2000,)])
def test_spline_curve_value_and_slope_are_three_evaluations(shape):
    rng = np.random.default_rng(29)
    x = rng.uniform(-0.5, 2.5, shape)
    if x.ndim:
        x.flat[0] = np.nan
    for curve in _spline_curves():
        h = curve._step
        value, slope = curve.value_and_derivative(x)
        assert np.array_equal(value, curve._value(x), equal_nan=True)
        expected = (curve._value(x + h) - curve._value(x - h)) / (2 * h)
        assert np.array_equal(slope, expected, equal_nan=True)
        assert np.shape(value) == np.shape(slope) == shape
        # The old _value: clip, then zero below.
        old = np.where(x < curve.zero_below, 0.0, np.clip(np.asarray(
            curve.function(x - curve.shift), dtype=float), curve.lower, curve.upper))
        assert np.array_equal(curve(x), old, equal_nan=True)
        assert np.array_equal(value, old, equal_nan=True)


def test_default_splines_are_fitted_once():
    from muscleopt.mechanics.muscles import DEFAULT_PASSIVE_FORCE_LENGTH
    from muscleopt.mechanics.properties import function_property
    from muscleopt.model.functions import SimmSpline

    first = function_property({}, "passive_force_length_curve", DEFAULT_PASSIVE_FORCE_LENGTH)
    assert function_property({}, "other", DEFAULT_PASSIVE_FORCE_LENGTH) is first
    fresh = SimmSpline.fit(*DEFAULT_PASSIVE_FORCE_LENGTH)
    for field in ("x", "y", "b", "c", "d"):
        assert np.array_equal(getattr(first, field), getattr(fresh, field))
    given = SimmSpline.fit((0.0, 1.0, 2.0), (0.0, 1.0, 0.0))
    assert function_property({"curve": given}, "curve", DEFAULT_PASSIVE_FORCE_LENGTH) is given


@pytest.mark.parametrize("relative", ["opensim-models/Rajagopal2016.osim",
                                      "MuscleParamOptimizer-tests/test2_target.osim"])
def test_equilibrium_fiber_length_is_the_equilibriums(relative):
    from muscleopt.io import read_osim
    from muscleopt.mechanics.muscles import equilibrate, equilibrium_fiber_length, mechanics_of

    model = read_osim(shared_model(relative))
    rng = np.random.default_rng(2016)
    rigid = 0
    for muscle in model.muscles.values():
        whole = muscle.optimal_fiber_length + muscle.tendon_slack_length
        length = whole * rng.uniform(0.2, 1.8, 300)
        length[:3] = np.nan, np.inf, 0.0
        for overrides in ({}, dict(optimal_fiber_length=0.9 * muscle.optimal_fiber_length,
                                   tendon_slack_length=1.1 * muscle.tendon_slack_length)):
            full = equilibrate(muscle, length, 1.0, **overrides)
            fiber, converged = equilibrium_fiber_length(muscle, length, 1.0, **overrides)
            assert np.array_equal(fiber, full.normalized_fiber_length, equal_nan=True), muscle.name
            assert np.array_equal(converged, full.converged), muscle.name
        rigid += mechanics_of(muscle).rigid_tendon
    if "Rajagopal" in relative:
        assert rigid > 30  # the shortcut was taken


def _dominant_by_sorting(residual):
    """dominant_poses as it was: the stable sort, always."""
    from muscleopt.mapping import fit

    squares = np.asarray(residual, dtype=float) ** 2
    poses = squares.size
    if poses < 100:
        return None
    rmse = float(np.sqrt(squares.mean()))
    if not rmse > fit.NEGLIGIBLE_RMSE:
        return None
    count = max(1, int(np.ceil(fit.DOMINANT_FRACTION * poses)))
    order = np.argsort(squares, kind="stable")[::-1]
    without = float(np.sqrt(squares[order[count:]].mean()))
    if without >= fit.DOMINATED_BELOW * rmse:
        return None
    return fit.DominantPoses(count, poses, rmse, without, tuple(int(i) for i in order[:count]))


def test_dominant_poses_without_the_sort_decide_as_the_sort():
    from muscleopt.mapping.fit import DOMINATED_BELOW, dominant_poses

    rng = np.random.default_rng(1)
    cases = []
    for trial in range(3000):
        size = int(rng.integers(90, 2500))
        residual = rng.normal(size=size) * 10 ** rng.uniform(-8, -1)
        residual[:int(rng.integers(0, 40))] *= rng.uniform(1, 40)
        if trial % 9 == 0:
            residual[int(rng.integers(size))] = np.inf
        cases.append(residual)
    # At the bound: the rest's RMS exactly DOMINATED_BELOW of the whole, a tie.
    rest, count = np.full(990, 1e-3), 10
    whole2 = 1e-6 / DOMINATED_BELOW ** 2  # rmse^2 such that the rest's mean is the bound
    top = np.sqrt((whole2 * 1000 - 990e-6) / count)
    cases.append(np.concatenate([np.full(count, top), rest]))
    dominated = 0
    for residual in cases:
        expected = _dominant_by_sorting(residual)
        assert dominant_poses(residual) == expected
        dominated += expected is not None
    assert 0 < dominated < len(cases)
