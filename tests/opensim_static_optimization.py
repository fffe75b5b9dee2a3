"""OpenSim 4.6's AnalyzeTool + StaticOptimization on a short synthetic motion,
run in a subprocess (the tool writes logs and files into its working folder),
and the same job through muscleopt, for the force-sharing tests.

A job: a model copy with every coordinate locked at its default except a
few free ones, which move smoothly within their ranges; a .mot of all
coordinates (dependent ones from their couplers); an AnalyzeTool setup.
"""
from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lxml import etree

from muscleopt.io import read_osim
from muscleopt.io.motion import read_motion

STEP = 0.01  # s, the motion's sampling
DURATION = 1.0  # s
# IPOPT's tolerance for OpenSim (its default 1e-4 leaves Σa² up to 0.5 %
# above the optimum on gait2392; muscleopt ignores the element).
CONVERGENCE = 1e-10

_RUN = """
import sys, opensim
opensim.Logger.removeFileSink()
opensim.Logger.setLevelString("Error")
opensim.AnalyzeTool(sys.argv[1]).run()
"""

_DEGROOTE = """
import sys, opensim
opensim.Logger.removeFileSink()
opensim.Logger.setLevelString("Error")
model = opensim.Model(sys.argv[1])
model.initSystem()
opensim.DeGrooteFregly2016Muscle.replaceMuscles(model)
model.finalizeConnections()
model.printToXML(sys.argv[2])
"""


@dataclass(frozen=True)
class Job:
    setup: Path
    model: Path
    folder: Path
    name: str


