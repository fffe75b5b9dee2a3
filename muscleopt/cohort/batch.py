"""A cohort: many targets scaled from one reference plan, in parallel on this
machine (a process pool) or on a dask.distributed cluster.

A ``Job`` says what to do with one target; ``process_target`` does it and
returns a ``TargetResult`` — the bytes ``muscleopt scale`` would write (model
and CSV report) and a few numbers about it, or the error, never an exception.
The runners yield results as they complete; writing files is the caller's
(the client's) job, so workers need to read the targets only. Quality gates
are applied to the numbers afterwards (``gate_breaches``).

Units: metres in the plan; the numbers here are mm (rmse) and percent.
"""
from __future__ import annotations

import math
import os
import re
import signal
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Iterable, Iterator, Sequence

from muscleopt.errors import UserError
from muscleopt.mapping.result import ScaleResult
from muscleopt.mapping.scale import ReferencePlan, map_onto, require_optimized

OK, FAILED, GATE, NOT_RUN = "ok", "failed", "gate", "not_run"
FALLBACKS = ("nnls", "tendon_fraction")


@dataclass(frozen=True)
class Job:
    """One target of a cohort. ``output``/``report``: where the client will
    write the model and the CSV report. ``height`` (m) and ``mass`` (kg) are
    carried for force scaling, ``forces`` the subject's ForceSettings."""

    id: str
    target: str
    output: str
    report: str
    muscles_file: str | None = None
    height: float | None = None
    mass: float | None = None
    forces: object = None  # muscleopt.mapping.force.ForceSettings, or None: forces untouched
    assess: bool = False  # also assess the optimized model against the reference (the plan's poses)
    # As scale's --muscle-map and --symmetric: muscleopt.mapping.names.MuscleMap, MirrorPattern.
    muscle_map: object = None
    symmetric: object = None


@dataclass(frozen=True)
class Metrics:
    optimized: int
    skipped: int
    fallbacks: dict  # method -> number of muscles fitted by it
    worst_rmse_mm: float
    max_change_percent_optimal_fiber_length: float  # largest |change| over optimized muscles
    max_change_percent_tendon_slack_length: float
    # With Job.assess: the worst normalized-fiber-length RMSE and mean error (%) of the
    # optimized model against the reference (muscleopt.assess), over the assessed muscles.
    worst_fiber_rmse: float = math.nan
    worst_mean_error_percent: float = math.nan
    # The muscle behind each worst value ("" when there is none), and the skipped ones:
    # a gate's message names them.
    worst_rmse_muscle: str = ""
    max_change_muscle_optimal_fiber_length: str = ""
    max_change_muscle_tendon_slack_length: str = ""
    worst_fiber_rmse_muscle: str = ""
    worst_mean_error_muscle: str = ""
    skipped_muscles: tuple[str, ...] = ()


@dataclass(frozen=True)
class TargetResult:
    """What became of one job. ``status`` is ``ok`` or ``failed`` here
    (``gate`` is decided by the caller); ``model``/``report`` are the bytes to
    write (None when failed)."""

    job: Job
    status: str
    message: str = ""
    seconds: float = 0.0
    model: bytes | None = field(default=None, repr=False)
    report: bytes | None = field(default=None, repr=False)
    metrics: Metrics | None = None


def _largest(values: dict[str, float]) -> tuple[float, str]:
    """The largest |value| and its muscle; (NaN, "") when none is finite."""
    finite = {name: abs(v) for name, v in values.items() if math.isfinite(v)}
    if not finite:
        return math.nan, ""
    name = max(finite, key=finite.get)
    return finite[name], name


