"""The muscleopt command line: a thin layer over the library.

Messages go to stderr, results the user asked for to stdout or files. A
user's mistake ends in one line and exit code 2; an internal error in exit
code 1 (``--debug`` shows the traceback).
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path

# The work is many small arrays: BLAS threads gain nothing and OpenBLAS
# starting them costs ~0.2 s of CPU per process. Set before numpy loads; a
# user's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import click  # noqa: E402  (after the thread setting, as everything below)

from muscleopt import __version__
from muscleopt.batch_cli import cache_options, cache_folder
from muscleopt.errors import UserError
from muscleopt.io.files import check_outputs, write_all_atomically
from muscleopt.cli_options import (muscles_file_option, reference_muscles_file_option,
                                   reference_subject_options, sampling_options)
from muscleopt.mapping.settings import pattern_list

EXIT_USER_ERROR = 2
EXIT_INTERNAL_ERROR = 1
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report it


class Context:
    def __init__(self, quiet: bool, verbose: bool, debug: bool):
        self.quiet, self.verbose, self.debug = quiet, verbose, debug

    def info(self, message: str) -> None:
        if not self.quiet:
            click.echo(message, err=True)


def _global_options(command):
    """-q/-v/--debug accepted after the command too (``muscleopt scale A B -q``)."""
    def flag(attribute):
        def callback(context, parameter, value):
            if value:
                setattr(context.find_object(Context), attribute, True)
        return callback

    for names, attribute, text in ((("-q", "--quiet"), "quiet", "Print no messages, only results."),
                                   (("-v", "--verbose"), "verbose", "Print more detail."),
                                   (("--debug",), "debug", "Show the traceback of internal errors.")):
        command = click.option(*names, attribute + "_", is_flag=True, expose_value=False,
                               callback=flag(attribute), help=text)(command)
    return command


class Progress:
    """click's progress bar on stderr, shown for runs over a second, only on a
    terminal and not with --quiet; called as ``progress(done, total)``."""

    def __init__(self, enabled: bool, label: str):
        self.enabled = enabled and sys.stderr.isatty()
        self.label = label
        self.started = time.perf_counter()
        self.bar = None

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or time.perf_counter() - self.started < 1.0:
            return
        if self.bar is None:
            self.bar = click.progressbar(length=total, label=self.label, file=sys.stderr)
        self.bar.update(done - self.bar.pos)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.render_finish()


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="muscleopt")
@click.option("-q", "--quiet", is_flag=True, help="Print no messages, only results.")
@click.option("-v", "--verbose", is_flag=True, help="Print more detail.")
@click.option("--debug", is_flag=True, help="Show the traceback of internal errors.")
@click.pass_context
def main(context, quiet, verbose, debug):
    """Physiologically valid optimal fiber lengths and tendon slack lengths for
    scaled and subject-specific musculoskeletal models (Modenese et al. 2016).

    \b
    Examples:
      muscleopt inspect sample_models/leg_reference.osim
      muscleopt scale sample_models/leg_reference.osim sample_models/leg_target.osim
      muscleopt sample MODEL.osim --poses POSES.csv -o LENGTHS.csv
    """
    context.obj = Context(quiet, verbose, debug)


@main.command()
@_global_options
@click.argument("model", type=click.Path(path_type=Path))
@click.option("--format", "output_format", type=click.Choice(["text", "json"]), default="text",
              help="Output format on stdout.")
@muscles_file_option("Muscles of a URDF model in a separate file.")
@click.pass_obj
def inspect(obj, model, output_format, muscles_file):
    """Print a model's muscles and coordinates.

    \b
    Example:
      muscleopt inspect sample_models/leg_reference.osim --format json
    """
    from muscleopt.inspect import describe, describe_text
    from muscleopt.io.models import read_model

    description = describe(read_model(model, muscles_file))
    if output_format == "json":
        click.echo(json.dumps(description, indent=2))
    else:
        click.echo(describe_text(description))


@main.command()
@_global_options
@click.argument("model", type=click.Path(path_type=Path))
@click.option("--poses", "poses_file", type=click.Path(path_type=Path), required=True,
              help="CSV: coordinate names as header, one pose a row (radians, metres).")
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              help="Output CSV, one row per pose and muscle.")
@click.option("--activation", type=float, default=1.0, show_default=True,
              help="Activation for the fiber-tendon equilibrium.")
@click.option("--muscles", "muscle_patterns", multiple=True,
              help="Muscles (names or glob patterns, comma separated); default all.")
@muscles_file_option("Muscles of a URDF model in a separate file.")
@click.option("--moment-arms", is_flag=True,
              help="Add moment_arm_<coordinate> columns (m, or m/m for a translational "
                   "coordinate; 0 where the muscle does not span it).")
@click.option("--force", is_flag=True, help="Overwrite an existing output file.")
@click.pass_obj
def sample(obj, model, poses_file, output, activation, muscle_patterns, muscles_file,
           moment_arms, force):
    """Musculotendon length and muscle equilibrium of every muscle in given poses.

    Coordinates not named in POSES.csv stay at their default; dependent
    coordinates follow their couplers.

    \b
    Example:
      muscleopt sample sample_models/leg_reference.osim --poses poses.csv -o lengths.csv
    """
    from muscleopt.io.models import read_model
    from muscleopt.io.tables import read_poses
    from muscleopt.mapping.settings import activation_value
    from muscleopt.sample import write_sample_csv

    activation = _setting(activation_value, activation)
    check_outputs([("-o", output)], [model, poses_file, muscles_file], force)
    description = read_model(model, muscles_file)
    poses = read_poses(poses_file, description)
    for warning in poses.warnings:
        obj.info(f"warning: {warning}")
    rows = []

    def write(stream):
        rows.append(write_sample_csv(stream, description, poses, activation,
                                     pattern_list(muscle_patterns), moment_arms=moment_arms))

    write_all_atomically([(output, write)], force=force)
    obj.info(f"wrote {rows[0]} rows ({len(poses)} poses) to {output}")


def _parse_range(text: str | None):
    if text is None:
        return None
    try:
        low, high = (float(v) for v in text.split(","))
    except ValueError:
        raise UserError(f"--fiber-range must be LO,HI (two numbers), got {text!r}") from None
    return low, high


# The CLI option of each ScaleSettings field, to say a library error in the CLI's words.
OPTIONS = {"n_eval": "--n-eval", "min_increment": "--min-increment", "activation": "--activation",
           "muscles": "--muscles", "coordinates": "--coordinates", "fiber_range": "--fiber-range",
           "sampling": "--sampling", "max_poses": "--max-poses"}


def _setting(check, *args, shown=None, **values):
    """``check(*args, **values)`` (a ScaleSettings or one of its field checks)
    with its SettingError said in the CLI's words."""
    from muscleopt.mapping.settings import SettingError

    try:
        return check(*args, **values)
    except SettingError as error:
        shown = shown if error.field == "min_increment" else None
        raise UserError(error.say(OPTIONS.get(error.field, error.field), shown)) from None


