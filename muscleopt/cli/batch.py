"""The `muscleopt batch` command: a cohort of targets scaled from one reference."""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import replace
from pathlib import Path

import click

from muscleopt.cli.options import (EXIT_GATE, EXIT_INTERRUPTED, FORCE_OPTIONS, cache_folder,
                                   cache_options, global_options, mapping_gate_options,
                                   mirror_pattern_of, parse_range,
                                   reference_muscles_file_option, reference_subject_options,
                                   sampling_options, scale_settings, transfer_options)
from muscleopt.cli.progress import Progress

EXIT_GATE_OR_FAILED = EXIT_GATE  # a failed target, like a breached gate, is a result


def _check_number(name, value):
    from muscleopt.errors import UserError

    if value is not None and not (math.isfinite(value) and value >= 0):
        raise UserError(f"{name} must be a non-negative finite number, got {value}")


def _with_force_scaling(jobs, manifest, method, reference_height, reference_mass,
                        specific_tension):
    """Each job with its subject's ForceSettings (height and mass from the
    manifest); a subject without the values its method needs is a usage error."""
    from muscleopt.errors import UserError
    from muscleopt.mapping.force import ForceSettings, MissingSettingError, used_by
    from muscleopt.mapping.settings import SettingError

    given = {"reference_height": reference_height, "reference_mass": reference_mass}
    unused = [FORCE_OPTIONS[k] for k, v in given.items() if v is not None and k not in used_by(method)]
    if unused:
        raise UserError(f"{', '.join(unused)} {'has' if len(unused) == 1 else 'have'} no effect "
                        f"with --force-scaling {method}")
    try:  # once for the cohort, as scale checks it (with every method)
        ForceSettings("none", specific_tension=specific_tension)
    except SettingError as error:
        raise UserError(error.say(FORCE_OPTIONS[error.field])) from None
    if method == "none":
        return jobs
    out = []
    for job in jobs:
        values = dict(given, height=job.height, mass=job.mass, specific_tension=specific_tension)
        try:
            forces = ForceSettings(method, **{k: v for k, v in values.items() if v is not None})
        except MissingSettingError as error:
            if error.field in ("height", "mass"):
                where = f"{manifest}: " if manifest is not None else ""
                raise UserError(f"{where}target {job.id}: --force-scaling {method} needs its "
                                f"{error.field} (a manifest column)") from None
            raise UserError(error.say(FORCE_OPTIONS[error.field],
                                      method_name="--force-scaling")) from None
        except SettingError as error:
            raise UserError(f"target {job.id}: {error.say(error.field)}") from None
        out.append(replace(job, forces=forces))
    return out


@click.command()
@global_options
@click.argument("reference", type=click.Path(path_type=Path))
@click.argument("targets", nargs=-1, type=click.Path(path_type=Path))
@click.option("--manifest", type=click.Path(path_type=Path), default=None,
              help="CSV with a 'target' column; optional id, output, muscles_file, height, mass "
                   "(paths relative to the manifest).")
@click.option("--out-dir", type=click.Path(path_type=Path), required=True,
              help="Folder for <id>_opt.<ext>, <id>_report.csv and summary.csv.")
@sampling_options
@reference_muscles_file_option
@click.option("--force-scaling", type=click.Choice(["none", "volume", "mass"]), default="none",
              show_default=True, help="Also give each subject its maximum isometric forces, from "
              "the manifest's height and mass columns (see `muscleopt scale --help`).")
@reference_subject_options
@transfer_options
@click.option("--workers", type=int, default=None,
              help="Local worker processes (default: the machine's cores); not with --dask.")
@click.option("--dask", "dask_address", default=None,
              help="Address of a dask.distributed scheduler (e.g. tcp://host:8786) to run the "
                   "targets on instead of local processes.")
@cache_options
@click.option("--junit", type=click.Path(path_type=Path), default=None,
              help="Also write a JUnit XML file: one testcase per target.")
@click.option("--max-rmse-mm", type=float, default=None,
              help="Gate: a target with a muscle fitted worse than this (mm) is 'gate'.")
@click.option("--max-change-percent", type=float, default=None,
              help="Gate: a target whose l_o or l_s changes by more than P % is 'gate'.")
@click.option("--fail-on-skip", is_flag=True, help="Gate: any skipped muscle.")
@click.option("--fail-on-fallback", is_flag=True,
              help="Gate: any muscle fitted through a fallback (nnls, tendon_fraction).")
@click.option("--assess", "assess_targets", is_flag=True,
              help="Also assess each optimized model against the reference on the same poses "
                   "(see `muscleopt assess`): worst_fiber_rmse and worst_mean_error_percent in "
                   "the summary. Implied by --max-rmse and --max-mean-error-percent.")