def metrics_of(result: ScaleResult) -> Metrics:
    optimized = result.optimized
    change = lambda after, before: 100.0 * (after - before) / before if before else math.nan
    rmses = {m.muscle: 1000.0 * m.fit.rmse for m in optimized}
    # A fit without a finite rmse cannot show it is within --max-rmse-mm: it is the worst.
    unmeasured = [name for name, value in rmses.items() if not math.isfinite(value)]
    rmse, rmse_muscle = (math.nan, unmeasured[0]) if unmeasured else _largest(rmses)
    fiber, fiber_muscle = _largest({m.muscle: change(m.optimal_fiber_length,
                                                     m.target_optimal_fiber_length_before)
                                    for m in optimized})
    tendon, tendon_muscle = _largest({m.muscle: change(m.tendon_slack_length,
                                                       m.target_tendon_slack_length_before)
                                      for m in optimized})
    return Metrics(
        optimized=len(optimized), skipped=len(result.muscles) - len(optimized),
        fallbacks={method: sum(1 for m in optimized if m.method == method) for method in FALLBACKS},
        worst_rmse_mm=rmse, worst_rmse_muscle=rmse_muscle,
        max_change_percent_optimal_fiber_length=fiber,
        max_change_muscle_optimal_fiber_length=fiber_muscle,
        max_change_percent_tendon_slack_length=tendon,
        max_change_muscle_tendon_slack_length=tendon_muscle,
        skipped_muscles=tuple(m.muscle for m in result.muscles if not m.is_optimized))


def _with_assessment(metrics: Metrics, plan: ReferencePlan, result: ScaleResult,
                     job: Job) -> Metrics:
    """The metrics with the optimized model's assessment on the plan's poses."""
    from dataclasses import replace

    from muscleopt.assess import assess_models
    from muscleopt.assess.metrics import ASSESSED

    frame = assess_models(plan, [result.optimized_model()], names=[job.id]).report()
    assessed = frame[frame.status == ASSESSED]
    rmse, rmse_muscle = _largest(dict(zip(assessed.muscle, assessed.rmse)))
    error, error_muscle = _largest(dict(zip(assessed.muscle, assessed.mean_error_percent)))
    return replace(metrics, worst_fiber_rmse=rmse, worst_fiber_rmse_muscle=rmse_muscle,
                   worst_mean_error_percent=error, worst_mean_error_muscle=error_muscle)


def process_target(plan: ReferencePlan, job: Job) -> TargetResult:
    """Scale one target onto the plan; any error becomes a failed result."""
    from muscleopt.io.models import read_model
    from muscleopt.mapping.report import report_bytes

    started = time.perf_counter()
    try:
        target = read_model(job.target, job.muscles_file)
        if not target.muscles:
            raise UserError(f"{job.target}: the model has no muscles")
        result = map_onto(plan, target, muscle_map=job.muscle_map, symmetric=job.symmetric)
        require_optimized(result)  # as scale: no unchanged copy passed off as a result
        if job.forces is not None:
            from muscleopt.mapping.force import scale_forces
            result = scale_forces(result, job.forces)
        model, report = result.model_bytes(), report_bytes(result, job.report)
        metrics = metrics_of(result)
        if job.assess:
            metrics = _with_assessment(metrics, plan, result, job)
        return TargetResult(job, OK, "", time.perf_counter() - started, model, report, metrics)
    except UserError as error:
        message = str(error)
    except MemoryError:
        message = "out of memory"
    except Exception as error:  # a bug for this target: it fails alone, the cohort goes on
        message = f"internal error: {type(error).__name__}: {error}"
    return TargetResult(job, FAILED, message, time.perf_counter() - started)


@dataclass(frozen=True)
class Gates:
    """Quality gates a processed target must pass to be ``ok``."""

    max_rmse_mm: float | None = None
    max_change_percent: float | None = None  # on l_o and on l_s
    fail_on_skip: bool = False
    fail_on_fallback: bool = False
    max_fiber_rmse: float | None = None  # assessed: normalized fiber length RMSE
    max_mean_error_percent: float | None = None  # assessed: mean |error| of it, %


