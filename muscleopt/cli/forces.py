"""``muscleopt forces``: static optimization from an OpenSim AnalyzeTool
setup, or of an MJCF model over a motion (a thin layer over
muscleopt.forces; scipy.optimize is imported only when the command runs)."""
from __future__ import annotations

import math
import os
from dataclasses import replace
from pathlib import Path

import click

from muscleopt.cli.options import global_options
from muscleopt.errors import UserError


@click.command("forces")
@global_options
@click.argument("mjcf_model", metavar="[MODEL.xml]", required=False,
                type=click.Path(dir_okay=False))
@click.option("--setup", "setup_files", multiple=True,
              type=click.Path(dir_okay=False),
              help="OpenSim AnalyzeTool setup with a StaticOptimization analysis; repeatable "
                   "(a cohort's trials in one run: every result is written, or none).")
@click.option("--motion", "motion_file", type=click.Path(dir_okay=False), default=None,
              help="With an MJCF MODEL.xml: the joints' motion, a .mot/.sto or a qpos CSV "
                   "(time, then one column per hinge or slide joint, MuJoCo's qpos).")
@click.option("--exponent", type=float, default=None,
              help="Activation exponent p of sum a^p (MJCF default 2; with --setup it "
                   "replaces the setup's activation_exponent); 1 means the LP.")
@click.option("--lowpass-cutoff", type=float, default=None, metavar="HZ",
              help="With MODEL.xml: low-pass filter the motion's coordinates as OpenSim does "
                   "(default: none).")
@click.option("--start", "start_time", type=float, default=None, metavar="S",
              help="With MODEL.xml: the first time (s) of the window (default: the motion's).")
@click.option("--end", "end_time", type=float, default=None, metavar="S",
              help="With MODEL.xml: the last time (s) of the window (default: the motion's).")
@click.option("--results-dir", type=click.Path(file_okay=False), default=None,
              help="Folder for the outputs (default: each setup's results_directory; with "
                   "MODEL.xml the current folder); made if missing (its parent must exist), as "
                   "OpenSim's AnalyzeTool makes it.")
@click.option("--criterion", type=click.Choice(["activation-squared", "activation"]), default=None,
              help="Sum of a^p (the setup's activation_exponent) or sum of a (an LP); default "
                   "from the setup's exponent (1: the LP).")
@click.option("--passive", is_flag=True,
              help="Include the muscles' passive fiber forces (Kaufman et al. 1991; OpenSim "
                   "leaves them out): their moments are taken off what the activations must "
                   "produce, and the forces written include them.")
@click.option("--actuators", "actuator_files", multiple=True, type=click.Path(dir_okay=False),
              help="OpenSim ForceSet XML of CoordinateActuator, PointActuator and TorqueActuator "
                   "(residuals, reserves) added as unknowns after the setup's force_set_files; "
                   "repeatable.")
@click.option("--reserves", type=float, default=None, metavar="N_M",
              help="Add a reserve CoordinateActuator <coordinate>_reserve with this optimal "
                   "force (N m, or N) on every unconstrained coordinate.")
@click.option("--moments", "moments_file", type=click.Path(dir_okay=False), default=None,
              help="InverseDynamicsTool output (<coordinate>_moment / _force columns) to use "
                   "instead of computing the generalized forces (the setup's external loads "
                   "are then not applied: they are in the file); frames matched by time. One "
                   "trial's: with one --setup only.")
@click.option("--plots", "plots_folder", type=click.Path(path_type=Path), default=None,
              help="Also write activations.png and forces.png over time into this folder "
                   "(made if missing; its parent must exist); with several setups, into a "
                   "folder per setup name inside it.")
@click.option("--strict", is_flag=True,
              help="Refuse what is otherwise a warning about the inputs: a time window past "
                   "the motion's times (else clipped to them), motion columns that are not "
                   "coordinates, a locked coordinate without a column.")
