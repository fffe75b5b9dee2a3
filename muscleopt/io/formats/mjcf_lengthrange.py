"""MuJoCo's own length range of each muscle actuator (`mj_setLengthRange`), recomputed.

MuJoCo fills an actuator's `lengthrange` (metres of actuator length) at compile time when
the file leaves it unset: `mjCModel::LengthRange` (user_model.cc) switches off friction
loss, contacts, springs, dampers, gravity and actuation, takes the timestep of
`<compiler><lengthrange timestep>`, and for each actuator runs `mj_setLengthRange`
(engine_setconst.c): from qpos0, it pushes the actuator both ways with an acceleration
`accel` for `inttotal` seconds of simulated time, velocity damped with `timeconst`, and
takes the extreme lengths of the last `interval` seconds (or copies a limited tendon's
range when `uselimit`). This module does the same on a compiled model, with
`useexisting` off so that the file's values are recomputed, not kept: the baseline of
issue 16 ("MuJoCo's own mj_setLengthRange recomputation on the same target").

"Muscle" is MuJoCo's: gain type or bias type muscle (the compiler's `mode="muscle"`).
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from muscleopt.errors import ModelError, UserError

def _mujoco(what) -> Any:
    from muscleopt.io.formats.mjcf import import_mujoco
    return import_mujoco(what, "MuJoCo's length ranges need")


def muscle_actuators(model) -> np.ndarray:
    """Indices of the actuators MuJoCo treats as muscles (mj_setLengthRange's test)."""
    mujoco = _mujoco("muscle_actuators")
    return np.flatnonzero((model.actuator_gaintype == int(mujoco.mjtGain.mjGAIN_MUSCLE))
                          | (model.actuator_biastype == int(mujoco.mjtBias.mjBIAS_MUSCLE)))


def _compile(source, mujoco):
    """(compiled model, the file's <compiler><lengthrange> options) from a path, an
    MjSpec or an MjModel (then MuJoCo's default options)."""
    if isinstance(source, mujoco.MjModel):
        spec = mujoco.MjSpec()  # its compiler options are MuJoCo's defaults
        return source, spec.compiler.LRopt
    if isinstance(source, mujoco.MjSpec):
        spec = source
    else:
        path = Path(source)
        if not path.is_file():
            raise UserError(f"{path}: no such file")
        try:
            spec = mujoco.MjSpec.from_file(str(path))
        except ValueError as error:
            raise ModelError(str(error).strip().splitlines()[0], file=str(path)) from None
    try:
        model = spec.compile()
    except ValueError as error:
        raise ModelError(str(error).strip().splitlines()[0], file=str(source)) from None
    return model, spec.compiler.LRopt


def _copy_options(mujoco, options):
    copy = mujoco.MjLROpt()
    for name in ("mode", "useexisting", "uselimit", "accel", "maxforce", "timeconst",
                 "timestep", "inttotal", "interval", "tolrange"):
        setattr(copy, name, getattr(options, name))
    return copy


def compute_length_ranges(source, *, options=None, actuators=None, threads: int = 1,
                          on_failure: str = "raise") -> np.ndarray:
    """MuJoCo's mj_setLengthRange result for muscle actuators, (M, 2) metres.

    source: an MJCF path, a `mujoco.MjSpec` or a compiled `mujoco.MjModel` (never
    changed: the work is done on a copy). options: a `mujoco.MjLROpt`; by default the
    file's `<compiler><lengthrange>` (MuJoCo's defaults for an MjModel), always with
    `useexisting` off. actuators: indices (default: every muscle actuator, in order;
    `muscle_actuators(model)` gives them). Actuators run in `threads` threads; the
    result does not depend on it. When MuJoCo's run does not converge (or is unstable),
    on_failure="raise" raises a ModelError naming the actuator (as MuJoCo's compiler
    refuses the model), "nan" gives a row of NaN, "unconverged" the lengths the run
    reached (MuJoCo assigns them before it checks).
    """
    if on_failure not in ("raise", "nan", "unconverged"):
        raise ValueError(f"on_failure must be raise, nan or unconverged, not {on_failure!r}")
    mujoco = _mujoco(source)
    model, file_options = _compile(source, mujoco)
    options = _copy_options(mujoco, options if options is not None else file_options)
    options.useexisting = 0
    options.mode = int(mujoco.mjtLRMode.mjLRMODE_MUSCLE) if options.mode == 0 else options.mode
    work = _prepared_copy(model, options, mujoco)
    indices = muscle_actuators(work) if actuators is None else np.asarray(actuators, dtype=int)
    if len(indices) == 0:
        return np.empty((0, 2))

    def one(index_and_data):
        index, data = index_and_data
        try:
            mujoco.mj_setLengthRange(work, data, int(index), options)
        except Exception as error:  # MuJoCo: unstable or not converged
            if on_failure == "nan":
                return np.full(2, np.nan)
            if on_failure == "unconverged":
                return work.actuator_lengthrange[index].copy()
            name = mujoco.mj_id2name(work, mujoco.mjtObj.mjOBJ_ACTUATOR, int(index))
            raise ModelError(f"mj_setLengthRange failed: {str(error).strip().splitlines()[0]}",
                             element=f"actuator {name or index}") from None
        return work.actuator_lengthrange[index].copy()

    count = max(1, min(int(threads), len(indices)))
    datas = [mujoco.MjData(work) for _ in range(count)]
    # each thread its own MjData; each actuator writes only its own lengthrange row
    # (as the compiler's threads do). Measured: 2 threads no faster on this machine
    if count == 1:
        rows = [one((index, datas[0])) for index in indices]
    else:
        chunks = np.array_split(np.asarray(indices), count)
        with ThreadPoolExecutor(count) as pool:
            parts = pool.map(lambda pair: [one((i, pair[1])) for i in pair[0]],
                             zip(chunks, datas))
            rows = [row for part in parts for row in part]
    return np.array(rows).reshape(-1, 2)


def _prepared_copy(model, options, mujoco):
    """A copy of the model with the compiler's settings for the length-range runs."""
    import copy

    work = copy.copy(model)  # MjModel.__copy__ is mj_copyModel: nothing shared
    flags = mujoco.mjtDisableBit
    work.opt.disableflags = sum(int(flag) for flag in (
        flags.mjDSBL_FRICTIONLOSS, flags.mjDSBL_CONTACT, flags.mjDSBL_SPRING,
        flags.mjDSBL_DAMPER, flags.mjDSBL_GRAVITY, flags.mjDSBL_ACTUATION))
    if options.timestep > 0:
        work.opt.timestep = options.timestep
    return work