def scale_settings(*, min_increment_degrees=None, **values):
    """One ScaleSettings from the CLI's values (``--min-increment`` in
    degrees); its errors said in the CLI's words."""
    from muscleopt.mapping.settings import ScaleSettings

    if min_increment_degrees is not None:
        values["min_increment"] = math.radians(min_increment_degrees)
    return _setting(ScaleSettings, shown=min_increment_degrees, **values)


# The CLI option of each ForceSettings field.
FORCE_OPTIONS = {"method": "--force-scaling", "height": "--height", "mass": "--mass",
                 "reference_height": "--reference-height", "reference_mass": "--reference-mass",
                 "specific_tension": "--specific-tension"}


def force_settings(method="none", **values):
    """One ForceSettings from the CLI's values; its errors said in the
    CLI's words. Heights and masses given with no method that uses them
    are refused: they would silently change nothing."""
    from muscleopt.mapping.force import ForceSettings, MissingSettingError, used_by
    from muscleopt.mapping.settings import SettingError

    unused = [FORCE_OPTIONS[k] for k, v in values.items()
              if v is not None and k != "specific_tension" and k not in used_by(method)]
    if unused:
        raise UserError(f"{', '.join(unused)} {'has' if len(unused) == 1 else 'have'} no effect "
                        f"with --force-scaling {method} (volume uses the heights and masses, "
                        "mass only the masses)")
    try:
        return ForceSettings(method, **{k: v for k, v in values.items() if v is not None})
    except MissingSettingError as error:
        raise UserError(error.say(FORCE_OPTIONS[error.field], method_name="--force-scaling")) \
            from None
    except SettingError as error:
        raise UserError(error.say(FORCE_OPTIONS.get(error.field, error.field))) from None


