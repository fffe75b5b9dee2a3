"""Motion input, filtering and differentiation as OpenSim's InverseDynamicsTool,
and inverse dynamics of the arm26 motion against OpenSim's own output
(issue 13, items 2 and 3)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import opensim_or_skip, shared_model
from muscleopt.errors import UserError
from muscleopt.io import read_osim
from muscleopt.io.motion import Motion, read_motion
from muscleopt.kinematics.dynamics import build_dynamics, inverse_dynamics
from muscleopt.kinematics.motion import coordinate_trajectories, filter_motion, pad
from muscleopt.kinematics.skeleton import build_skeleton

FOLDER = "opensim-static-optimization/"
ROOT = Path(__file__).resolve().parents[1]


def test_arm26_inverse_dynamics_equal_opensim_tool_output():
    """The setup's motion, 6 Hz cutoff, time 0-1: every frame's moments within
    1e-3 N m of OpenSim 4.6's arm26_InverseDynamics.sto, at its own times."""
    model = read_osim(shared_model("opensim-models/arm26.osim"))
    motion = read_motion(shared_model(FOLDER + "arm26_InverseKinematics.mot"))
    expected = read_motion(shared_model(FOLDER + "arm26_InverseDynamics.sto"))
    assert motion.in_degrees  # a SIMM .mot without a version line
    trajectories = coordinate_trajectories(model, motion, cutoff=6.0, start=0.0, end=1.0)
    np.testing.assert_allclose(trajectories.time, expected.time, rtol=0, atol=1e-12)
    skeleton = build_skeleton(model)
    forces = inverse_dynamics(build_dynamics(skeleton), trajectories.values,
                              trajectories.speeds, trajectories.accelerations)
    worst = 0.0
    for name in skeleton.coordinate_names:
        error = np.abs(forces.of(name) - expected.column(f"{name}_moment"))
        worst = max(worst, error.max())
    print(f"arm26: {expected.time.size} frames, max |ours - OpenSim| = {worst:.2e} N m")
    assert worst < 1e-6  # the issue asks 1e-3


