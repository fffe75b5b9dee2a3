"""An OpenSim AnalyzeTool setup with a StaticOptimization analysis, and the
whole job it describes as one library call.

Paths in the setup are relative to the setup file, as OpenSim reads them.
Units: seconds, hertz.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from muscleopt.errors import ModelError, UnsupportedError
from muscleopt.io.xml import parse_xml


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


def read_static_optimization_setup(path) -> StaticOptimizationSetup:
    path = Path(path)
    root = parse_xml(path).getroot()
    tool = root if root.tag == "AnalyzeTool" else root.find("AnalyzeTool")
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
        value = None if found is None or found.text is None else found.text.strip()
        return value or None, (found if found is not None else element).sourceline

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

    for tag in ("external_loads_file", "states_file", "speeds_file", "force_set_files"):
        value, line = text(tool, tag)
        if value is not None:
            raise UnsupportedError(f"<{tag}> is not supported yet", str(path), line)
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
        results_directory=path.parent / (results or "."))
    if setup.activation_exponent <= 0:
        raise ModelError(f"<activation_exponent> {setup.activation_exponent:g} must be positive",
                         str(path), text(analysis, "activation_exponent")[1])
    return setup


def static_optimization(setup: StaticOptimizationSetup, criterion: str | None = None,
                        passive: bool = False):
    """Activations and forces of the setup's job (a ForceSharing). Criterion:
    "activation" for an exponent of 1 (the LP), else "activation-squared"
    with the setup's exponent, unless given. ``passive``: include the passive
    fiber forces (Kaufman et al. 1991; not OpenSim's)."""
    from muscleopt.forces.sharing import (coupled_motion, muscle_capacities, share_forces,
                                          unconstrained_moments)
    from muscleopt.io import read_osim
    from muscleopt.io.motion import read_motion
    from muscleopt.kinematics.dynamics import build_dynamics, inverse_dynamics
    from muscleopt.kinematics.motion import coordinate_trajectories
    from muscleopt.kinematics.skeleton import build_skeleton

    model = read_osim(setup.model_file)
    skeleton = build_skeleton(model)
    trajectories = coordinate_trajectories(model, read_motion(setup.coordinates_file),
                                           setup.lowpass_cutoff, setup.initial_time,
                                           setup.final_time)
    capacities = muscle_capacities(skeleton, trajectories,
                                   use_muscle_physiology=setup.use_muscle_physiology)
    order = [trajectories.coordinates.index(c) for c in skeleton.coordinate_names]
    motion = coupled_motion(skeleton, trajectories.values[:, order],
                            trajectories.speeds[:, order], trajectories.accelerations[:, order])
    moments = inverse_dynamics(build_dynamics(skeleton), *motion)
    required = unconstrained_moments(skeleton, motion[0], moments.values, capacities.coordinates)
    if criterion is None:
        criterion = "activation" if setup.activation_exponent == 1.0 else "activation-squared"
    return share_forces(capacities, required, criterion, setup.activation_exponent, passive)