def run_scale(obj, reference, target, settings, *, output, report, force, output_format,
              muscles_file=None, reference_muscles_file=None, write_setup=None, setup=None,
              output_option="-o", forces=None, cache_dir=None):
    from muscleopt.cache import cached_plan
    from muscleopt.io.formats import default_output_path
    from muscleopt.io.mjcf import included_files
    from muscleopt.io.models import read_model
    from muscleopt.io.writers import included_outputs
    from muscleopt.mapping.design import design_label
    from muscleopt.mapping.scale import map_onto, require_optimized
    from muscleopt.report import check_report_path, report_bytes, report_records, summary_text

    def refuse(output, target_model=None):
        """Every output refused before any work: wrong kind, an input, given
        twice, existing. An MJCF target whose muscles live in included files
        is written as several files: the copies are checked as the others."""
        named = [(output_option, output), ("--report", report), ("--write-setup", write_setup)]
        inputs = [reference, target, muscles_file, reference_muscles_file, setup]
        check_outputs(named, inputs, force)
        if output is None:
            return
        _check_model_suffix(output, muscles_file if muscles_file is not None else target,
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
                                     design_label(designs.values(), settings.n_eval))
        refuse(output, target_model)

    refuse(output)
    if report is not None:
        check_report_path(report)
    progress = Progress(not obj.quiet, "scaling")
    halves = lambda offset: lambda done, total: progress(offset * total + done, 2 * total)
    try:
        target_model = read_model(target, muscles_file)
        if output is not None:
            refuse(output, target_model)
        # The reference's plan comes from the cache when an entry exists.
        plan = cached_plan(reference, settings, muscles_file=reference_muscles_file,
                           cache_dir=cache_dir, progress=halves(0),
                           warn=lambda message: click.echo(f"warning: {message}", err=True),
                           note=obj.info if obj.verbose else None,
                           designs_known=name_by_designs if output is None else None)
        result = map_onto(plan, target_model, halves(1))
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
        from muscleopt.io.setup import setup_bytes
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


def _check_model_suffix(output: Path, edited: Path, option: str) -> None:
    """The optimized model is written in its input's format: refuse an output
    name that says another (``-o out.csv`` would hold XML)."""
    from muscleopt.io.formats import format_of_file

    allowed = set(format_of_file(edited).suffixes)
    if output.suffix.lower() not in allowed:
        raise UserError(f"{output}: {option} is the optimized model, written in the format of "
                        f"{edited.name}; give a name ending in {' or '.join(sorted(allowed))}")