def gate_breaches(metrics: Metrics, gates: Gates) -> list[str]:
    """The gates the numbers breach, in words (empty: none)."""
    breaches = []
    if gates.max_rmse_mm is not None and not metrics.worst_rmse_mm <= gates.max_rmse_mm:
        breaches.append(f"{metrics.worst_rmse_muscle}: rmse {metrics.worst_rmse_mm:.3g} mm > "
                        f"{gates.max_rmse_mm:g} mm")
    if gates.max_change_percent is not None:
        for label, value, muscle in (
                ("l_o", metrics.max_change_percent_optimal_fiber_length,
                 metrics.max_change_muscle_optimal_fiber_length),
                ("l_s", metrics.max_change_percent_tendon_slack_length,
                 metrics.max_change_muscle_tendon_slack_length)):
            if value > gates.max_change_percent:
                breaches.append(f"{muscle}: |change of {label}| {value:.3g} % > "
                                f"{gates.max_change_percent:g} %")
    if gates.fail_on_skip and metrics.skipped:
        shown = ", ".join(metrics.skipped_muscles[:5]) + (
            ", ..." if len(metrics.skipped_muscles) > 5 else "")
        breaches.append(f"{metrics.skipped} muscles skipped ({shown})")
    if gates.fail_on_fallback:
        for method, count in metrics.fallbacks.items():
            if count:
                breaches.append(f"{count} muscles through the {method} fallback")
    # NaN (nothing could be assessed) breaches an assessment gate: nothing shows it passes.
    if gates.max_fiber_rmse is not None and not metrics.worst_fiber_rmse <= gates.max_fiber_rmse:
        breaches.append(f"{metrics.worst_fiber_rmse_muscle or 'no muscle assessed'}: normalized "
                        f"fiber length rmse {metrics.worst_fiber_rmse:.3g} > "
                        f"{gates.max_fiber_rmse:g}")
    if (gates.max_mean_error_percent is not None
            and not metrics.worst_mean_error_percent <= gates.max_mean_error_percent):
        breaches.append(f"{metrics.worst_mean_error_muscle or 'no muscle assessed'}: mean fiber "
                        f"length error {metrics.worst_mean_error_percent:.3g} % > "
                        f"{gates.max_mean_error_percent:g} %")
    return breaches


# -- a local process pool -------------------------------------------------------------------------

_WORKER_PLAN: ReferencePlan | None = None


def _start_worker(plan: ReferencePlan) -> None:
    """Pool initializer: the plan arrives once per worker, not per target.
    Ctrl-C is the client's to handle: workers ignore it and are shut down."""
    global _WORKER_PLAN
    _WORKER_PLAN = plan
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_in_worker(job: Job) -> TargetResult:
    return process_target(_WORKER_PLAN, job)


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def run_local(plan: ReferencePlan, jobs: Sequence[Job], workers: int | None = None
              ) -> Iterator[TargetResult]:
    """Process the jobs with ``workers`` processes (default: the usable
    cores), yielding each result as it completes. A worker that dies (a crash,
    the kernel's out-of-memory killer) takes down only its target: the jobs
    the broken pool may have been running are rerun one at a time, in a
    fresh process each, to find which it was; the others go back to a new
    pool. Closing the generator (or Ctrl-C) cancels the jobs not yet started
    and waits for the running ones."""
    workers = max(1, min(workers or default_workers(), len(jobs) or 1))
    if compiled_kernels_pay(len(jobs), workers):
        # Loaded before the fork: the workers inherit it.
        load_kernels()
    order = {id(job): index for index, job in enumerate(jobs)}
    pending = list(jobs)
    while pending:
        unfinished: list[Job] = []
        pool = _pool(plan, workers)
        try:
            futures = {pool.submit(_run_in_worker, job): job for job in pending}
            while futures:
                done, _ = wait(futures, return_when=FIRST_COMPLETED)
                for future in sorted(done, key=lambda f: order[id(futures[f])]):
                    job = futures.pop(future)
                    try:
                        yield future.result()
                    except BrokenProcessPool:
                        unfinished.append(job)
                if unfinished:  # every unfinished future of a broken pool fails
                    unfinished.extend(futures.values())
                    break
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        unfinished.sort(key=lambda job: order[id(job)])
        # At most workers + 1 jobs had reached the workers (one queued ahead).
        suspects, pending = unfinished[:workers + 1], unfinished[workers + 1:]
        for job in suspects:
            with _pool(plan, 1) as alone:
                try:
                    yield alone.submit(_run_in_worker, job).result()
                except BrokenProcessPool:
                    yield TargetResult(job, FAILED, "the worker process died (crashed or was "
                                                    "killed) while processing this target")