@click.option("--force", is_flag=True, help="Overwrite existing outputs (never an input).")
@click.pass_obj
def forces(obj, mjcf_model, setup_files, motion_file, exponent, lowpass_cutoff, start_time,
           end_time, results_dir, criterion, passive, actuator_files, reserves, moments_file,
           plots_folder, strict, force):
    """Muscle activations and forces that produce the motion's joint moments
    (OpenSim's static optimization: minimal sum of |x|^p over every muscle
    activation and actuator control), written as OpenSim writes them: from an
    OpenSim AnalyzeTool setup (--setup), or for an MJCF model and a motion
    (MuJoCo's inverse dynamics, muscle gains and moment arms). From a setup,
    <name>_StaticOptimization_certificate.sto goes beside them: per frame the
    objective, its duality gap and KKT residual, and a status (0 optimal,
    1 infeasible, 2 not proven optimal).

    \b
    Examples:
      muscleopt forces --setup ../shared/models/opensim-static-optimization/arm26_Setup_StaticOptimization.xml --results-dir so_results --reserves 10
      muscleopt forces --setup arm26_Setup_StaticOptimization.xml --results-dir so_results
      muscleopt forces myoelbow_2dof6muscles.xml --motion elbow.csv --results-dir so_results
    """
    if mjcf_model is not None or motion_file is not None:
        return _forces_mjcf(mjcf_model, setup_files, motion_file, exponent, lowpass_cutoff,
                            (start_time, end_time), results_dir, criterion, passive,
                            actuator_files, reserves, moments_file, plots_folder, force,
                            obj.quiet, strict)
    if not setup_files:
        raise UserError("forces needs --setup SETUP.xml (OpenSim), or an MJCF MODEL.xml with "
                        "--motion")
    if lowpass_cutoff is not None:
        raise UserError("--lowpass-cutoff applies to MJCF models; an OpenSim setup gives "
                        "<lowpass_cutoff_frequency_for_coordinates>")
    if start_time is not None or end_time is not None:
        raise UserError(f"--{'start' if start_time is not None else 'end'} applies to MJCF "
                        "models; an OpenSim setup gives <initial_time> and <final_time>")
    if exponent is not None and not (exponent > 0 and exponent < float("inf")):
        raise UserError(f"--exponent {exponent:g}: must be a positive number")
    from muscleopt.forces.setup import (read_static_optimization_setup,
                                        static_optimization_inputs,
                                        static_optimization_outputs)
    from muscleopt.forces.storage import activation_bytes, certificate_bytes, force_bytes
    from muscleopt.io import read_osim
    from muscleopt.io.external_loads import external_loads_datafile
    from muscleopt.io.files import check_outputs, write_all_making_folders

    for path in (*setup_files, *actuator_files, *([moments_file] if moments_file else [])):
        if not Path(path).is_file():
            kind = "setup file" if path in setup_files else "file"
            raise UserError(f"{path}: no such {kind}")
    if reserves is not None and not (math.isfinite(reserves) and reserves > 0):
        raise UserError(f"--reserves {reserves:g}: the optimal force must be a finite number "
                        "above 0 (N m, or N)")
    if moments_file is not None and len(setup_files) > 1:
        raise UserError(f"{moments_file}: --moments holds one trial's moments; give one --setup "
                        f"with it (got {len(setup_files)})")
    if plots_folder is not None:
        from muscleopt.assess.plots import png_bytes
        from muscleopt.forces.plots import FILE_NAMES, figures

        if plots_folder.exists() and not plots_folder.is_dir():
            raise UserError(f"{plots_folder}: --plots must be a folder, and this is a file")
    several = len(setup_files) > 1
    jobs, checked, folders_made = [], [], []
    results_made, planned = [], {}  # results folders to make; outputs into them: path -> option
    inputs = [*setup_files, *actuator_files, moments_file]
    for setup_file in setup_files:
        setup = read_static_optimization_setup(setup_file)
        inputs += [setup.model_file, setup.coordinates_file, *setup.force_set_files]
        if setup.external_loads_file is not None:
            inputs += [setup.external_loads_file,
                       external_loads_datafile(setup.external_loads_file, setup.file.parent)]
        if exponent is not None:
            setup = replace(setup, activation_exponent=exponent)
        folder = Path(results_dir) if results_dir is not None else setup.results_directory
        if folder.exists() and not folder.is_dir():
            raise UserError(f"{folder}: the results folder is a file")
        if not folder.is_dir():
            parent = folder.parent if str(folder.parent) else Path(".")
            if not parent.is_dir():
                raise UserError(f"{folder}: cannot make the results folder: {parent} does "
                                "not exist")
            results_made.append(folder)
        outputs = [folder / f"{setup.name}_StaticOptimization_{kind}.sto"
                   for kind in ("activation", "force", "certificate")]
        where = f"{setup_file}: results" if several else "results"
        if folder.is_dir():
            checked.extend((where, path) for path in outputs)
        else:  # a folder to make holds nothing yet: only the names given twice are refused
            for path in outputs:
                if path in planned:
                    raise UserError(f"{path}: given as both {planned[path]} and {where}")
                planned[path] = where
        plots = None
        if plots_folder is not None:
            plots = plots_folder / setup.name if several else plots_folder
            if plots.exists() and not plots.is_dir():
                raise UserError(f"{plots}: --plots needs a folder here, and this is a file")
            option = f"{setup_file}: --plots" if several else "--plots"
            if plots.is_dir():  # else nothing in it exists yet, and it will be made
                checked.extend((option, plots / name) for name in FILE_NAMES)
            else:
                folders_made += [plots_folder, plots] if several else [plots]
        jobs.append((setup, outputs, plots))
    if plots_folder is not None:  # its parent may be a results folder about to be made
        parent = plots_folder.parent if str(plots_folder.parent) else Path(".")
        if not parent.is_dir() and parent not in results_made:
            raise UserError(f"{plots_folder}: the folder {plots_folder.parent} does not exist")
    # An output is never an input (nor reached through a symlink to one), and
    # no output is named like a folder --plots would make.
    check_outputs(checked, inputs, force=force)
    for made in dict.fromkeys(folders_made):
        for option, path in checked:
            if os.path.realpath(path) == os.path.realpath(made):
                raise UserError(f"{path}: given as both {option} and the --plots folder")
    contents, folders, lines = [], [], []
    models = {}  # each model file read once: a subject's trials share it
    for setup, outputs, plots in jobs:
        model_file = Path(setup.model_file).resolve()
        if model_file not in models:
            models[model_file] = read_osim(setup.model_file)
        prefix = f"{setup.name}: " if several else ""
        checked_inputs = static_optimization_inputs(setup, moments_file, models[model_file])
        _warn(checked_inputs.warnings, strict, prefix)
        sharing, table = static_optimization_outputs(setup, criterion, actuator_files, reserves,
                                                     moments_file, passive, models[model_file],
                                                     checked_inputs)
        _warn_infeasible(sharing, prefix)
        unproven = _warn_unproven(sharing, prefix)
        try:
            contents += [(outputs[0], activation_bytes(sharing, setup.output_precision)),
                         (outputs[1], force_bytes(sharing, table, setup.output_precision)),
                         (outputs[2], certificate_bytes(sharing, setup.output_precision))]
        except UserError as error:
            raise UserError(f"{prefix or f'{setup.file}: '}{error}") from None
        written = f"{outputs[0]}, {outputs[1]} and {outputs[2]}"
        if plots is not None:
            drawn = [(plots / name, png_bytes(make())) for name, make in figures(sharing)]
            contents += drawn
            folders.append(plots)
            written += f", and {len(drawn)} figures in {plots}"
        lines.append(f"{prefix}{len(sharing.time)} frames, {len(sharing.infeasible_frames)} "
                     f"infeasible" + (f", {len(unproven)} not proven optimal" if unproven else "")
                     + f"; wrote {written}")
    # Only now: a refused or failed run leaves no folder.
    write_all_making_folders(contents, results_made + ([plots_folder] + folders if folders else []),
                             force=force)
    if not obj.quiet:
        for line in lines:
            click.echo(line)


