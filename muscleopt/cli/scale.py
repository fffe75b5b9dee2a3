"""The `muscleopt scale` and `muscleopt run` commands: one reference mapped onto one
target, from options or from a MuscleOptimizeTool setup file."""
from __future__ import annotations

import json
from pathlib import Path

import click

from muscleopt.cli.options import (cache_folder, cache_options, check_model_suffix, force_settings,
                                   global_options, mirror_pattern_of, muscles_file_option,
                                   parse_range, reference_muscles_file_option,
                                   reference_subject_options, sampling_options, scale_settings,
                                   transfer_options)
from muscleopt.cli.progress import Progress
from muscleopt.io.files import check_outputs, write_all_atomically
from muscleopt.mapping.settings import pattern_list


def run_scale(obj, reference, target, settings, *, output, report, force, output_format,
              muscles_file=None, reference_muscles_file=None, write_setup=None, setup=None,
              output_option="-o", forces=None, cache_dir=None, muscle_map=None, mirror=None):
    from muscleopt.cohort.cache import cached_plan
    from muscleopt.io.formats import default_output_path
    from muscleopt.io.formats.mjcf import included_files
    from muscleopt.io.models import read_model
    from muscleopt.io.writers import included_outputs, written_beside_target
    from muscleopt.mapping.design import design_label
    from muscleopt.mapping.scale import map_onto, progress_half, require_optimized
    from muscleopt.mapping.report import check_report_path, report_bytes, report_records, summary_text

    def refuse(output, target_model=None):
        """Every output refused before any work: wrong kind, an input, given
        twice, existing. An MJCF target whose muscles live in included files
        is written as several files: the copies are checked as the others."""
        named = [(output_option, output), ("--report", report), ("--write-setup", write_setup)]
        inputs = [reference, target, muscles_file, reference_muscles_file, setup, muscle_map]
        check_outputs(named, inputs, force)
        if output is None:
            return
        check_model_suffix(output, muscles_file if muscles_file is not None else target,
                            output_option)
        copies = included_outputs(target_model, output) if target_model is not None else {}
        if copies:
            check_outputs(named + [(f"{output_option} (copy of {Path(original).name})", copy)
                                   for original, copy in copies.items()],
                          inputs + [*included_files(target), *copies], force)

    def name_by_designs(designs):
        """The default output, named by how the poses were chosen (known
        before any sampling), and checked as the other outputs."""
        nonlocal output
        output = default_output_path(target, muscles_file,
                                     design_label(designs.values(), settings.n_eval),
                                     beside_target=written_beside_target(target_model))
        refuse(output, target_model)

    refuse(output)
    if report is not None:
        check_report_path(report)
    pairs = None
    if muscle_map is not None:
        from muscleopt.mapping.names import read_muscle_map
        pairs = read_muscle_map(muscle_map)
    progress = Progress(not obj.quiet, "scaling")
    halves = lambda offset: progress_half(progress, offset)
    try:
        target_model = read_model(target, muscles_file)
        if output is not None:
            refuse(output, target_model)
        # The reference's plan comes from the cache when an entry exists.
        plan = cached_plan(reference, settings, muscles_file=reference_muscles_file,
                           cache_dir=cache_dir, progress=halves(0),
                           warn=lambda message: click.echo(f"warning: {message}", err=True),
                           note=obj.info if obj.verbose else None,
                           designs_known=name_by_designs if output is None else None,
                           targets=1)
        result = map_onto(plan, target_model, halves(1), muscle_map=pairs, symmetric=mirror)
    finally:
        progress.close()
    require_optimized(result)
    if forces is not None:
        from muscleopt.mapping.force import scale_forces
        result = scale_forces(result, forces)
    outputs = list(result.model_files(output))
    if report is not None:
        outputs.append((report, report_bytes(result, str(report))))
    if write_setup is not None:
        from muscleopt.mapping.setup import setup_bytes
        outputs.append((write_setup, setup_bytes(result, write_setup, output)))
    write_all_atomically(outputs, force=force)
    if output_format == "json":
        click.echo(json.dumps(report_records(result), indent=2))
    elif not obj.quiet:
        click.echo(summary_text(result))
    obj.info("wrote " + ", ".join(str(path) for path, _ in outputs))
    for muscle in result.muscles:
        for warning in muscle.warnings:
            if obj.verbose:
                obj.info(f"warning: {muscle.muscle}: {warning}")
    return result


