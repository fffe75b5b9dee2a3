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
   padding and resampling these are not the file's times). muscleopt
   first clips the window to the file's own times (OpenSim would take
   frames from the padding, up to half the motion past its ends) with a
   warning, and refuses a window that is inverted, not a number, or
   entirely outside the file's times.
5. An analysis with a ``step_interval`` N records the first and last
   frames and those between whose storage index N divides
   (Analysis::proceed, AnalyzeTool::run's begin/step/end).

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
# s: a window bound this close to the motion's first or last time is on it
# (Storage::interpolateAt's "same time").
WINDOW_MATCH = 1e-6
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
    warnings: tuple[str, ...] = ()  # a clipped window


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


def time_window(motion: Motion, start: float = -math.inf, end: float = math.inf):
    """(start, end, warnings): the window clipped to the motion's times.
    Infinite bounds mean "from the first" / "to the last" time; a window
    that is inverted, NaN, or entirely outside the times is a UserError; a
    finite bound past the times is clipped with a warning."""
    name = motion.file or motion.name
    first, last = float(motion.time[0]), float(motion.time[-1])
    if math.isnan(start) or math.isnan(end) or start == math.inf or end == -math.inf:
        raise UserError(f"{name}: the time window {start:g}..{end:g} s is not a finite window")
    if start > end:
        raise UserError(f"{name}: the time window {start:.6g}..{end:.6g} s is inverted (start "
                        "after end)")
    if start > last + WINDOW_MATCH or end < first - WINDOW_MATCH:
        raise UserError(f"{name}: the time window {start:.6g}..{end:.6g} s is outside the "
                        f"motion's times {first:.6g}..{last:.6g} s")
    warnings = ()
    if ((math.isfinite(start) and start < first - WINDOW_MATCH)
            or (math.isfinite(end) and end > last + WINDOW_MATCH)):
        warnings = (f"{name}: the time window {start:.6g}..{end:.6g} s reaches past the "
                    f"motion's times {first:.6g}..{last:.6g} s; clipped to "
                    f"{max(start, first):.6g}..{min(end, last):.6g} s",)
    return max(start, first), min(end, last), warnings


def coordinate_trajectories(model: Model, motion: Motion, cutoff: float = -1.0,
                            start: float = -math.inf, end: float = math.inf,
                            accelerations_from_speeds: bool = False, step_interval: int = 1
                            ) -> CoordinateTrajectories:
    """The model's coordinates over the motion's frames within [start, end],
    as InverseDynamicsTool computes them (see the module notes).

    ``accelerations_from_speeds``: as StaticOptimization takes them — the
    speeds sampled at every time of the (filtered) storage
    (SimbodyEngine::formCompleteStorages), a quintic spline through those
    and its derivative (StaticOptimization::begin, _statesDerivativeStore) —
    instead of the second derivative of the coordinates' spline. They
    differ by the spline's interpolation error (on OpenSim's subject01 walk,
    up to 1e-2 N in the pelvis residual forces). ``step_interval``: an
    analysis's (module notes, 5)."""
    if cutoff != cutoff or cutoff == 0 or cutoff == math.inf:
        raise UserError(f"low-pass cutoff {cutoff:g} Hz: give a positive finite cutoff, or a "
                        "negative one for no filtering")
    if int(step_interval) != step_interval or step_interval < 1:
        raise UserError(f"step interval {step_interval!r} is not a positive whole number")
    time, values = motion.time, motion.values
    _check_spline_rows(motion, cutoff)
    first, last, warnings = time_window(motion, start, end)
    if cutoff >= 0:
        time, values = filter_motion(time, values, cutoff)
    names = tuple(model.coordinates)
    columns = {label: c for c, label in enumerate(motion.labels)}
    if motion.in_degrees:
        values = values.copy()
        for name in names:
            if name in columns and model.coordinates[name].motion_type == "rotational":
                values[:, columns[name]] = np.radians(values[:, columns[name]])
    begin = max(int(np.searchsorted(time, first, side="right")) - 1, 0)
    stop = max(int(np.searchsorted(time, last, side="right")) - 1, 0)
    index = np.arange(begin, stop + 1)
    index = index[(index % int(step_interval) == 0) | (index == begin) | (index == stop)]
    frames = time[index]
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
    return CoordinateTrajectories(frames, names, q, u, a, warnings)

