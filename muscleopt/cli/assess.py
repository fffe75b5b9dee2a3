"""``muscleopt assess``: the command over muscleopt.assess (a thin layer:
options to settings, results to stdout and files)."""
from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import click

from muscleopt.cli.options import (EXIT_GATE, check_model_suffix, design_options,
                                   global_options, mapping_gate_options, muscles_file_option,
                                   reference_muscles_file_option)
from muscleopt.cli.progress import Progress
from muscleopt.errors import UserError

# The option each ScaleSettings field is given with here.
OPTIONS = {"n_eval": "--n-error", "activation": "--activation", "muscles": "--muscles",
           "coordinates": "--coordinates", "sampling": "--sampling", "max_poses": "--max-poses"}


def _patterns(values) -> tuple[str, ...] | None:
    names = tuple(n.strip() for value in values or () for n in value.split(",") if n.strip())
    return names or None


def _settings(**values):
    from muscleopt.mapping.settings import ScaleSettings, SettingError

    try:
        return ScaleSettings(**values)
    except SettingError as error:
        raise UserError(error.say(OPTIONS.get(error.field, error.field))) from None


def summary_text(frame) -> str:
    """The per-muscle metrics as a table, one block per model."""
    lines = []
    for model, rows in frame.groupby("model", sort=False):
        lines.append(f"{model}")
        lines.append(f"  {'muscle':<16} {'poses':>11} {'RMSE':>8} {'mean %':>7} {'SD %':>6} "
                     f"{'max %':>7} {'r':>7} {'dl_o %':>7} {'dl_s %':>7}")
        for row in rows.itertuples():
            if row.status != "assessed":
                lines.append(f"  {row.muscle:<16} skipped: {row.reason}")
                continue
            lines.append(f"  {row.muscle:<16} {row.poses_used:>5}/{row.poses_sampled:<5} "
                         f"{row.rmse:>8.5f} {row.mean_error_percent:>7.3f} "
                         f"{row.sd_error_percent:>6.3f} {row.max_error_percent:>7.3f} "
                         f"{row.pearson_r:>7.4f} {row.optimal_fiber_length_change_percent:>+7.2f} "
                         f"{row.tendon_slack_length_change_percent:>+7.2f}")
    return "\n".join(lines)


def range_text(summary) -> str:
    lines = []
    for model, rows in summary.groupby("model", sort=False):
        lines.append(f"{model}: ranges across {rows.muscles.iloc[0]} muscles")
        for row in rows.itertuples():
            lines.append(f"  {row.metric:<38} min {row.minimum:>11.5g} ({row.minimum_muscle})  "
                         f"max {row.maximum:>11.5g} ({row.maximum_muscle})")
    return "\n".join(lines)


def convergence_text(result) -> str:
    at = result.n_eval_converged
    lines = [f"convergence over n_eval {result.n_evals[0]}..{result.n_evals[-1]} "
             f"(tolerance {result.tolerance:g} %, N_error {result.n_error}): "
             + (f"every change below the tolerance from n_eval = {at}" if at is not None
                else "not every muscle settles within the range"),
             f"  {'muscle':<16} {'settled':<18} last change %: {'l_o':>7} {'l_s':>7} {'RMSE':>7}"]
    for i, name in enumerate(result.muscles):
        n = result.converged_at[name]
        last = [result.changes[q][i, -1] for q in ("optimal_fiber_length", "tendon_slack_length",
                                                   "rmse")]
        settled = f"from n_eval = {n}" if n is not None else "no"
        lines.append(f"  {name:<16} {settled:<18} {'':>14} {last[0]:>7.3f} {last[1]:>7.3f} "
                     f"{last[2]:>7.3f}")
    return "\n".join(lines)


def report_bytes(assessment, path: Path, convergence=None) -> bytes:
    frame = assessment.report()
    if path.suffix.lower() == ".json":
        document = {"reference": assessment.reference.file, "n_error": assessment.n_error,
                    "activation": assessment.settings.activation,
                    "muscles": json.loads(frame.to_json(orient="records")),
                    "summary": json.loads(assessment.summary().to_json(orient="records"))}
        if convergence is not None:
            document["convergence"] = {
                "n_evals": list(convergence.n_evals), "tolerance_percent": convergence.tolerance,
                "n_eval_converged": convergence.n_eval_converged,
                "rows": json.loads(convergence.report().to_json(orient="records"))}
        return (json.dumps(document, indent=2) + "\n").encode()
    if path.suffix.lower() != ".csv":
        raise UserError(f"{path}: --report must end in .csv or .json")
    return frame.to_csv(index=False).encode()


@click.command(name="assess", short_help="How closely models track the reference's normalized "
                                         "fiber lengths (the paper's metrics, plots).")