@mapping_gate_options
@click.option("--format", "output_format", type=click.Choice(["text", "json"]), default="text",
              help="The cohort's summary on stdout as a table or JSON.")
@click.option("--force", is_flag=True, help="Overwrite existing output files.")
@click.pass_obj
def batch(obj, reference, targets, manifest, out_dir, n_eval, min_increment, sampling, max_poses,
          fiber_range, muscle_patterns, coordinate_patterns, activation, reference_muscles_file,
          force_scaling, reference_height, reference_mass, specific_tension, muscle_map,
          symmetric, mirror_pattern, workers,
          dask_address, cache_dir, no_cache, junit, max_rmse_mm, max_change_percent,
          fail_on_skip, fail_on_fallback, assess_targets, max_rmse, max_mean_error_percent,
          output_format, force):
    """Scale every TARGET (paths or globs, or the rows of --manifest) from one
    REFERENCE: the reference is sampled once (and cached), the targets run in
    parallel, each writes what `muscleopt scale` would, and the cohort gets
    summary.csv (and --junit for CI).

    Exit status: 0 every target ok, 1 any target failed or breached a gate,
    2 a usage error (bad reference, manifest or option).

    \b
    Examples:
      muscleopt batch reference.osim subjects/*.osim --out-dir optimized
      muscleopt batch reference.osim --manifest cohort.csv --out-dir optimized \\
          --junit junit.xml --max-rmse-mm 1 --fail-on-skip
      muscleopt batch reference.osim --manifest cohort.csv --out-dir optimized \\
          --dask tcp://scheduler:8786
    """
    from muscleopt.cohort import batch as cohort
    from muscleopt.cohort.cache import cached_plan
    from muscleopt.errors import UserError
    from muscleopt.io.files import check_outputs, write_all_atomically
    from muscleopt.mapping.settings import pattern_list

    started = time.perf_counter()
    settings = scale_settings(
        n_eval=n_eval, sampling=sampling,
        max_poses=max_poses,
        activation=activation, fiber_range=parse_range(fiber_range),
        min_increment_degrees=min_increment,
        muscles=pattern_list(muscle_patterns), coordinates=pattern_list(coordinate_patterns))
    _check_number("--max-rmse-mm", max_rmse_mm)
    _check_number("--max-change-percent", max_change_percent)
    if workers is not None and workers < 1:
        raise UserError(f"--workers must be at least 1, got {workers}")
    if workers is not None and dask_address is not None:
        # The scheduler's cluster has its own workers: --workers would silently change nothing.
        raise UserError("--workers has no effect with --dask (the targets run on the "
                        "scheduler's workers); give one or the other")
    gates = cohort.Gates(max_rmse_mm, max_change_percent, fail_on_skip, fail_on_fallback,
                         max_rmse, max_mean_error_percent)
    assess_targets = assess_targets or max_rmse is not None or max_mean_error_percent is not None
    if manifest is not None and targets:
        raise UserError("give either TARGET files or --manifest, not both")
    if manifest is None and not targets:
        raise UserError("no targets: give TARGET files or --manifest")
    warn = lambda message: click.echo(f"warning: {message}", err=True)
    if manifest is not None:
        jobs = cohort.jobs_from_manifest(manifest, str(out_dir), warn)
    else:
        jobs = cohort.jobs_from_targets([str(t) for t in targets], str(out_dir))
    jobs = _with_force_scaling(jobs, manifest, force_scaling, reference_height, reference_mass,
                               specific_tension)
    if assess_targets:
        jobs = [replace(job, assess=True) for job in jobs]
    mirror = mirror_pattern_of(symmetric, mirror_pattern)
    pairs = None
    if muscle_map is not None:  # read once: a bad file is a usage error before any work
        from muscleopt.mapping.names import read_muscle_map
        pairs = read_muscle_map(muscle_map)
    if pairs is not None or mirror is not None:
        jobs = [replace(job, muscle_map=pairs, symmetric=mirror) for job in jobs]

    client = None
    if dask_address is not None:
        try:
            from distributed import Client
        except ImportError:
            raise UserError("--dask needs dask.distributed: pip install 'muscleopt[dask]'") from None

    # Refuse before any work what cannot be written.
    if os.path.lexists(out_dir) and not out_dir.is_dir():
        raise UserError(f"{out_dir}: --out-dir is a symlink to nothing" if not out_dir.exists()
                        else f"{out_dir}: exists and is not a folder")
    summary = out_dir / "summary.csv"
    outputs = [summary] + ([junit] if junit is not None else [])
    outputs += [Path(p) for job in jobs for p in (job.output, job.report)]
    seen = {}  # ignoring case: one file on macOS and Windows
    for path in outputs:
        other = seen.setdefault(str(path.resolve()).casefold(), path)
        if other is not path:
            raise UserError(f"{path}: two targets would write this file"
                            if other.resolve() == path.resolve() else
                            f"{path} and {other} differ only in case (one file on macOS and "
                            "Windows): two outputs would write it")
    inputs = [reference, reference_muscles_file, manifest, muscle_map] + [
        Path(p) for job in jobs for p in (job.target, job.muscles_file) if p is not None]
    # --out-dir is made after the reference's work: check its files only when it exists.
    check_outputs([("--out-dir", path) for path in outputs
                   if path.parent != out_dir or out_dir.is_dir()], inputs, force)

    if dask_address is not None:  # before the reference's work: a wrong address fails fast
        try:
            client = Client(dask_address, timeout="20s")
        except (OSError, TimeoutError, ValueError) as error:
            raise UserError(f"--dask {dask_address}: cannot connect to the scheduler "
                            f"({error})") from None
    plan_progress = Progress(not obj.quiet, "sampling the reference")
    interrupted = False
    try:
        plan = cached_plan(reference, settings, muscles_file=reference_muscles_file,
                           cache_dir=cache_folder(cache_dir, no_cache), progress=plan_progress,
                           warn=warn, note=obj.info if obj.verbose else None)
    except KeyboardInterrupt:  # no target has run: the summary says so
        interrupted, plan = True, None
    except BaseException:
        if client is not None:
            client.close()
        raise
    finally:
        plan_progress.close()
    if plan is not None and mirror is not None:
        try:  # the reference's muscles decide the pairs: one refusal, not one per target
            mirror.pairs(plan.muscles)
        except BaseException:
            if client is not None:
                client.close()
            raise
    out_dir.mkdir(parents=True, exist_ok=True)

    outcomes: dict[str, cohort.Outcome] = {}
    progress = Progress(not obj.quiet, "batch")
    results = iter(()) if plan is None else cohort.run_cohort(plan, jobs, workers=workers,
                                                                client=client)
    if interrupted:
        click.echo("muscleopt: interrupted while sampling the reference; no target was run",
                   err=True)
    stopped = False
    try:
        for result in results:
            outcome = cohort.outcome_of(result, gates)
            if result.status == cohort.OK:
                try:  # without --force, a name another run took meanwhile is not replaced
                    write_all_atomically([(result.job.output, result.model),
                                          (result.job.report, result.report)], force=force)
                    outcome = replace(outcome, written=True)
                except UserError as error:
                    outcome = cohort.Outcome(result.job, cohort.FAILED, str(error),
                                             result.seconds)
            outcomes[result.job.id] = outcome
            if outcome.status == cohort.FAILED and obj.verbose:
                obj.info(f"{result.job.id}: failed: {outcome.message}")
            progress(len(outcomes), len(jobs))
    except KeyboardInterrupt:
        interrupted = stopped = True
    finally:
        progress.close()
        if stopped:
            click.echo("muscleopt: interrupted; stopping the workers", err=True)
        try:
            if plan is not None:
                results.close()  # cancels what has not started, waits for the running ones
        except KeyboardInterrupt:
            pass
        if client is not None:
            client.close()

    ordered = [outcomes.get(job.id) or cohort.Outcome(job, cohort.NOT_RUN, "interrupted")
               for job in jobs]
    seconds = time.perf_counter() - started
    files = [(summary, cohort.summary_csv(ordered))]
    if junit is not None:
        files.append((junit, cohort.junit_bytes(ordered, seconds)))
    write_all_atomically(files, force=force)

    counts = {status: sum(1 for o in ordered if o.status == status)
              for status in (cohort.OK, cohort.GATE, cohort.FAILED, cohort.NOT_RUN)}
    if output_format == "json":
        rows = [{k: _json_value(v) for k, v in cohort.summary_row(o).items()} for o in ordered]
        click.echo(json.dumps({"reference": str(reference), "seconds": seconds,
                               "counts": counts, "targets": rows}, indent=2, allow_nan=False))
    elif not obj.quiet:
        width = max(len(job.id) for job in jobs)
        for outcome in ordered:
            click.echo(f"{outcome.job.id:<{width}}  {outcome.status:<7}  {outcome.message}".rstrip())
    obj.info(f"{len(jobs)} targets in {seconds:.1f} s: {counts['ok']} ok, {counts['gate']} over a "
             f"gate, {counts['failed']} failed, {counts['not_run']} not run; wrote {summary}"
             + (f" and {junit}" if junit is not None else ""))
    if interrupted:
        return EXIT_INTERRUPTED
    return EXIT_GATE_OR_FAILED if counts["gate"] or counts["failed"] else 0


def _json_value(value):
    """NaN and empty cells as null (strict JSON)."""
    if value == "" or (isinstance(value, float) and not math.isfinite(value)):
        return None
    return value