def _forces_mjcf(model_file, setup_files, motion_file, exponent, lowpass_cutoff, window,
                 results_dir, criterion, passive, actuator_files, reserves, moments_file,
                 plots_folder, force, quiet=False, strict=False):
    """``forces MODEL.xml --motion M``: muscleopt.forces.mujoco, written as
    for an OpenSim setup, named after the motion's file."""
    from muscleopt.forces.storage import activation_bytes, certificate_bytes, force_bytes
    from muscleopt.io.files import check_outputs, write_all_making_folders
    from muscleopt.io.formats.mjcf import root_element

    if model_file is None:
        raise UserError("--motion goes with an MJCF MODEL.xml (an OpenSim setup names its "
                        "coordinates_file)")
    for given, option in ((setup_files, "--setup"), (actuator_files, "--actuators"),
                          (moments_file, "--moments")):
        if given:
            raise UserError(f"{option} applies to OpenSim setups, not to the MJCF model "
                            f"{model_file}")
    if passive:
        raise UserError("--passive: a MuJoCo muscle's passive force always acts (its bias is "
                        "part of MuJoCo's actuator force)")
    if motion_file is None:
        raise UserError(f"{model_file}: an MJCF model needs --motion (a .mot/.sto, or a qpos CSV)")
    for path in (model_file, motion_file):
        if not Path(path).is_file():
            raise UserError(f"{path}: no such file")
    if root_element(model_file) != "mujoco":
        raise UserError(f"{model_file}: not an MJCF model (<mujoco>); give an OpenSim model "
                        "through --setup")
    folder = Path(results_dir) if results_dir is not None else Path(".")
    if folder.exists() and not folder.is_dir():
        raise UserError(f"{folder}: --results-dir must be a folder, and this is a file")
    if not (folder.parent if str(folder.parent) else Path(".")).is_dir():
        raise UserError(f"{folder}: the folder {folder.parent} does not exist")
    name = Path(motion_file).stem
    outputs = [folder / f"{name}_StaticOptimization_{kind}.sto"
               for kind in ("activation", "force", "certificate")]
    plots = None
    # A folder not there yet holds no file to refuse (it is made after the work).
    checked = [("results", path) for path in outputs] if folder.is_dir() else []
    if plots_folder is not None:
        from muscleopt.assess.plots import png_bytes
        from muscleopt.forces.plots import FILE_NAMES, figures

        plots = plots_folder
        if plots.exists() and not plots.is_dir():
            raise UserError(f"{plots}: --plots must be a folder, and this is a file")
        parent = plots.parent if str(plots.parent) else Path(".")
        if not parent.is_dir() and parent.resolve() != folder.resolve():
            raise UserError(f"{plots}: the folder {plots.parent} does not exist")
        if plots.is_dir():
            checked += [("--plots", plots / file) for file in FILE_NAMES]
    check_outputs(checked, inputs=[model_file, motion_file], force=force)
    from muscleopt.forces.mujoco import read_motion_file, static_optimization
    from muscleopt.io.models import read_model

    model = read_model(model_file)
    motion = read_motion_file(motion_file)
    start, end = (-math.inf if window[0] is None else window[0],
                  math.inf if window[1] is None else window[1])
    result = static_optimization(model, motion, criterion, 2.0 if exponent is None else exponent,
                                 reserves, -1.0 if lowpass_cutoff is None else lowpass_cutoff,
                                 start, end)
    sharing = result.sharing
    _warn(result.warnings, strict)
    _warn_infeasible(sharing)
    unproven = _warn_unproven(sharing)
    contents = [(outputs[0], activation_bytes(sharing, 8)),
                (outputs[1], force_bytes(sharing, None, 8)),
                (outputs[2], certificate_bytes(sharing, 8))]
    written = f"{outputs[0]}, {outputs[1]} and {outputs[2]}"
    if plots is not None:
        drawn = [(plots / file, png_bytes(make())) for file, make in figures(sharing)]
        contents += drawn
        written += f", and {len(drawn)} figures in {plots}"
    # Only now: a refused or failed run leaves no folder.
    write_all_making_folders(contents, [folder, plots], force=force)
    if not quiet:
        click.echo(f"{len(sharing.time)} frames, {len(sharing.infeasible_frames)} infeasible"
                   + (f", {len(unproven)} not proven optimal" if unproven else "")
                   + f"; wrote {written}")