@global_options
@click.argument("reference", type=click.Path(path_type=Path))
@click.argument("models", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--n-error", type=int, default=10, show_default=True,
              help="Points per spanned coordinate of the assessment grid (full factorial).")
@design_options
@click.option("--activation", type=float, default=1.0, show_default=True,
              help="Activation of every equilibrium.")
@click.option("--muscles", "muscle_patterns", multiple=True,
              help="Muscles to assess (names or glob patterns, comma separated); default all.")
@click.option("--coordinates", "coordinate_patterns", multiple=True,
              help="Coordinates that may be sampled (names or glob patterns); default all.")
@muscles_file_option("Muscles of a URDF MODEL in a separate file: once for every MODEL, or "
                     "once per MODEL in their order.", multiple=True)
@reference_muscles_file_option
@click.option("--baseline", type=click.Choice(["scaletool"]), default=None,
              help="Also assess OpenSim's Scale-tool rule applied to the first MODEL's geometry.")
@click.option("--write-baseline", type=click.Path(path_type=Path), default=None,
              help="Write the first MODEL with the Scale tool's l_o and l_s.")
@click.option("--convergence", "convergence_range", default=None, metavar="FIRST:LAST[:STEP]",
              help="Scale the one MODEL (the target) at each n_eval in FIRST..LAST (every "
                   "STEP-th) and report how its results settle.")
@click.option("--tolerance", type=float, default=0.1, show_default=True,
              help="Convergence: largest change [%] that counts as settled.")
@click.option("--plots", "plots_folder", type=click.Path(path_type=Path), default=None,
              help="Write the figures (PNG) into this folder.")
@click.option("--report", type=click.Path(path_type=Path), default=None,
              help="Per-muscle metrics, .csv or .json (one row per muscle and model).")
@click.option("--format", "output_format", type=click.Choice(["text", "json"]), default="text",
              help="Metrics on stdout as a table or JSON.")
@mapping_gate_options
@click.option("--mirror", "mirror_pattern", default=None, metavar="RIGHT,LEFT",
              help="How mirrored muscles are named for the left/right asymmetry columns, one * "
                   "for the shared part (default *_r,*_l).")
@click.option("--muscle-map", type=click.Path(path_type=Path), default=None,
              help="CSV with columns reference,target pairing the reference's muscles with "
                   "the MODELs' where the names differ (as scale's; not with --baseline).")
