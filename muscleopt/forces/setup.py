"""An OpenSim AnalyzeTool setup with a StaticOptimization analysis, and the
whole job it describes as one library call.

Paths in the setup are relative to the setup file, as OpenSim reads them
(AnalyzeTool::run works from the setup's folder). ``external_loads_file``
adds its ExternalForces to the model (they act in the static optimization's
inverse dynamics, unfiltered: OpenSim 4 ignores
``lowpass_cutoff_frequency_for_load_kinematics``); ``force_set_files`` are
appended to the model's forces, after emptying them when
``replace_force_set`` is true (AnalyzeTool's default false); see
muscleopt.forces.actuators for what acts.
Units: seconds, hertz.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from muscleopt.errors import ModelError, UnsupportedError
from muscleopt.io.xml import (child_flag, child_number, child_value, document_element,
                              parse_xml)


@dataclass(frozen=True)
class StaticOptimizationSetup:
    name: str
    file: Path
    model_file: Path
    coordinates_file: Path
    initial_time: float
    final_time: float
    lowpass_cutoff: float  # negative: no filtering (OpenSim's default -1)
    activation_exponent: float
    use_muscle_physiology: bool
    results_directory: Path
    external_loads_file: Path | None = None
    force_set_files: tuple[Path, ...] = ()
    replace_force_set: bool = False
    use_model_force_set: bool = True
    output_precision: int = 8  # digits after the point in the .sto files (AbstractTool's 8)
    step_interval: int = 1  # Analysis step_interval: frames whose storage index it divides
    # The analysis's own start_time/end_time: read, never used (as in OpenSim).
    analysis_window: tuple[float, float] = (-math.inf, math.inf)


def check_output_name(name: str, file: str | None = None, line: int | None = None) -> None:
    """The AnalyzeTool name starts every output's file name: it must stay
    inside the results folder (no path separator, no "..", no NUL)."""
    if (not name or "/" in name or "\\" in name or "\0" in name or name in (".", "..")
            or name.startswith("..")):
        raise ModelError(f"AnalyzeTool name {name!r} must be a plain file name (no folder, "
                         "no '..'): the outputs are written in the results folder", file, line)


def read_static_optimization_setup(path) -> StaticOptimizationSetup:
    path = Path(path)
    root = parse_xml(path).getroot()
    tool = document_element(root, "AnalyzeTool", str(path),
                            "a static optimization setup is an AnalyzeTool's")
    analyses = [a for a in tool.iter("StaticOptimization")]
    if not analyses:
        raise ModelError("the AnalyzeTool has no <StaticOptimization> analysis", str(path),
                         tool.sourceline)
    analysis = analyses[0]

    def text(element, tag):
        found = element.find(tag)
        return child_value(element, tag, str(path)), (found if found is not None
                                                       else element).sourceline

    def number(element, tag, default):
        return child_number(element, tag, default, str(path))

    def required_file(tag):
        value, line = text(tool, tag)
        if value is None:
            raise ModelError(f"<{tag}> is empty: the setup must name it", str(path), line)
        return (path.parent / value)

    def flag(element, tag, default):
        return child_flag(element, tag, default, str(path))

    for tag in ("states_file", "speeds_file"):
        value, line = text(tool, tag)
        if value is not None:
            raise UnsupportedError(f"<{tag}> is not supported yet", str(path), line)
    if len(analyses) > 1:
        raise UnsupportedError("a second <StaticOptimization> analysis (muscleopt runs one a "
                               "setup)", str(path), analyses[1].sourceline)
    if not flag(analysis, "on", True):
        # Analysis::proceed: an analysis that is off records nothing.
        raise ModelError("<on> is false: the StaticOptimization analysis is off (OpenSim "
                         "would write no results)", str(path), text(analysis, "on")[1])
    # Read as Analysis reads them, though StaticOptimization never looks at
    # them (AnalyzeTool::run takes the tool's initial/final_time); checked
    # so that a typo is not ignored. in_degrees changes nothing either: the
    # outputs hold no angles (their header says inDegrees=no).
    analysis_window = (number(analysis, "start_time", -math.inf),
                       number(analysis, "end_time", math.inf))
    for tag, value in zip(("start_time", "end_time"), analysis_window):
        if math.isnan(value):
            raise ModelError(f"<{tag}> is not a number", str(path), text(analysis, tag)[1])
    flag(analysis, "in_degrees", True)
    interval_text, interval_line = text(analysis, "step_interval")
    step_interval = 1
    if interval_text is not None:
        try:
            step_interval = int(interval_text)
        except ValueError:
            step_interval = 0
        if step_interval < 1:
            raise ModelError(f"<step_interval> {interval_text!r} is not a positive whole number",
                             str(path), interval_line)
    loads, _ = text(tool, "external_loads_file")
    force_sets, _ = text(tool, "force_set_files")
    physiology = flag(analysis, "use_muscle_physiology", True)  # StaticOptimization's default
    results, _ = text(tool, "results_directory")
    name = tool.get("name") or path.stem
    check_output_name(name, str(path), tool.sourceline)
    # The range is checked before int(): int(inf) and int(nan) raise.
    precision = number(tool, "output_precision", 8)
    if not (0 <= precision <= 40 and precision == int(precision)):
        raise ModelError(f"<output_precision> {precision:g} is not a whole number 0..40",
                         str(path), text(tool, "output_precision")[1])
    precision = int(precision)
    setup = StaticOptimizationSetup(
        name=name, file=path, model_file=required_file("model_file"),
        coordinates_file=required_file("coordinates_file"),
        initial_time=number(tool, "initial_time", -math.inf),
        final_time=number(tool, "final_time", math.inf),
        lowpass_cutoff=number(tool, "lowpass_cutoff_frequency_for_coordinates", -1.0),
        activation_exponent=number(analysis, "activation_exponent", 2.0),
        use_muscle_physiology=physiology,
        results_directory=path.parent / (results or "."),
        external_loads_file=None if loads in (None, "Unassigned") else path.parent / loads,
        force_set_files=tuple(path.parent / f for f in (force_sets or "").split()),
        replace_force_set=flag(tool, "replace_force_set", False),
        use_model_force_set=flag(analysis, "use_model_force_set", True),
        output_precision=precision,
        step_interval=step_interval, analysis_window=analysis_window)
    # Every p > 0 is OpenSim's sum |x|^p; "nan <= 0" is False, hence the isfinite.
    if not (math.isfinite(setup.activation_exponent) and setup.activation_exponent > 0):
        raise ModelError(f"<activation_exponent> {setup.activation_exponent:g} must be a finite "
                         "number above 0", str(path), text(analysis, "activation_exponent")[1])
    for tag, value in (("initial_time", setup.initial_time), ("final_time", setup.final_time)):
        if text(tool, tag)[0] is not None and not math.isfinite(value):
            raise ModelError(f"<{tag}> {value:g} is not a finite time", str(path),
                             text(tool, tag)[1])
    if setup.initial_time > setup.final_time:
        raise ModelError(f"<initial_time> {setup.initial_time:g} s is after <final_time> "
                         f"{setup.final_time:g} s", str(path), text(tool, "initial_time")[1])
    cutoff = setup.lowpass_cutoff
    if math.isnan(cutoff) or cutoff == 0 or cutoff == math.inf:
        # Negative means no filtering (OpenSim's convention); at 0 Hz OpenSim's
        # Butterworth extrapolates the first three samples, NaN and inf filter nothing.
        raise ModelError(f"<lowpass_cutoff_frequency_for_coordinates> {cutoff:g} Hz: give a "
                         "positive finite cutoff, or a negative one for no filtering", str(path),
                         text(tool, "lowpass_cutoff_frequency_for_coordinates")[1])
    return setup


@dataclass(frozen=True)
class StaticOptimizationInputs:
    """The setup's model and motion, checked against each other:
    ``trajectories`` (muscleopt.kinematics.motion.CoordinateTrajectories at
    the frames), ``moments`` (an InverseDynamicsTool output, or None) and
    the ``warnings`` about them (columns not used, a locked coordinate held
    at its default, a clipped window, an analysis window OpenSim ignores)."""

    model: object
    trajectories: object
    moments: object = None
    warnings: tuple[str, ...] = ()


def static_optimization_inputs(setup: StaticOptimizationSetup, moments=None,
                               model=None) -> StaticOptimizationInputs:
    """Read and check the setup's motion (and ``moments``, a file) for its
    model (``model``: read_osim's, when the caller has it); a UserError for
    a motion or moments file that does not fit the model or the window."""
    from muscleopt.forces.inputs import check_moments_window, check_motion_columns
    from muscleopt.io import read_osim
    from muscleopt.io.motion import read_motion
    from muscleopt.kinematics.motion import coordinate_trajectories

    if model is None:
        model = read_osim(setup.model_file)
    motion = read_motion(setup.coordinates_file)
    warnings = check_motion_columns(model, motion)
    # StaticOptimization's target accelerations: the derivative of a spline
    # through the speeds (not the coordinates' second derivative, as in ID).
    trajectories = coordinate_trajectories(model, motion, setup.lowpass_cutoff,
                                           setup.initial_time, setup.final_time,
                                           accelerations_from_speeds=True,
                                           step_interval=setup.step_interval)
    warnings += trajectories.warnings
    start, end = setup.analysis_window
    time = trajectories.time
    if time[0] < start or time[-1] > end:
        warnings += (f"{setup.file}: the StaticOptimization's start_time..end_time "
                     f"{start:.6g}..{end:.6g} s is not used: OpenSim analyses the AnalyzeTool's "
                     f"frames ({time[0]:.6g}..{time[-1]:.6g} s)",)
    moment_table = None
    if moments is not None:
        moment_table = read_motion(moments)
        check_moments_window(moment_table, time)
    return StaticOptimizationInputs(model, trajectories, moment_table, warnings)


def static_optimization(setup: StaticOptimizationSetup, criterion: str | None = None,
                        actuator_files=(), reserves: float | None = None, moments=None,
                        passive: bool = False):
    """The ForceSharing of :func:`static_optimization_outputs`."""
    return static_optimization_outputs(setup, criterion, actuator_files, reserves, moments,
                                       passive)[0]


def static_optimization_outputs(setup: StaticOptimizationSetup, criterion: str | None = None,
                                actuator_files=(), reserves: float | None = None, moments=None,
                                passive: bool = False, model=None,
                                inputs: StaticOptimizationInputs | None = None):
    """(ForceSharing, (labels, values)): activations and forces of the
    setup's job, and the columns of OpenSim's force file. Criterion:
    "activation" for an exponent of 1 (the LP), else "activation-squared"
    with the setup's exponent, unless given. ``actuator_files``: ForceSet
    files appended after the setup's force_set_files; ``reserves``: the
    optimal force of a reserve CoordinateActuator on every unconstrained
    coordinate; ``moments``: an InverseDynamicsTool output to use instead of
    computing the generalized forces (muscleopt.forces.inputs); ``passive``:
    include the passive fiber forces (Kaufman et al. 1991; not OpenSim's);
    ``model``: the setup's model_file as read_osim read it already (trials
    of one subject share it); ``inputs``: static_optimization_inputs's for
    this setup (and ``moments``), when the caller checked them already. The
    force file's columns: muscleopt.forces.inputs.force_table."""
    from muscleopt.forces.actuators import actuator_moment_arms, with_actuators
    from muscleopt.forces.inputs import (external_force_records, force_table,
                                         moments_from_file, other_generalized_forces,
                                         static_optimization_forces)
    from muscleopt.forces.sharing import (coupled_motion, muscle_capacities, share_forces,
                                          unconstrained_coordinates, unconstrained_moments)
    from muscleopt.io.external_loads import read_external_loads
    from muscleopt.io.limits import check_forces_size
    from muscleopt.kinematics.dynamics import (applied_external_loads, build_dynamics,
                                               external_wrenches, inverse_dynamics)
    from muscleopt.kinematics.skeleton import build_skeleton, configurations, joint_placements

    if inputs is None:
        inputs = static_optimization_inputs(setup, moments, model)
    model, trajectories, moment_table = inputs.model, inputs.trajectories, inputs.moments
    skeleton = build_skeleton(model)
    unconstrained = unconstrained_coordinates(skeleton)
    forces = static_optimization_forces(model, unconstrained,
                                        tuple(setup.force_set_files) + tuple(actuator_files),
                                        setup.replace_force_set, setup.use_model_force_set,
                                        reserves)
    check_forces_size(str(setup.coordinates_file), trajectories.time.size,
                      len(forces.muscles) + len(forces.actuators), len(unconstrained))
    loads = (read_external_loads(setup.external_loads_file, setup.file.parent)
             if setup.external_loads_file is not None else None)
    capacities = muscle_capacities(skeleton, trajectories, forces.muscles,
                                   use_muscle_physiology=setup.use_muscle_physiology)
    order = [trajectories.coordinates.index(c) for c in skeleton.coordinate_names]
    values, speeds, accelerations = coupled_motion(skeleton, trajectories.values[:, order],
                                                   trajectories.speeds[:, order],
                                                   trajectories.accelerations[:, order])
    dynamics = build_dynamics(skeleton)
    # The skeleton's placements at the frames and the loads in ground, once
    # for the actuators, the inverse dynamics and the force file.
    placements = (joint_placements(skeleton, configurations(skeleton, values))
                  if forces.actuators or loads is not None else None)
    applied = (applied_external_loads(skeleton, loads, trajectories.time, values, placements)
               if loads is not None else None)
    if forces.actuators:
        arms = actuator_moment_arms(dynamics, forces.actuators, values, capacities.coordinates,
                                    placements)
        capacities = with_actuators(capacities, forces.actuators, arms, forces.order)
    if moment_table is not None:  # the external loads are in its moments already
        required = moments_from_file(moment_table, capacities.coordinates, model,
                                     trajectories.time)
    else:
        external = (external_wrenches(dynamics, loads, trajectories.time, values, placements,
                                      applied) if loads is not None else None)
        generalized = inverse_dynamics(dynamics, values, speeds, accelerations, external)
        required = unconstrained_moments(skeleton, values, generalized.values,
                                         capacities.coordinates)
        required -= other_generalized_forces(model, forces.others, skeleton.coordinate_names,
                                             values, speeds, capacities.coordinates)
    if criterion is None:
        criterion = "activation" if setup.activation_exponent == 1.0 else "activation-squared"
    sharing = share_forces(capacities, required, criterion, setup.activation_exponent, passive)
    if forces.actuators:
        sharing = replace(sharing, actuators=tuple(a.name for a in forces.actuators))
    external = (external_force_records(skeleton, loads, trajectories.time, values, applied)
                if loads is not None else ((), np.zeros((trajectories.time.size, 0))))
    table = force_table(model, sharing, forces, skeleton.coordinate_names, values, speeds,
                        external)
    return sharing, table
