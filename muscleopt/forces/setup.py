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
from muscleopt.io.xml import child_value, document_element, parse_xml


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


def read_static_optimization_setup(path) -> StaticOptimizationSetup:
    path = Path(path)
    root = parse_xml(path).getroot()
    tool = document_element(root, "AnalyzeTool")
    if tool is None:
        raise ModelError("no <AnalyzeTool> (a static optimization setup is an AnalyzeTool's)",
                         str(path), root.sourceline)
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
        value, line = text(element, tag)
        if value is None:
            return default
        try:
            return float(value)
        except ValueError:
            raise ModelError(f"<{tag}> {value!r} is not a number", str(path), line) from None

    def required_file(tag):
        value, line = text(tool, tag)
        if value is None:
            raise ModelError(f"<{tag}> is empty: the setup must name it", str(path), line)
        return (path.parent / value)

    def flag(element, tag, default):
        value, line = text(element, tag)
        if value is None:
            return default
        if value.lower() not in ("true", "false"):
            raise ModelError(f"<{tag}> {value!r} is not true or false", str(path), line)
        return value.lower() == "true"

    for tag in ("states_file", "speeds_file"):
        value, line = text(tool, tag)
        if value is not None:
            raise UnsupportedError(f"<{tag}> is not supported yet", str(path), line)
    loads, _ = text(tool, "external_loads_file")
    force_sets, _ = text(tool, "force_set_files")
    physiology, line = text(analysis, "use_muscle_physiology")
    if physiology is not None and physiology.lower() not in ("true", "false"):
        raise ModelError(f"<use_muscle_physiology> {physiology!r} is not true or false", str(path),
                         line)
    results, _ = text(tool, "results_directory")
    setup = StaticOptimizationSetup(
        name=tool.get("name") or path.stem, file=path, model_file=required_file("model_file"),
        coordinates_file=required_file("coordinates_file"),
        initial_time=number(tool, "initial_time", -math.inf),
        final_time=number(tool, "final_time", math.inf),
        lowpass_cutoff=number(tool, "lowpass_cutoff_frequency_for_coordinates", -1.0),
        activation_exponent=number(analysis, "activation_exponent", 2.0),
        use_muscle_physiology=physiology is None or physiology.lower() == "true",
        results_directory=path.parent / (results or "."),
        external_loads_file=None if loads in (None, "Unassigned") else path.parent / loads,
        force_set_files=tuple(path.parent / f for f in (force_sets or "").split()),
        replace_force_set=flag(tool, "replace_force_set", False),
        use_model_force_set=flag(analysis, "use_model_force_set", True),
        output_precision=int(number(tool, "output_precision", 8)))
    if not 0 <= setup.output_precision <= 40:
        raise ModelError(f"<output_precision> {setup.output_precision} is not 0..40", str(path),
                         text(tool, "output_precision")[1])
    if setup.activation_exponent <= 0:
        raise ModelError(f"<activation_exponent> {setup.activation_exponent:g} must be positive",
                         str(path), text(analysis, "activation_exponent")[1])
    return setup


def static_optimization(setup: StaticOptimizationSetup, criterion: str | None = None,
                        actuator_files=(), reserves: float | None = None, moments=None,
                        passive: bool = False):
    """The ForceSharing of :func:`static_optimization_outputs`."""
    return static_optimization_outputs(setup, criterion, actuator_files, reserves, moments,
                                       passive)[0]


def static_optimization_outputs(setup: StaticOptimizationSetup, criterion: str | None = None,
                                actuator_files=(), reserves: float | None = None, moments=None,
                                passive: bool = False, model=None):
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
    of one subject share it). The force file's columns: muscleopt.forces.inputs.force_table."""
    from muscleopt.forces.actuators import actuator_moment_arms, with_actuators
    from muscleopt.forces.inputs import (external_force_records, force_table,
                                         moments_from_file, other_generalized_forces,
                                         static_optimization_forces)
    from muscleopt.forces.sharing import (coupled_motion, muscle_capacities, share_forces,
                                          unconstrained_coordinates, unconstrained_moments)
    from muscleopt.io import read_osim
    from muscleopt.io.external_loads import read_external_loads
    from muscleopt.io.motion import read_motion
    from muscleopt.kinematics.dynamics import (applied_external_loads, build_dynamics,
                                               external_wrenches, inverse_dynamics)
    from muscleopt.kinematics.motion import coordinate_trajectories
    from muscleopt.kinematics.skeleton import build_skeleton, configurations, joint_placements

    if model is None:
        model = read_osim(setup.model_file)
    skeleton = build_skeleton(model)
    unconstrained = unconstrained_coordinates(skeleton)
    forces = static_optimization_forces(model, unconstrained,
                                        tuple(setup.force_set_files) + tuple(actuator_files),
                                        setup.replace_force_set, setup.use_model_force_set,
                                        reserves)
    loads = (read_external_loads(setup.external_loads_file, setup.file.parent)
             if setup.external_loads_file is not None else None)
    moment_table = read_motion(moments) if moments is not None else None
    # StaticOptimization's target accelerations: the derivative of a spline
    # through the speeds (not the coordinates' second derivative, as in ID).
    trajectories = coordinate_trajectories(model, read_motion(setup.coordinates_file),
                                           setup.lowpass_cutoff, setup.initial_time,
                                           setup.final_time, accelerations_from_speeds=True)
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