@click.option("--force", is_flag=True, help="Overwrite existing output files.")
@click.pass_obj
def assess(obj, reference, models, n_error, sampling, max_poses, activation, muscle_patterns,
           coordinate_patterns, muscles_file, reference_muscles_file, baseline, write_baseline,
           convergence_range, tolerance, plots_folder, report, output_format, max_rmse,
           max_mean_error_percent, mirror_pattern, muscle_map, force):
    """How closely each MODEL (a version of the target: scaled, optimized)
    tracks REFERENCE's normalized fiber length over the joint ranges, with
    the metrics of Modenese et al. (2016): RMSE, mean/SD/max/min error [%],
    Pearson's r, and the change of l_o and l_s.

    Exit status: 0 done, 1 a muscle breached --max-rmse or
    --max-mean-error-percent (after every output was written), 2 a usage
    error (bad model or option).

    \b
    Examples:
      muscleopt assess ref.osim target_opt.osim --baseline scaletool --plots figures/
      muscleopt assess ref.osim target.osim --convergence 5:15 --report convergence.json
      muscleopt assess ref.osim a.osim b.osim --max-rmse 0.05 --report metrics.csv
    """
    from muscleopt.assess import assess_models, convergence, gate_failures
    from muscleopt.assess.metrics import model_names
    from muscleopt.assess.baseline import scaletool_model_bytes
    from muscleopt.assess.convergence import parse_range
    from muscleopt.io.files import check_outputs, write_all_atomically
    from muscleopt.io.models import read_model

    started = time.perf_counter()
    quiet = getattr(obj, "quiet", False)

    def info(message: str) -> None:
        if not quiet:
            click.echo(message, err=True)

    from muscleopt.mapping.names import MirrorPattern
    mirror = MirrorPattern.parse(mirror_pattern) if mirror_pattern else None
    settings = _settings(n_eval=n_error, sampling=sampling, max_poses=max_poses,
                         activation=activation, muscles=_patterns(muscle_patterns),
                         coordinates=_patterns(coordinate_patterns))
    # One muscles file for every MODEL, or one per MODEL.
    if len(muscles_file) not in (0, 1, len(models)):
        raise UserError(f"--muscles-file given {len(muscles_file)} times for {len(models)} "
                        "MODELs: give it once (for every MODEL) or once per MODEL")
    muscles_files = (list(muscles_file) if len(muscles_file) == len(models)
                     else [muscles_file[0] if muscles_file else None] * len(models))
    n_evals = parse_range(convergence_range) if convergence_range is not None else None
    if n_evals is not None and len(models) != 1:
        raise UserError("--convergence takes exactly one MODEL (the target to scale)")
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise UserError(f"--tolerance must be a positive percentage, got {tolerance}")
    if report is not None and report.suffix.lower() not in (".csv", ".json"):
        raise UserError(f"{report}: --report must end in .csv or .json")
    # As every command: never over an input or another output, nor an existing file without --force.
    inputs = [reference, reference_muscles_file, *models, *muscles_files, muscle_map]
    check_outputs([("--report", report), ("--write-baseline", write_baseline)], inputs, force)
    if write_baseline is not None:  # written in the format of the first MODEL's edited file
        check_model_suffix(write_baseline, muscles_files[0] or models[0], "--write-baseline")
    if plots_folder is not None:
        if os.path.lexists(plots_folder) and not plots_folder.is_dir():
            raise UserError(f"{plots_folder}: --plots must be a folder, and this is "
                            f"{'a symlink to nothing' if not plots_folder.exists() else 'a file'}")
        if not (plots_folder.parent if str(plots_folder.parent) else Path(".")).is_dir():
            raise UserError(f"{plots_folder}: the folder {plots_folder.parent} does not exist")

    pairs = None
    if muscle_map is not None:
        if baseline is not None or write_baseline is not None:
            raise UserError("--muscle-map: the Scale-tool baseline pairs muscles by name; give "
                            "one or the other")
        from muscleopt.mapping.names import read_muscle_map
        pairs = read_muscle_map(muscle_map)
    reference_model = read_model(reference, reference_muscles_file)
    loaded = [read_model(m, f) for m, f in zip(models, muscles_files)]
    profile = None
    if n_evals is not None:
        progress = Progress(not quiet, "convergence")
        try:
            profile = convergence(reference_model, loaded[0], n_evals, settings, n_error=n_error,
                                  tolerance=tolerance, progress=progress, muscle_map=pairs)
        finally:
            progress.close()
    # A model read with a muscles file is named by it (two may share one URDF).
    progress = Progress(not quiet, "assessing")
    try:
        assessment = assess_models(reference_model, loaded, settings, n_error=n_error,
                                   baseline=baseline, mirror=mirror, progress=progress,
                                   muscle_map=pairs,
                                   names=model_names([f or m for m, f in zip(models,
                                                                             muscles_files)]))
    finally:
        progress.close()
    frame = assessment.report()

    outputs = []
    if report is not None:
        outputs.append((report, report_bytes(assessment, report, profile)))
    if write_baseline is not None:
        outputs.append((write_baseline, scaletool_model_bytes(reference_model, loaded[0])))
    files = len(outputs)  # before the figures
    created = plots_folder is not None and not os.path.lexists(plots_folder)
    try:
        if plots_folder is not None:
            from muscleopt.assess.plots import figures, png_bytes

            plots_folder.mkdir(exist_ok=True)
            listed = figures(assessment, profile)
            check_outputs([("--plots", plots_folder / name) for name, _ in listed]
                            + [("--report", report), ("--write-baseline", write_baseline)],
                            inputs, force)
            outputs.extend((plots_folder / name, png_bytes(make())) for name, make in listed)
        write_all_atomically(outputs, force=force)
    except BaseException:  # a refused name, Ctrl-C while drawing: no folder left behind
        if created:
            try:
                plots_folder.rmdir()  # only when empty: never what another run put there
            except OSError:
                pass
        raise

    if output_format == "json":
        document = {"muscles": json.loads(frame.to_json(orient="records")),
                    "summary": json.loads(assessment.summary().to_json(orient="records"))}
        if profile is not None:
            document["convergence"] = {
                "n_eval_converged": profile.n_eval_converged, "converged_at": profile.converged_at,
                "rows": json.loads(profile.report().to_json(orient="records"))}
        click.echo(json.dumps(document, indent=2))
    elif not quiet:
        click.echo(summary_text(frame))
        click.echo(range_text(assessment.summary()))
        if profile is not None:
            click.echo(convergence_text(profile))
    written = [str(path) for path, _ in outputs[:files]]
    if plots_folder is not None:
        written.append(f"{len(outputs) - files} figures in {plots_folder}")
    if written:
        info("wrote " + ", ".join(written))
    info(f"assessed {len(assessment.models)} models at N_error = {n_error} "
         f"in {time.perf_counter() - started:.2f} s")

    failures = gate_failures(frame, max_rmse=max_rmse,
                             max_mean_error_percent=max_mean_error_percent)
    if failures:
        for failure in failures:
            info(f"gate: {failure}")
        # Shown even with --quiet: it is why the exit status is not 0.
        click.echo(f"muscleopt: {len(failures)} muscle metrics above the limits "
                   f"(first: {failures[0]})", err=True)
        return EXIT_GATE
    return 0
