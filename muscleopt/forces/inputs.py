"""What a static optimization takes besides the muscles: the actuators and
their order, the external loads, and the generalized forces to produce —
computed by inverse dynamics or read from an InverseDynamicsTool output.

``--moments ID.sto``: columns ``<coordinate>_moment`` (rotational) or
``<coordinate>_force`` (translational), as the InverseDynamicsTool writes
them, for every unconstrained coordinate. Frames are matched by time: a
frame within 1e-6 s of a row (the tolerance of OpenSim's
Storage::interpolateAt) takes that row; one between rows is interpolated
linearly, as Storage::getDataAtTime reads between rows; a frame outside the
file's times is an error. Run the InverseDynamicsTool with the same
``lowpass_cutoff_frequency_for_coordinates`` and time range to get the same
frames — and then the same moments as computed here. The file's moments are
taken as they are: the InverseDynamicsTool has applied the external loads
and the model's other forces (all but the muscles by default).

Units: N m (rotational), N (translational), seconds.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from muscleopt.errors import ModelError, UserError
from muscleopt.forces.actuators import (CoordinateActuator, CoordinateLimitForce, MuscleSlot,
                                        check_actuators, is_actuator, model_force_set,
                                        read_force_set_file, reserve_actuators)
from muscleopt.io.limits import MAX_COORDINATE_VALUE

TIME_MATCH = 1e-6  # s, Storage::interpolateAt's "same time"


@dataclass(frozen=True)
class StaticOptimizationForces:
    """``muscles`` and ``actuators`` that are the unknowns, ``order``: their
    names in OpenSim's order; ``others``: the forces that act besides them
    (CoordinateLimitForce); ``entries``: all of them in the force set's
    order (the order of OpenSim's force file)."""

    muscles: tuple[str, ...]
    actuators: tuple
    order: tuple[str, ...]
    others: tuple = ()
    entries: tuple = ()


def static_optimization_forces(model, unconstrained, force_set_files=(),
                               replace_force_set: bool = False,
                               use_model_force_set: bool = True,
                               reserves: float | None = None) -> StaticOptimizationForces:
    """The unknowns of OpenSim's StaticOptimization for ``model`` with the
    tool's force set files (AbstractTool::updateModelForces), then
    muscleopt's ``reserves`` (optimal force in N m or N) on every
    ``unconstrained`` coordinate, named ``<coordinate>_reserve``."""
    entries = () if replace_force_set else model_force_set(model).entries
    for file in force_set_files:
        entries += read_force_set_file(file, model.ground).entries
    if not use_model_force_set:
        # StaticOptimization::begin: a CoordinateActuator of optimal force 1 on
        # every unconstrained coordinate, then the model's other actuators.
        entries = reserve_actuators(unconstrained, 1.0, "_actuator") + tuple(
            e for e in entries if not isinstance(e, MuscleSlot))
    if reserves is not None:
        if not reserves > 0 or not np.isfinite(reserves):
            raise UserError(f"--reserves {reserves:g}: the optimal force must be positive")
        entries += reserve_actuators(unconstrained, reserves)
    muscles = tuple(e.name for e in entries if isinstance(e, MuscleSlot))
    actuators = tuple(e for e in entries if is_actuator(e))
    others = tuple(e for e in entries if isinstance(e, CoordinateLimitForce))
    check_actuators(model, actuators)
    for force in others:
        if force.coordinate not in model.coordinates:
            raise ModelError(f"CoordinateLimitForce {force.name!r}: coordinate "
                             f"{force.coordinate!r} is not in {model.file}")
    names = [e.name for e in entries]
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise ModelError(f"two forces named {', '.join(map(repr, twice))} (model, force set "
                         "files and reserves together)")
    order = tuple(e.name for e in entries if not isinstance(e, CoordinateLimitForce))
    return StaticOptimizationForces(muscles, actuators, order, others, tuple(entries))


def other_generalized_forces(model, others, coordinates, values, speeds, about) -> np.ndarray:
    """(F, C): the generalized forces of the CoordinateLimitForces on the
    coordinates ``about`` (unconstrained), at coordinate values and speeds
    (F, n) in ``coordinates`` order. One on a locked coordinate acts on
    nothing that moves (the lock takes it); one on a coupler's dependent
    coordinate is refused."""
    result = np.zeros((values.shape[0], len(about)))
    for force in others:
        coordinate = model.coordinates[force.coordinate]
        if force.coordinate not in about:
            if coordinate.locked:
                continue
            raise ModelError(f"CoordinateLimitForce {force.name!r} on {force.coordinate!r}, "
                             "a coupled coordinate, is not supported")
        c = coordinates.index(force.coordinate)
        result[:, about.index(force.coordinate)] += force.generalized_force(
            values[:, c], speeds[:, c], coordinate.motion_type == "rotational")
    return result


def moments_from_file(motion, coordinates, model, time: np.ndarray) -> np.ndarray:
    """(F, C) generalized forces of ``coordinates`` at ``time`` from an
    InverseDynamicsTool output (a muscleopt.io.motion.Motion); see the
    module notes for the matching of frames."""
    columns = []
    for name in coordinates:
        suffix = "_force" if model.coordinates[name].motion_type == "translational" else "_moment"
        label = name + suffix
        if label not in motion.labels:
            raise UserError(f"{motion.file}: no column {label!r} (the generalized force of "
                            f"{name}, as the InverseDynamicsTool names it)")
        if motion.labels.count(label) > 1:
            raise UserError(f"{motion.file}: more than one column {label!r}")
        columns.append(motion.labels.index(label))
    values = motion.values[:, columns]
    first, last = motion.time[0], motion.time[-1]
    outside = (time < first - TIME_MATCH) | (time > last + TIME_MATCH)
    if outside.any():
        raise UserError(f"{motion.file}: its times {first:g}..{last:g} s do not cover the frame "
                        f"at t = {time[np.flatnonzero(outside)[0]]:.6f} s")
    # The nearest row within TIME_MATCH, else linear interpolation.
    right = np.clip(np.searchsorted(motion.time, time), 0, motion.time.size - 1)
    left = np.clip(right - 1, 0, motion.time.size - 1)
    nearest = np.where(np.abs(motion.time[left] - time) <= np.abs(motion.time[right] - time),
                       left, right)
    matched = np.abs(motion.time[nearest] - time) <= TIME_MATCH
    result = np.empty((time.size, len(coordinates)))
    result[matched] = values[nearest[matched]]
    if (~matched).any():
        result[~matched] = np.stack([np.interp(time[~matched], motion.time, values[:, c])
                                     for c in range(len(coordinates))], axis=1)
    return result


def check_moments_window(motion, time: np.ndarray) -> None:
    """UserError when the InverseDynamicsTool output ``motion`` has no row
    within the frames' times (start to end, within TIME_MATCH): its
    moments would all be interpolated across the window, a sign of another
    trial's or another window's file."""
    inside = ((motion.time >= time[0] - TIME_MATCH) & (motion.time <= time[-1] + TIME_MATCH))
    if not inside.any():
        raise UserError(f"{motion.file}: no row within the frames' times {time[0]:.6g}.."
                        f"{time[-1]:.6g} s (its rows: {motion.time.size} from "
                        f"{motion.time[0]:.6g} to {motion.time[-1]:.6g} s); give the "
                        "InverseDynamicsTool output of this motion and window")


def check_motion_columns(model, motion) -> tuple[str, ...]:
    """Warnings about a coordinates motion for ``model``; a UserError for
    what would silently give wrong results. OpenSim
    (SimbodyEngine::formCompleteStorages) takes each coordinate's column by
    name, ignores every other column, and sets a coordinate without one to
    0 with a log line. muscleopt refuses a motion with no coordinate
    column (time only), a coordinate given twice, a column value beyond
    MAX_COORDINATE_VALUE, and a missing coordinate that is free (neither
    locked nor a coupler's dependent: its motion would be invented); it
    warns about a missing locked coordinate (held at its default value) and
    about the columns it does not use (speeds among them: AnalyzeTool
    differentiates the coordinates)."""
    name = motion.file or motion.name
    coordinates = model.coordinates
    known = [label for label in motion.labels if label in coordinates]
    if not known:
        shown = ", ".join(motion.labels[:5]) + (", ..." if len(motion.labels) > 5 else "")
        raise UserError(f"{name}: no column names a coordinate of {model.file or model.name} "
                        f"(columns: {shown or 'time only'})")
    twice = sorted({label for label in known if known.count(label) > 1})
    if twice:
        raise UserError(f"{name}: more than one column for {', '.join(twice)}")
    for c, label in enumerate(motion.labels):
        if label in coordinates:
            rows = np.flatnonzero(np.abs(motion.values[:, c]) > MAX_COORDINATE_VALUE)
            if rows.size:
                raise UserError(f"{name}: {label} is {motion.values[rows[0], c]:g} at t = "
                                f"{motion.time[rows[0]]:g} s, beyond the "
                                f"{MAX_COORDINATE_VALUE:g} (rad or m) muscleopt accepts")
    dependent = {coupler.dependent for coupler in model.couplers}
    missing = [c for c in coordinates if c not in known]
    free = [c for c in missing if not coordinates[c].locked and c not in dependent]
    if free:
        raise UserError(f"{name}: no column for the free coordinate"
                        f"{'s' if len(free) > 1 else ''} {', '.join(free)} of "
                        f"{model.file or model.name} (OpenSim would hold it at 0)")
    warnings = [f"{name}: no column for the locked coordinate {c}; held at its default value "
                f"{coordinates[c].default_value:g}" for c in missing if coordinates[c].locked]
    unused = [label for label in motion.labels if label not in coordinates]
    if unused:
        shown = ", ".join(unused[:5]) + (f", ... ({len(unused)} in all)" if len(unused) > 5
                                         else "")
        warnings.append(f"{name}: columns that are not coordinates of "
                        f"{Path(model.file).name if model.file else model.name} are not used: "
                        f"{shown}")
    return tuple(warnings)


def interpolated_frames(motion, time: np.ndarray) -> int:
    """How many of ``time`` fall between the rows of ``motion`` (not within
    TIME_MATCH of one)."""
    right = np.clip(np.searchsorted(motion.time, time), 0, motion.time.size - 1)
    left = np.clip(right - 1, 0, motion.time.size - 1)
    distance = np.minimum(np.abs(motion.time[left] - time), np.abs(motion.time[right] - time))
    return int(np.count_nonzero(distance > TIME_MATCH))


__all__ = ["CoordinateActuator", "StaticOptimizationForces", "static_optimization_forces",
           "moments_from_file", "check_moments_window", "check_motion_columns", "interpolated_frames"]


def force_table(model, sharing, forces, coordinates, values, speeds, external):
    """The columns of OpenSim's force file (ForceReporter: every force that
    applies force, in the model's order, then the external forces):
    (labels, values (F, n)). Muscles and actuators: their force; a
    CoordinateLimitForce: its generalized force and ``PotentialEnergy``."""
    labels, columns = [], []
    for entry in forces.entries:
        if isinstance(entry, CoordinateLimitForce):
            c = coordinates.index(entry.coordinate)
            rotational = model.coordinates[entry.coordinate].motion_type == "rotational"
            labels += [entry.name, "PotentialEnergy"]
            columns += [entry.generalized_force(values[:, c], speeds[:, c], rotational),
                        entry.potential_energy(values[:, c], rotational)]
        else:
            labels.append(entry.name)
            columns.append(sharing.forces[:, sharing.muscles.index(entry.name)])
    table = np.column_stack(columns) if columns else np.zeros((sharing.time.size, 0))
    return (*labels, *external[0]), np.column_stack([table, external[1]])


def external_force_records(skeleton, loads, time: np.ndarray, coordinates: np.ndarray,
                           applied=None):
    """The columns OpenSim's ForceReporter writes for each ExternalForce
    (after the actuators in the force file): ``<body>_<name>_Fx/Fy/Fz`` the
    force in ground, ``_px/py/pz`` its point in the applied body's frame,
    ``_Tx/Ty/Tz`` the torque in ground (ExternalForce::getRecordValues).
    ``applied``: muscleopt.kinematics.dynamics.applied_external_loads of the
    same frames, when the caller has it. Returns (labels, values (F, n))."""
    from muscleopt.kinematics.dynamics import applied_external_loads

    if applied is None:
        applied = applied_external_loads(skeleton, loads, time, coordinates)
    labels, columns = [], []
    for load in applied:
        force = load.external
        stem = f"{force.applied_to_body}_{force.name}_"
        if force.force_columns:
            labels += [stem + "F" + a for a in "xyz"]
            columns.append(load.force)
            if force.point_columns:
                labels += [stem + "p" + a for a in "xyz"]
                columns.append(np.einsum("pji,pj->pi", load.body_rotation,
                                         load.point - load.body_origin))
        if force.torque_columns:
            labels += [stem + "T" + a for a in "xyz"]
            columns.append(load.torque)
    values = np.concatenate(columns, axis=1) if columns else np.zeros((time.size, 0))
    return tuple(labels), values