def test_filtered_motion_equals_opensim_storage():
    opensim = opensim_or_skip()
    path = shared_model(FOLDER + "arm26_InverseKinematics.mot")
    motion = read_motion(path)
    storage = opensim.Storage(str(path))
    storage.pad(storage.getSize() // 2)
    storage.lowpassIIR(6.0)
    time, values = filter_motion(motion.time, motion.values, 6.0)
    assert storage.getSize() == time.size
    expected_time = np.array([storage.getStateVector(i).getTime() for i in range(time.size)])
    np.testing.assert_allclose(time, expected_time, rtol=0, atol=1e-15)
    for c, label in enumerate(motion.labels):
        expected = np.array([storage.getStateVector(i).getData().get(c)
                             for i in range(time.size)])
        error = np.abs(values[:, c] - expected).max()
        assert error < 1e-8 * max(1.0, np.abs(expected).max()), (label, error)


def test_speeds_and_accelerations_equal_opensim_splines():
    opensim = opensim_or_skip()
    model = read_osim(shared_model("opensim-models/arm26.osim"))
    path = shared_model(FOLDER + "arm26_InverseKinematics.mot")
    storage = opensim.Storage(str(path))
    storage.pad(storage.getSize() // 2)
    storage.lowpassIIR(6.0)
    splines = opensim.GCVSplineSet(5, storage)
    trajectories = coordinate_trajectories(model, read_motion(path), 6.0, 0.0, 1.0)
    for j, name in enumerate(trajectories.coordinates):
        spline = splines.get(name)
        for order, ours in enumerate((trajectories.values, trajectories.speeds,
                                      trajectories.accelerations)):
            expected = np.array([spline.calcDerivative([0] * order, opensim.Vector(1, t))
                                 if order else spline.calcValue(opensim.Vector(1, t))
                                 for t in trajectories.time])
            # Degrees in OpenSim's storage (converted after filtering).
            expected = np.radians(expected)
            error = np.abs(ours[:, j] - expected).max()
            print(f"{name} derivative {order}: max error {error:.1e}")
            assert error < 1e-9 * max(1.0, np.abs(expected).max()), (name, order, error)


def test_pad_reflects_and_negates():
    signal = np.array([1.0, 2.0, 4.0, 7.0])
    np.testing.assert_array_equal(pad(signal, 2), [-2.0, 0.0, 1.0, 2.0, 4.0, 7.0, 10.0, 12.0])


def test_motion_reader_full_paths_and_errors(tmp_path):
    good = tmp_path / "states.sto"
    good.write_text("states\nversion=1\ninDegrees=no\nendheader\n"
                    "time\t/jointset/r_elbow/r_elbow_flex/value\t/jointset/r_elbow/r_elbow_flex/speed\n"
                    "0\t0.1\t0\n0.01\t0.2\t0\n")
    motion = read_motion(good)
    assert motion.labels == ("r_elbow_flex", "/jointset/r_elbow/r_elbow_flex/speed")
    assert not motion.in_degrees
    np.testing.assert_array_equal(motion.column("r_elbow_flex"), [0.1, 0.2])
    bad = tmp_path / "bad.mot"
    bad.write_text("x\nversion=1\nendheader\ntime\ta\n0\t1\n0.1\tnope\n")
    with pytest.raises(UserError, match=r"bad.mot:6: a row must hold numbers"):
        read_motion(bad)
    bad.write_text("x\ntime\ta\n0\t1\n")
    with pytest.raises(UserError, match="endheader"):
        read_motion(bad)
    bad.write_text("x\nversion=1\nendheader\ntime\ta\n0\t1\t2\n")
    with pytest.raises(UserError, match="3 values for 2 columns"):
        read_motion(bad)
    bad.write_text("x\nversion=1\nendheader\ntime\ta\n\n  \n")
    with pytest.raises(UserError, match="no rows of data"):
        read_motion(bad)
    bad.write_text("x\nversion=1\nendheader\ntime\ta\n0\t1\n# 0.1\t2\n")
    with pytest.raises(UserError, match=r"bad.mot:6: a row must hold numbers"):
        read_motion(bad)


def test_lowpass_resampling_is_capped_as_opensim(tmp_path):
    """A stray tiny time step (1e-6 s in a 1 kHz file) would resample 2 s of
    padded data at 1e-6 s: OpenSim caps the samples at MAX_RESAMPLE_SIZE
    (100,000) and filters at the raised step. Same rows, same values."""
    opensim = opensim_or_skip()
    time = np.concatenate([[0.0, 1e-6], np.arange(1, 1001) * 1e-3])
    values = np.sin(2 * np.pi * 1.5 * time) + 0.01 * np.sin(2 * np.pi * 40 * time)
    path = tmp_path / "motion.sto"
    lines = ["motion", "version=1", f"nRows={time.size}", "nColumns=2", "inDegrees=no",
             "endheader", "time\tq"] + [f"{t:.17g}\t{v:.17g}" for t, v in zip(time, values)]
    path.write_text("\n".join(lines) + "\n")
    storage = opensim.Storage(str(path))
    storage.pad(storage.getSize() // 2)
    storage.lowpassIIR(6.0)
    ours_time, ours = filter_motion(time, values[:, None], 6.0)
    # 100,000 steps accumulated in floating point miss the last time: 100,000 rows
    # (2,000,000 uncapped).
    assert ours_time.size == storage.getSize() == 100_000
    picks = np.linspace(0, ours_time.size - 1, 500).astype(int)
    expected = np.array([storage.getStateVector(int(i)).getData().get(0) for i in picks])
    expected_time = np.array([storage.getStateVector(int(i)).getTime() for i in picks])
    np.testing.assert_allclose(ours_time[picks], expected_time, rtol=0, atol=1e-12)
    # 2e-8 measured: a 6 Hz Butterworth at 50 kHz has ill-conditioned coefficients.
    assert np.abs(ours[picks, 0] - expected).max() < 1e-7


@pytest.mark.parametrize("time, cutoff, words", [
    ([0.0, 0.01, 0.02, 0.02, 0.03, 0.04, 0.05], -1.0, r"m.mot: row 4 repeats the time 0.02"),
    ([0.0, 0.01, 0.02, 0.02, 0.03, 0.04, 0.05], 6.0, r"m.mot: row 4 repeats the time 0.02"),
    ([0.0, 0.01, 0.02, 0.03, 0.04], -1.0, r"m.mot: 5 rows; .* at least 6"),
    ([0.0, 0.01, 0.02], 6.0, r"m.mot: 3 rows \(5 after padding\); .* at least 6"),
])
def test_motions_the_splines_cannot_fit_are_refused(time, cutoff, words):
    """Repeated times, or fewer rows than the quintic's order (6, OpenSim's
    GCVSpline): one line naming the file, not an internal error."""
    model = read_osim(ROOT / "sample_models" / "leg_reference.osim")
    name = next(iter(model.coordinates))
    time = np.array(time)
    motion = Motion("m", time, (name,), 0.1 * time[:, None], file="m.mot")
    with pytest.raises(UserError, match=words):
        coordinate_trajectories(model, motion, cutoff=cutoff)
    if cutoff >= 0 and time.size == 3:
        longer = np.arange(4) * 0.01  # 8 rows after padding: fitted
        motion = Motion("m", longer, (name,), 0.1 * longer[:, None], file="m.mot")
        fitted = coordinate_trajectories(model, motion, cutoff=cutoff, start=0.0, end=0.03)
        np.testing.assert_allclose(fitted.time, longer, atol=1e-12)