def compiled_kernels_pay(jobs: int, workers: int) -> bool:
    """Whether the compiled path kernels are worth numba's ~0.5 s start-up per
    process: at 4 targets or more a worker (a Rajagopal target's wraps: 0.4 s
    -> 0.05 s)."""
    return jobs >= 4 * max(1, workers)


def load_kernels() -> bool:
    """muscleopt.paths.wrapping.load_compiled_kernels, for a pool or a dask
    worker (where a failure leaves the numpy code: same results, slower)."""
    from muscleopt.paths.wrapping import load_compiled_kernels

    try:
        return load_compiled_kernels()
    except Exception:  # numba present but unusable here (e.g. its cache cannot be written)
        return False


def _pool(plan: ReferencePlan, workers: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(max_workers=workers, initializer=_start_worker, initargs=(plan,))


# -- a dask.distributed cluster -------------------------------------------------------------------

def run_dask(plan: ReferencePlan, jobs: Sequence[Job], client) -> Iterator[TargetResult]:
    """Send the jobs as tasks to a ``distributed.Client``'s cluster, the plan
    scattered once to every worker; yield results as they complete. A task
    whose worker died (dask retries it, then gives up) fails alone."""
    from distributed import as_completed

    if not jobs:
        return
    if compiled_kernels_pay(len(jobs), len(client.scheduler_info().get("workers", {}))):
        client.run(load_kernels)  # the workers there now (each process once)
    plan_future = client.scatter(plan, broadcast=True, hash=False)
    futures = {}
    for job in jobs:
        future = client.submit(process_target, plan_future, job, pure=False,
                               key=f"muscleopt-target-{job.id}-{os.urandom(4).hex()}")
        futures[future.key] = (future, job)
    try:
        for future in as_completed([f for f, _ in futures.values()]):
            job = futures[future.key][1]
            try:
                yield future.result()
            except Exception as error:  # the task itself never raises: a worker was lost
                yield TargetResult(job, FAILED, f"the dask task failed: {type(error).__name__}: "
                                                f"{error}")
    finally:
        client.cancel([f for f, _ in futures.values()] + [plan_future])


def run_cohort(plan: ReferencePlan, jobs: Sequence[Job], *, workers: int | None = None,
               client=None) -> Iterator[TargetResult]:
    """``run_dask`` when a dask ``client`` is given, else ``run_local``."""
    if client is not None:
        return run_dask(plan, jobs, client)
    return run_local(plan, jobs, workers)


# -- jobs from paths ------------------------------------------------------------------------------

def unique_ids(stems: Iterable[str], reserved: Iterable[str] = ()) -> list[str]:
    """Stems made unique in order, avoiding ``reserved``: a, a, b -> a, a-2, b.
    Case is ignored (A, a -> A, a-2): on macOS and Windows the two ids would
    name the same output files."""
    from muscleopt.io.files import unique_stems
    return unique_stems(stems, reserved)


_GLOB_CHARACTERS = set("*?[")


def _output_paths(out_dir, id_: str, edited) -> tuple[str, str]:
    suffix = os.path.splitext(str(edited))[1]
    return os.path.join(out_dir, f"{id_}_opt{suffix}"), os.path.join(out_dir, f"{id_}_report.csv")


def expand_targets(patterns: Iterable[str]) -> list[str]:
    """Paths, and shell globs for shells that did not expand them (sorted)."""
    import glob

    targets = []
    for pattern in patterns:
        pattern = str(pattern)
        if _GLOB_CHARACTERS & set(pattern) and not os.path.exists(pattern):
            matches = sorted(glob.glob(pattern))
            if not matches:
                raise UserError(f"{pattern}: matches no file")
            targets.extend(matches)
        else:
            targets.append(pattern)
    return targets


def jobs_from_targets(targets: Iterable[str], out_dir) -> list[Job]:
    """One job per target file, its id the file's stem made unique."""
    targets = expand_targets(targets)
    ids = unique_ids(os.path.splitext(os.path.basename(t))[0] for t in targets)
    return [Job(id_, target, *_output_paths(out_dir, id_, target))
            for id_, target in zip(ids, targets)]


MANIFEST_COLUMNS = ("target", "id", "output", "muscles_file", "height", "mass")


def jobs_from_manifest(manifest, out_dir, warn=None) -> list[Job]:
    """Jobs from a manifest CSV: a ``target`` column, optional ``id``,
    ``output``, ``muscles_file``, ``height`` (m), ``mass`` (kg); paths
    relative to the manifest's folder. Unknown columns are ignored
    (``warn`` says so); anything else wrong is a ``UserError`` naming the
    file and line."""
    import csv
    import io

    from muscleopt.io.files import read_regular
    from muscleopt.io.limits import MAX_MANIFEST_BYTES, MAX_MANIFEST_ROWS, check_rows

    manifest = str(manifest)
    folder = os.path.dirname(os.path.abspath(manifest))
    # A regular file of bounded size only: a FIFO or /dev/zero is refused before any read.
    data = read_regular(manifest, MAX_MANIFEST_BYTES, "manifest")
    check_rows(manifest, data.count(b"\n") - 1, MAX_MANIFEST_ROWS, "manifest rows")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise UserError(f"{manifest}: not a CSV table (not UTF-8 text: {error.reason} at byte "
                        f"{error.start})") from None
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as error:
        raise UserError(f"{manifest}: not a CSV table ({error})") from None
    del data, text
    if not rows:
        raise UserError(f"{manifest}: empty (expected a header with a 'target' column)")
    header = [name.strip() for name in rows[0]]
    if "target" not in header:
        raise UserError(f"{manifest}:1: no 'target' column (columns: {', '.join(header)})")
    unknown = [name for name in header if name not in MANIFEST_COLUMNS]
    if unknown and warn is not None:
        warn(f"{manifest}: ignoring unknown columns {', '.join(unknown)}")
    entries = []
    for line, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        if len(row) > len(header):
            raise UserError(f"{manifest}:{line}: {len(row)} fields, the header has {len(header)}")
        values = {name: cell.strip() for name, cell in zip(header, row)}
        for name, cell in values.items():
            if "\0" in cell and name in MANIFEST_COLUMNS:
                raise UserError(f"{manifest}:{line}: {name} holds a NUL byte, which no file name "
                                "or number can")
        if not values.get("target"):
            raise UserError(f"{manifest}:{line}: no target")
        numbers = {}
        for name in ("height", "mass"):
            text = values.get(name, "")
            if text:
                try:
                    numbers[name] = float(text)
                except ValueError:
                    numbers[name] = math.nan
                if not (math.isfinite(numbers[name]) and numbers[name] > 0):
                    raise UserError(f"{manifest}:{line}: {name} must be a positive number, "
                                    f"got {text!r}")
        id_ = values.get("id", "")
        if id_ and (id_ in (".", "..") or "/" in id_ or "\\" in id_ or "\0" in id_):
            raise UserError(f"{manifest}:{line}: id {id_!r} cannot be part of a file name")
        entries.append((line, values, numbers, id_))
    if not entries:
        raise UserError(f"{manifest}: no targets")
    explicit: dict[str, tuple[int, str]] = {}  # casefolded id -> (line, id): ids name files
    for line, _, _, id_ in entries:
        if id_ and id_.casefold() in explicit:
            first_line, first = explicit[id_.casefold()]
            case = "" if first == id_ else (f" as {first!r} (ids that differ only in case name "
                                            "the same files on macOS and Windows)")
            raise UserError(f"{manifest}:{line}: id {id_!r} is already used on line "
                            f"{first_line}{case}")
        if id_:
            explicit[id_.casefold()] = (line, id_)
    resolve = lambda path: path if os.path.isabs(path) else os.path.join(folder, path)
    # Stems fill in missing ids, made unique also against the explicit ones.
    stems = iter(unique_ids((os.path.splitext(os.path.basename(values["target"]))[0]
                             for _, values, _, id_ in entries if not id_),
                            reserved=[id_ for _, id_ in explicit.values()]))
    ids = [id_ or next(stems) for _, _, _, id_ in entries]
    jobs = []
    for (line, values, numbers, _), id_ in zip(entries, ids):
        target = resolve(values["target"])
        muscles_file = resolve(values["muscles_file"]) if values.get("muscles_file") else None
        output, report = _output_paths(out_dir, id_, muscles_file or target)
        if values.get("output"):
            output = resolve(values["output"])
            _check_output_format(manifest, line, values["output"], muscles_file or target)
        jobs.append(Job(id_, target, output, report, muscles_file,
                        numbers.get("height"), numbers.get("mass")))
    _check_shared_outputs(manifest, [line for line, _, _, _ in entries], jobs)
    return jobs


def _check_shared_outputs(manifest: str, lines: Sequence[int], jobs: Sequence[Job]) -> None:
    """Refuse two rows that would write one file, naming both rows: the same
    path, or paths that differ only in case (one file on macOS and Windows,
    where the second target would silently replace the first's)."""
    seen: dict[str, tuple[int, str, str]] = {}  # casefolded path -> (line, kind, path)
    for line, job in zip(lines, jobs):
        for kind, path in (("output", job.output), ("report", job.report)):
            key = os.path.normpath(os.path.abspath(path)).casefold()
            if key not in seen:
                seen[key] = (line, kind, path)
                continue
            first_line, first_kind, first = seen[key]
            if first == path:
                raise UserError(f"{manifest}:{line}: {kind} {path} is also the {first_kind} of "
                                f"line {first_line}")
            raise UserError(f"{manifest}:{line}: {kind} {path} and the {first_kind} {first} of "
                            f"line {first_line} differ only in case (one file on macOS and "
                            "Windows)")


def _check_output_format(manifest: str, line: int, output: str, edited: str) -> None:
    """The optimized model is written in its input's format: refuse an
    ``output`` whose name says another (as ``scale -o`` does). A target of an
    unknown format is left to fail alone when it is read."""
    from muscleopt.io.formats import format_of_file

    try:
        allowed = format_of_file(edited).suffixes
    except UserError:
        return
    if os.path.splitext(output)[1].lower() not in allowed:
        raise UserError(f"{manifest}:{line}: output {output} is the optimized model, written in "
                        f"the format of {os.path.basename(edited)}; give a name ending in "
                        f"{' or '.join(sorted(allowed))}")


# -- the cohort's summary and JUnit file ----------------------------------------------------------

SUMMARY_COLUMNS = (
    "id", "target", "output", "report", "status", "muscles_optimized", "muscles_skipped",
    *(f"fallback_{method}" for method in FALLBACKS), "worst_rmse_mm", "worst_rmse_muscle",
    "max_abs_change_percent_optimal_fiber_length", "max_abs_change_percent_tendon_slack_length",
    "worst_fiber_rmse", "worst_fiber_rmse_muscle", "worst_mean_error_percent",
    "worst_mean_error_muscle", "seconds", "message")


@dataclass(frozen=True)
class Outcome:
    """A target's final state: ``status`` ok, failed, gate or not_run;
    ``written`` when its model and report are on disk."""

    job: Job
    status: str
    message: str = ""
    seconds: float = math.nan
    metrics: Metrics | None = None
    written: bool = False


def outcome_of(result: TargetResult, gates: Gates) -> Outcome:
    if result.status != OK:
        return Outcome(result.job, FAILED, result.message, result.seconds)
    breaches = gate_breaches(result.metrics, gates)
    return Outcome(result.job, GATE if breaches else OK, "; ".join(breaches), result.seconds,
                   result.metrics)


def summary_row(outcome: Outcome) -> dict:
    job, metrics = outcome.job, outcome.metrics
    row = dict.fromkeys(SUMMARY_COLUMNS, "")
    row.update(id=job.id, target=job.target, status=outcome.status, message=outcome.message,
               seconds=outcome.seconds)
    if outcome.written:
        row.update(output=job.output, report=job.report)
    if metrics is not None:
        row.update(muscles_optimized=metrics.optimized, muscles_skipped=metrics.skipped,
                   worst_rmse_mm=metrics.worst_rmse_mm,
                   worst_rmse_muscle=metrics.worst_rmse_muscle,
                   worst_fiber_rmse_muscle=metrics.worst_fiber_rmse_muscle,
                   worst_mean_error_muscle=metrics.worst_mean_error_muscle,
                   max_abs_change_percent_optimal_fiber_length=(
                       metrics.max_change_percent_optimal_fiber_length),
                   max_abs_change_percent_tendon_slack_length=(
                       metrics.max_change_percent_tendon_slack_length),
                   worst_fiber_rmse=metrics.worst_fiber_rmse,
                   worst_mean_error_percent=metrics.worst_mean_error_percent,
                   **{f"fallback_{method}": metrics.fallbacks[method] for method in FALLBACKS})
    return row


def summary_csv(outcomes: Sequence[Outcome]) -> bytes:
    import pandas as pd

    frame = pd.DataFrame([summary_row(o) for o in outcomes], columns=list(SUMMARY_COLUMNS))
    return frame.to_csv(index=False).encode()


# Characters XML 1.0 cannot hold (ElementTree writes them as they are: the file would not parse).
_NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")


def _xml_text(text: str) -> str:
    return _NOT_XML.sub("\ufffd", str(text))


def junit_bytes(outcomes: Sequence[Outcome], seconds: float, name: str = "muscleopt batch") -> bytes:
    """JUnit XML: one testsuite, one testcase per target; <error> when it
    could not be processed, <failure> when it breached a gate, <skipped>
    when it was not run. Characters XML cannot hold become U+FFFD."""
    from xml.etree import ElementTree

    count = lambda status: sum(1 for o in outcomes if o.status == status)
    suite = ElementTree.Element("testsuite", name=name, tests=str(len(outcomes)),
                                failures=str(count(GATE)), errors=str(count(FAILED)),
                                skipped=str(count(NOT_RUN)), time=f"{seconds:.3f}")
    for outcome in outcomes:
        message = _xml_text(outcome.message)
        case = ElementTree.SubElement(
            suite, "testcase", classname="muscleopt.batch", name=_xml_text(outcome.job.id),
            file=_xml_text(outcome.job.target),
            time=f"{outcome.seconds:.3f}" if math.isfinite(outcome.seconds) else "0")
        if outcome.status == FAILED:
            ElementTree.SubElement(case, "error", message=message, type="error").text = message
        elif outcome.status == GATE:
            ElementTree.SubElement(case, "failure", message=message, type="gate").text = message
        elif outcome.status == NOT_RUN:
            ElementTree.SubElement(case, "skipped", message=message or "not run")
    ElementTree.indent(suite)
    return ElementTree.tostring(suite, encoding="utf-8", xml_declaration=True) + b"\n"