@click.command(name="scale")
@global_options
@click.argument("reference", type=click.Path(path_type=Path))
@click.argument("target", type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path), default=None,
              help="Optimized model (default: <target stem>_opt_N<N> in the current folder; "
                   "_opt_S<P> for Sobol designs of P poses, _opt_N<N>_S<P> for both; next to "
                   "the target for an MJCF model whose muscles live in included files).")
@click.option("--report", type=click.Path(path_type=Path), default=None,
              help="Per-muscle report, .csv or .json.")
@sampling_options
@muscles_file_option("Muscles of a URDF target in a separate file; -o is then the optimized "
                     "muscles file.")
@reference_muscles_file_option
@click.option("--write-setup", type=click.Path(path_type=Path), default=None,
              help="Also write these settings as a MuscleOptimizeTool setup file.")
@click.option("--format", "output_format", type=click.Choice(["text", "json"]), default="text",
              help="Summary on stdout as a table or JSON.")
@click.option("--force", is_flag=True, help="Overwrite existing output files.")
@click.option("--force-scaling", type=click.Choice(["none", "volume", "mass"]), default="none",
              show_default=True, help="Also give the subject its maximum isometric forces: "
              "volume (Handsfield 2014: needs --height, --mass, --reference-height, "
              "--reference-mass) or mass (mass^(2/3): needs --mass, --reference-mass).")
@click.option("--height", type=float, default=None, help="The subject's height (m).")
@click.option("--mass", type=float, default=None, help="The subject's body mass (kg).")
@reference_subject_options
@transfer_options
@cache_options
@click.pass_obj
def scale_command(obj, reference, target, output, report, n_eval, min_increment, sampling,
                  max_poses, fiber_range, muscle_patterns, coordinate_patterns, activation,
                  muscles_file, reference_muscles_file, write_setup, output_format, force,
                  force_scaling, height, mass, reference_height, reference_mass,
                  specific_tension, muscle_map, symmetric, mirror_pattern, cache_dir, no_cache):
    """Estimate optimal fiber length and tendon slack length of TARGET's muscles
    by mapping REFERENCE's normalized muscle operating ranges onto it.

    \b
    Example:
      muscleopt scale sample_models/leg_reference.osim sample_models/leg_target.osim \\
          --n-eval 10 --report report.csv
    """
    settings = scale_settings(
        n_eval=n_eval, sampling=sampling, max_poses=max_poses,
        activation=activation, fiber_range=parse_range(fiber_range),
        min_increment_degrees=min_increment,
        muscles=pattern_list(muscle_patterns), coordinates=pattern_list(coordinate_patterns))
    mirror = mirror_pattern_of(symmetric, mirror_pattern)
    forces = force_settings(force_scaling, height=height, mass=mass,
                            reference_height=reference_height, reference_mass=reference_mass,
                            specific_tension=specific_tension)
    run_scale(obj, reference, target, settings, output=output, report=report,
              force=force, output_format=output_format, muscles_file=muscles_file,
              reference_muscles_file=reference_muscles_file, write_setup=write_setup,
              forces=forces, cache_dir=cache_folder(cache_dir, no_cache), muscle_map=muscle_map,
              mirror=mirror)


@click.command()
@global_options
@click.argument("setup", type=click.Path(path_type=Path))
@click.option("--report", type=click.Path(path_type=Path), default=None,
              help="Per-muscle report, .csv or .json.")
@click.option("--format", "output_format", type=click.Choice(["text", "json"]), default="text")
@click.option("--force", is_flag=True, help="Overwrite existing output files.")
@click.pass_obj
def run(obj, setup, report, output_format, force):
    """Run a MuscleOptimizeTool setup file of the OpenSim MuscleOptimizer plugin.

    \b
    Example:
      muscleopt run MuscleOptimizer_setup.xml
    """
    from muscleopt.mapping.setup import read_setup

    setup_file = read_setup(setup)
    run_scale(obj, setup_file.reference_model, setup_file.model, setup_file.settings,
              output=setup_file.output_model_file, report=report, force=force,
              output_format=output_format, setup=setup, output_option="<output_model_file>")