def _python(script, *args, cwd):
    done = subprocess.run([sys.executable, "-c", script, *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=600)
    if done.returncode != 0:
        raise RuntimeError(f"OpenSim subprocess failed ({done.returncode}): {done.stderr[-2000:]}")


def to_degroote(source: Path, target: Path) -> Path:
    """The model with every muscle replaced by OpenSim's own conversion
    (DeGrooteFregly2016Muscle::replaceMuscles)."""
    _python(_DEGROOTE, source, target, cwd=target.parent)
    return target


def locked_copy(source: Path, target: Path, free, keep=None) -> Path:
    """The model with every coordinate but ``free`` (and coupled ones) locked;
    with ``keep`` (a predicate on names), only the muscles it keeps."""
    model = read_osim(source)
    dependent = {c.dependent for c in model.couplers}
    tree = etree.parse(str(source))
    if keep is not None:
        for element in [e for e in tree.iter() if e.get("name") in model.muscles]:
            if not keep(element.get("name")):
                element.getparent().remove(element)
    for element in tree.iter("Coordinate"):
        name = element.get("name")
        if name in free or name in dependent or name not in model.coordinates:
            continue
        locked = element.find("locked")
        if locked is None:
            locked = etree.SubElement(element, "locked")
        locked.text = "true"
    tree.write(str(target))
    return target


def synthetic_motion(model_path: Path, target: Path, free) -> Path:
    """q(t) of every coordinate: the free ones a sum of two sines within the
    middle 30 % of their ranges, the rest at their defaults, dependent
    coordinates from their couplers. Radians and metres, inDegrees=no."""
    model = read_osim(model_path)
    time = np.round(np.arange(0.0, DURATION + STEP / 2, STEP), 10)
    values = {}
    for k, name in enumerate(model.coordinates):
        coordinate = model.coordinates[name]
        low, high = coordinate.range
        if name in free:
            middle, half = 0.5 * (low + high), 0.15 * (high - low)
            phase = 0.9 * k
            values[name] = middle + half * (0.7 * np.sin(2 * np.pi * 0.5 * time + phase)
                                            + 0.3 * np.sin(2 * np.pi * 1.1 * time + 2 * phase))
        else:
            values[name] = np.full_like(time, coordinate.default_value)
    for coupler in model.couplers:
        independents = np.column_stack([values[c] for c in coupler.independents])
        values[coupler.dependent] = np.asarray(coupler.function(independents[:, 0]), dtype=float)
    labels = list(model.coordinates)
    lines = ["synthetic", "version=1", f"nRows={time.size}", f"nColumns={len(labels) + 1}",
             "inDegrees=no", "endheader", "\t".join(["time", *labels])]
    for i, t in enumerate(time):
        lines.append("\t".join([f"{t:.6f}", *(f"{values[n][i]:.15g}" for n in labels)]))
    target.write_text("\n".join(lines) + "\n")
    return target


def write_setup(folder: Path, name: str, model: Path, motion: Path, start: float, end: float,
                exponent: float = 2.0, physiology: bool = True) -> Path:
    text = f"""<?xml version="1.0" encoding="UTF-8"?>
<OpenSimDocument Version="40000">
<AnalyzeTool name="{name}">
<model_file>{model.name}</model_file>
<replace_force_set>false</replace_force_set>
<force_set_files></force_set_files>
<results_directory>.</results_directory>
<output_precision>20</output_precision>
<initial_time>{start}</initial_time>
<final_time>{end}</final_time>
<solve_for_equilibrium_for_auxiliary_states>false</solve_for_equilibrium_for_auxiliary_states>
<AnalysisSet name="Analyses"><objects>
<StaticOptimization name="StaticOptimization">
<on>true</on><start_time>0</start_time><end_time>{DURATION}</end_time><step_interval>1</step_interval>
<in_degrees>true</in_degrees><use_model_force_set>true</use_model_force_set>
<activation_exponent>{exponent}</activation_exponent>
<use_muscle_physiology>{str(physiology).lower()}</use_muscle_physiology>
<optimizer_convergence_criterion>{CONVERGENCE}</optimizer_convergence_criterion>
<optimizer_max_iterations>1000</optimizer_max_iterations>
</StaticOptimization>
</objects><groups/></AnalysisSet>
<ControllerSet name="Controllers"><objects/><groups/></ControllerSet>
<external_loads_file></external_loads_file>
<states_file></states_file>
<coordinates_file>{motion.name}</coordinates_file>
<speeds_file></speeds_file>
<lowpass_cutoff_frequency_for_coordinates>-1</lowpass_cutoff_frequency_for_coordinates>
</AnalyzeTool>
</OpenSimDocument>
"""
    path = folder / f"{name}_Setup_StaticOptimization.xml"
    path.write_text(text)
    return path


def stronger(path: Path, factor: float) -> Path:
    """Every max_isometric_force of the model file times ``factor``, in place."""
    tree = etree.parse(str(path))
    for element in tree.iter("max_isometric_force"):
        element.text = repr(float(element.text) * factor)
    tree.write(str(path))
    return path


def prepare(folder: Path, name: str, source: Path, free, start=0.30, end=0.36, exponent=2.0,
            physiology=True, degroote=False, strength=1.0, keep=None) -> Job:
    """Model copy (locked, optionally converted to DeGrooteFregly2016 muscles,
    optionally ``strength`` times stronger), motion and setup in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    model = folder / f"{name}.osim"
    if degroote:
        locked_copy(source, folder / f"{name}_thelen.osim", free, keep)
        to_degroote(folder / f"{name}_thelen.osim", model)
    else:
        locked_copy(source, model, free, keep)
    if strength != 1.0:
        stronger(model, strength)
    motion = synthetic_motion(model, folder / f"{name}_motion.mot", free)
    setup = write_setup(folder, name, model, motion, start, end, exponent, physiology)
    return Job(setup, model, folder, name)


def run_opensim(job: Job):
    """OpenSim's (time, activations, forces) tables as Motions."""
    _python(_RUN, job.setup, cwd=job.folder)
    return (read_motion(job.folder / f"{job.name}_StaticOptimization_activation.sto"),
            read_motion(job.folder / f"{job.name}_StaticOptimization_force.sto"))


def muscleopt_inputs(job: Job, physiology=True):
    """Our capacities and inverse-dynamics moments for the job."""
    from muscleopt.forces.setup import read_static_optimization_setup
    from muscleopt.forces.sharing import coupled_motion, muscle_capacities, unconstrained_moments
    from muscleopt.kinematics.dynamics import build_dynamics, inverse_dynamics
    from muscleopt.kinematics.motion import coordinate_trajectories
    from muscleopt.kinematics.skeleton import build_skeleton

    setup = read_static_optimization_setup(job.setup)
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
    return setup, capacities, unconstrained_moments(skeleton, motion[0], moments.values,
                                                    capacities.coordinates)