def _warn(warnings, strict: bool, prefix: str = "") -> None:
    """Input warnings on stderr; with --strict the first one is a refusal."""
    for warning in warnings:
        if strict:
            raise UserError(f"{prefix}{warning} (--strict)")
        click.echo(f"warning: {prefix}{warning}", err=True)


def _warn_unproven(sharing, prefix: str = "") -> list[int]:
    """One warning a frame whose certificate does not prove the optimum; returns those frames."""
    unproven = [f for f, word in enumerate(sharing.status) if word not in ("optimal", "infeasible")]
    for f in unproven:
        click.echo(f"warning: {prefix}t = {sharing.time[f]:.6f} s: not proven optimal "
                   f"({sharing.status[f]}; duality gap {sharing.duality_gap[f]:.3g}, KKT "
                   f"residual {sharing.kkt_residual[f]:.3g})", err=True)
    return unproven


def _warn_infeasible(sharing, prefix: str = "") -> None:
    """One warning a frame the muscles cannot balance, with its missing moments."""
    shown = sharing.missing_mask()
    for f in sharing.infeasible_frames:
        missing = ", ".join(f"{c} {m:.6g}" for c, m, s in zip(
            sharing.coordinates, sharing.missing_moment[f], shown[f]) if s)
        click.echo(f"warning: {prefix}t = {sharing.time[f]:.6f} s: the muscles cannot produce "
                   f"the moments; missing {missing}", err=True)