@main.command(name="scale")
@_global_options
@click.argument("reference", type=click.Path(path_type=Path))
@click.argument("target", type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path), default=None,
              help="Optimized model (default: <target stem>_opt_N<N> next to the target; "
                   "_opt_S<P> for Sobol designs of P poses, _opt_N<N>_S<P> for both).")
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
@cache_options
@click.pass_obj
def scale_command(obj, reference, target, output, report, n_eval, min_increment, sampling,
                  max_poses, fiber_range, muscle_patterns, coordinate_patterns, activation,
                  muscles_file, reference_muscles_file, write_setup, output_format, force,
                  force_scaling, height, mass, reference_height, reference_mass,
                  specific_tension, cache_dir, no_cache):
    """Estimate optimal fiber length and tendon slack length of TARGET's muscles
    by mapping REFERENCE's normalized muscle operating ranges onto it.

    \b
    Example:
      muscleopt scale sample_models/leg_reference.osim sample_models/leg_target.osim \\
          --n-eval 10 --report report.csv
    """
    settings = scale_settings(
        n_eval=n_eval, sampling=sampling, max_poses=max_poses,
        activation=activation, fiber_range=_parse_range(fiber_range),
        min_increment_degrees=min_increment,
        muscles=pattern_list(muscle_patterns), coordinates=pattern_list(coordinate_patterns))
    forces = force_settings(force_scaling, height=height, mass=mass,
                            reference_height=reference_height, reference_mass=reference_mass,
                            specific_tension=specific_tension)
    run_scale(obj, reference, target, settings, output=output, report=report,
              force=force, output_format=output_format, muscles_file=muscles_file,
              reference_muscles_file=reference_muscles_file, write_setup=write_setup,
              forces=forces, cache_dir=cache_folder(cache_dir, no_cache))


@main.command()
@_global_options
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
    from muscleopt.io.setup import read_setup

    setup_file = read_setup(setup)
    run_scale(obj, setup_file.reference_model, setup_file.model, setup_file.settings,
              output=setup_file.output_model_file, report=report, force=force,
              output_format=output_format, setup=setup, output_option="<output_model_file>")


from muscleopt.assess_cli import assess as assess_command  # noqa: E402 (its own module)
main.add_command(assess_command)
from muscleopt.forces_cli import forces as forces_command  # noqa: E402 (its own module)
main.add_command(forces_command)


from muscleopt.batch_cli import batch, cache  # noqa: E402  (registered on the group)

main.add_command(batch)
main.add_command(cache)


def entry(argv=None) -> int:
    """Run the CLI and map errors to exit codes."""
    debug = "--debug" in (argv if argv is not None else sys.argv[1:])
    try:
        code = main.main(args=argv, prog_name="muscleopt", standalone_mode=False)
    except click.exceptions.Abort as error:
        # click turns Ctrl-C into Abort: still an interruption, exit 130 as shells expect.
        if isinstance(error.__context__, KeyboardInterrupt):
            click.echo("muscleopt: interrupted", err=True)
            return EXIT_INTERRUPTED
        click.echo("muscleopt: aborted", err=True)
        return EXIT_USER_ERROR
    except click.exceptions.UsageError as error:
        command = error.ctx.command_path if error.ctx is not None else "muscleopt"
        click.echo(f"muscleopt: error: {error.format_message()} (see {command} --help)", err=True)
        return EXIT_USER_ERROR
    except click.exceptions.ClickException as error:
        click.echo(f"muscleopt: error: {error.format_message()}", err=True)
        return EXIT_USER_ERROR
    except UserError as error:
        click.echo(f"muscleopt: error: {error}", err=True)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        click.echo("muscleopt: interrupted", err=True)
        return EXIT_INTERRUPTED
    except Exception as error:  # an internal error: short message, traceback on --debug
        if debug:
            raise
        click.echo(f"muscleopt: internal error: {type(error).__name__}: {error} "
                   "(run with --debug for the traceback)", err=True)
        return EXIT_INTERNAL_ERROR
    # A command may return its exit status (batch: 1 when a target failed).
    return code if isinstance(code, int) and not isinstance(code, bool) else 0


def console() -> None:
    sys.exit(entry())
