"""Coordinate trajectories from a motion as OpenSim's InverseDynamicsTool
(and AnalyzeTool) prepare them: pad, low-pass filter, spline, differentiate.

OpenSim 4.6 (Tools/InverseDynamicsTool.cpp run(), Common/Storage.cpp pad /
lowpassIIR / resample, Common/Signal.cpp Pad / LowpassIIR,
Common/GCVSplineSet.cpp):

1. With a cutoff >= 0 the storage is padded by half its rows at each end
   (reflected and negated: 2 x_0 - x_j; time too), then low-pass filtered:
   if its time step is not uniform (mean step - smallest step > machine
   epsilon, true of any file written with rounded times) it is first
   resampled at the smallest step — quintic GCV splines through every
   column, evaluated at t = t_0, t_0 + dt, ... accumulated in floating
   point while t <= t_last; the step is raised to span / MAX_RESAMPLE_SIZE
   (100,000) when the smallest one would give more samples, and the filter
   uses that step — then every column goes through a third-order
   Butterworth IIR filter forwards and backwards (zero phase).
2. Angles in degrees are converted to radians.
3. A quintic GCV spline (no smoothing) through each column gives q(t), its
   first and second derivatives the speeds and accelerations; a coordinate
   missing from the file stays at its default value, speed 0.
4. The frames are the storage's own times from the last one at or before
   the start time to the last one at or before the end time (after
   padding and resampling these are not the file's times).

Units: seconds, radians, metres.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from muscleopt.errors import UserError
from muscleopt.model.motion import Motion
from muscleopt.model.description import Model
from muscleopt.model.splines import BSpline, natural_spline

_EPS = np.finfo(float).eps
# Storage::MAX_RESAMPLE_SIZE: resample() never makes more steps than this.
MAX_RESAMPLE_SIZE = 100_000


@dataclass(frozen=True)
class CoordinateTrajectories:
    """q, q_dot, q_ddot (N, n_coordinates) at ``time`` (N,), columns in
    ``coordinates`` order (radians or metres, per second, per second^2)."""

    time: np.ndarray
    coordinates: tuple[str, ...]
    values: np.ndarray
    speeds: np.ndarray
    accelerations: np.ndarray


def pad(signal: np.ndarray, size: int) -> np.ndarray:
    """Signal.Pad: ``size`` points reflected and negated at each end (axis 0)."""
    signal = np.asarray(signal, float)
    if size <= 0:
        return signal
    n = signal.shape[0]
    if size >= n:
        # OpenSim pads repeatedly by at most n - 1 until the size is reached.
        target = n + 2 * size
        step = n - 1
        while signal.shape[0] < target:
            signal = pad(signal, step)
            step = min((target - signal.shape[0]) // 2, signal.shape[0] - 1)
        return signal
    before = 2.0 * signal[0] - signal[size:0:-1]
    after = 2.0 * signal[-1] - signal[-2:-2 - size:-1]
    return np.concatenate([before, signal, after])


def lowpass_iir(step: float, cutoff: float, signal: np.ndarray) -> np.ndarray:
    """Signal.LowpassIIR: third-order Butterworth, forwards then backwards,
    along axis 0 (columns filtered independently). ``step`` in seconds,
    ``cutoff`` in Hz (clamped to 0.49 of the sampling frequency as OpenSim)."""
    signal = np.asarray(signal, float)
    sampling = 1.0 / step
    if cutoff >= 0.5 * sampling:
        cutoff = 0.49 * sampling
    wa = math.tan(2.0 * math.pi * cutoff * step / 2.0)
    wa2, wa3 = wa * wa, wa * wa * wa
    denominator = (wa + 1.0) * (wa * wa + wa + 1.0)
    a = np.array([wa3, 3 * wa3, 3 * wa3, wa3]) / denominator
    b1 = (3 * wa3 + 2 * wa2 - 2 * wa - 3) / denominator
    b2 = (3 * wa3 - 2 * wa2 - 2 * wa + 3) / denominator
    b3 = (wa - 1) * (wa2 - wa + 1) / denominator

    def one_pass(x):
        y = np.empty_like(x)
        y[:3] = x[:3]
        for i in range(3, x.shape[0]):  # a recursion: sequential by nature
            y[i] = (a[0] * x[i] + a[1] * x[i - 1] + a[2] * x[i - 2] + a[3] * x[i - 3]
                    - b1 * y[i - 1] - b2 * y[i - 2] - b3 * y[i - 3])
        return y

    forward = one_pass(signal)
    return one_pass(forward[::-1])[::-1].copy()


def quintic_spline(time: np.ndarray, values: np.ndarray) -> BSpline:
    """GCVSplineSet(5, storage) without smoothing: the natural interpolating
    quintic (third and fourth derivatives 0 at the ends) through each column
    of ``values`` (N, C), the unique minimizer of the integral of (f^(3))^2
    as SimTK's gcvspl at zero error variance. Built as a B-spline (a banded
    solve, model.splines): the polyharmonic form of model.functions.GCVSpline
    loses ~1e-8 on hundreds of knots. ``spline(t, nu)``: the nu-th derivative
    at t (len(t), C). Valid between the first and last time."""
    return natural_spline(time, values, 5)


def resample(time: np.ndarray, values: np.ndarray, step: float):
    """Storage.resample(step, 5): splines through the columns evaluated at
    t_0, t_0 + step, ... (accumulated as OpenSim does) while t <= t_last."""
    times = []
    t = float(time[0])
    last = float(time[-1])
    while t <= last:
        times.append(t)
        t += step
    times = np.array(times)
    return times, quintic_spline(time, values)(times)


def filter_motion(time: np.ndarray, values: np.ndarray, cutoff: float):
    """Storage.pad(size / 2) then Storage.lowpassIIR(cutoff): (time, values)."""
    count = time.shape[0]
    time = pad(time, count // 2)
    values = pad(values, count // 2)
    count = time.shape[0]
    smallest = float(np.min(np.diff(time)))
    if smallest < _EPS:
        # Storage::lowpassIIR: "storage cannot be resampled", returns unfiltered.
        return time, values
    mean = (time[-1] - time[0]) / (count - 1)
    if mean - smallest > _EPS:
        span = float(time[-1] - time[0])
        if span / smallest > MAX_RESAMPLE_SIZE:
            smallest = span / MAX_RESAMPLE_SIZE
        time, values = resample(time, values, smallest)
    if time.shape[0] < 4:
        return time, values
    return time, lowpass_iir(smallest, cutoff, values)


def _check_spline_rows(motion: Motion, cutoff: float) -> None:
    """UserError where GCVSplineSet(5, ...) cannot fit: repeated times, or
    fewer rows (after padding) than the quintic's order, 6 (GCVSpline)."""
    repeated = np.flatnonzero(np.diff(motion.time) <= 0)
    if repeated.size:
        row = int(repeated[0]) + 2
        raise UserError(f"{motion.file or motion.name}: row {row} repeats the time "
                        f"{motion.time[row - 1]:g} of the row before (the splines through "
                        "a motion need increasing times)")
    count = motion.time.size
    splined = count + 2 * (count // 2) if cutoff >= 0 else count
    if splined < 6:
        padded = f" ({splined} after padding)" if cutoff >= 0 else ""
        rows = "1 row" if count == 1 else f"{count} rows"
        raise UserError(f"{motion.file or motion.name}: {rows}{padded}; OpenSim's "
                        "quintic splines through a motion need at least 6")


def coordinate_trajectories(model: Model, motion: Motion, cutoff: float = -1.0,
                            start: float = -math.inf, end: float = math.inf,
                            accelerations_from_speeds: bool = False
                            ) -> CoordinateTrajectories:
    """The model's coordinates over the motion's frames within [start, end],
    as InverseDynamicsTool computes them (see the module notes).

    ``accelerations_from_speeds``: as StaticOptimization takes them — the
    speeds sampled at every time of the (filtered) storage
    (SimbodyEngine::formCompleteStorages), a quintic spline through those
    and its derivative (StaticOptimization::begin, _statesDerivativeStore) —
    instead of the second derivative of the coordinates' spline. They
    differ by the spline's interpolation error (on OpenSim's subject01 walk,
    up to 1e-2 N in the pelvis residual forces)."""
    time, values = motion.time, motion.values
    _check_spline_rows(motion, cutoff)
    if cutoff >= 0:
        time, values = filter_motion(time, values, cutoff)
    names = tuple(model.coordinates)
    columns = {label: c for c, label in enumerate(motion.labels)}
    if motion.in_degrees:
        values = values.copy()
        for name in names:
            if name in columns and model.coordinates[name].motion_type == "rotational":
                values[:, columns[name]] = np.radians(values[:, columns[name]])
    first = max(float(time[0]), start)
    last = min(float(time[-1]), end)
    begin = max(int(np.searchsorted(time, first, side="right")) - 1, 0)
    stop = max(int(np.searchsorted(time, last, side="right")) - 1, 0)
    frames = time[begin:stop + 1]
    q = np.array([[model.coordinates[n].default_value for n in names]]).repeat(frames.size, 0)
    u = np.zeros_like(q)
    a = np.zeros_like(q)
    present = [j for j, name in enumerate(names) if name in columns]
    if present:
        spline = quintic_spline(time, values[:, [columns[names[j]] for j in present]])
        q[:, present] = spline(frames)
        u[:, present] = spline(frames, 1)
        if accelerations_from_speeds:
            a[:, present] = quintic_spline(time, spline(time, 1))(frames, 1)
        else:
            a[:, present] = spline(frames, 2)
    return CoordinateTrajectories(frames, names, q, u, a)
