"""Throughput of a cohort (`muscleopt batch`, issue 10): 100 scaled copies of
Rajagopal2016 at N=10 from one reference, with 1 and 2 local workers and a
2-worker dask.distributed LocalCluster.

The copies are made by the benchmark itself with OpenSim's API, as OpenSim's
Scale tool scales a model (Model::scale with a ScaleSet): every segment
scaled non-uniformly, per axis, by factors drawn in [0.88, 1.12] (fixed
seed). They are kept in the work folder and reused when present.

Prints targets per minute (wall time), the CPU seconds per target (the
process and its reaped workers: local configurations) and the targets per
minute that CPU allows on idle cores (workers x 60 / CPU per target: the
number to compare on a shared machine), the reference step cold (sample, equilibrate,
store in the cache) and from the cache, and the peak resident memory per
worker. Each configuration runs in its own process, so its memory is its
own. Run:

    .venv/bin/python benchmarks/bench_batch.py [--targets 100] [--n-eval 10] [--work DIR]

Floors on a 2-core machine: >= 100 targets/min with 2 workers; reference
step from the cache < 0.5 s; < 1 GB per worker.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "models"
REFERENCE = SHARED / "opensim-models" / "Rajagopal2016.osim"
SEED = 20161


def generate(work: Path, count: int) -> list[Path]:
    """``count`` copies of the reference scaled by OpenSim (reused when there)."""
    folder = work / "cohort"
    paths = [folder / f"subject{i:03d}.osim" for i in range(count)]
    if all(p.exists() for p in paths):
        return paths
    import numpy as np
    import opensim

    opensim.Logger.setLevelString("error")
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(SEED)
    for path in paths:
        model = opensim.Model(str(REFERENCE))
        state = model.initSystem()
        scale_set = opensim.ScaleSet()
        bodies = model.getBodySet()
        for index in range(bodies.getSize()):
            scale = opensim.Scale()
            scale.setSegmentName(bodies.get(index).getName())
            scale.setScaleFactors(opensim.Vec3(*rng.uniform(0.88, 1.12, 3)))
            scale.setApply(True)
            scale_set.cloneAndAppend(scale)
        if not model.scale(state, scale_set, True):
            sys.exit(f"OpenSim could not scale {REFERENCE}")
        model.printToXML(str(path))
    return paths


def peak_mib(who=resource.RUSAGE_SELF) -> float:
    return resource.getrusage(who).ru_maxrss / 1024  # Linux: KiB


def _worker_peak_mib() -> float:
    return peak_mib()


def cpu_seconds() -> float:
    """User + system CPU of this process and its reaped children (the local workers)."""
    return sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                 resource.getrusage(resource.RUSAGE_CHILDREN)))


def run_configuration(configuration: str, work: Path, count: int, n_eval: int) -> dict:
    from muscleopt.cohort.batch import jobs_from_targets, run_cohort
    from muscleopt.cohort.cache import cached_plan
    from muscleopt.io.xml import write_all_atomically
    from muscleopt.mapping.settings import ScaleSettings

    targets = generate(work, count)
    out = Path(tempfile.mkdtemp(prefix=f"out-{configuration}-", dir=work))
    settings = ScaleSettings(n_eval=n_eval)
    cache = Path(tempfile.mkdtemp(prefix="cache-", dir=work))
    started = time.perf_counter()
    cached_plan(REFERENCE, settings, cache_dir=cache)
    cold = time.perf_counter() - started
    started = time.perf_counter()
    plan = cached_plan(REFERENCE, settings, cache_dir=cache)
    warm = time.perf_counter() - started
    jobs = jobs_from_targets([str(t) for t in targets], str(out))
    client = cluster = None
    if configuration.startswith("dask"):
        from distributed import Client, LocalCluster

        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               dashboard_address=None, host="127.0.0.1")
        client = Client(cluster)
    workers = 1 if configuration == "local1" else 2
    started, cpu = time.perf_counter(), cpu_seconds()
    statuses = []
    for result in run_cohort(plan, jobs, workers=workers, client=client):
        statuses.append(result.status)
        if result.status == "ok":
            write_all_atomically([(result.job.output, result.model),
                                  (result.job.report, result.report)])
    seconds = time.perf_counter() - started
    cpu = cpu_seconds() - cpu  # the workers' CPU once they are reaped (local pools)
    if client is not None:
        worker_peak = max(client.run(_worker_peak_mib).values())
        client.close()
        cluster.close()
    else:
        worker_peak = peak_mib(resource.RUSAGE_CHILDREN)
    return {"configuration": configuration, "targets": len(jobs), "ok": statuses.count("ok"),
            "seconds": seconds, "targets_per_minute": 60 * len(jobs) / seconds,
            "cpu_per_target": cpu / len(jobs) if client is None else None,
            # On idle cores each worker has one to itself: targets/min from CPU alone.
            "cpu_targets_per_minute": (60 * workers * len(jobs) / cpu if client is None
                                       else None),
            "reference_cold_s": cold, "reference_cached_s": warm,
            "client_peak_mib": peak_mib(), "worker_peak_mib": worker_peak}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=100)
    parser.add_argument("--n-eval", type=int, default=10)
    parser.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "muscleopt-bench-batch")
    parser.add_argument("--configuration", choices=["local1", "local2", "dask2"], action="append")
    parser.add_argument("--inner", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.inner:
        print(json.dumps(run_configuration(args.inner, args.work, args.targets, args.n_eval)))
        return
    if not REFERENCE.exists():
        sys.exit(f"{REFERENCE} is not here: the benchmark needs the shared real models")
    started = time.perf_counter()
    generate(args.work, args.targets)
    print(f"{args.targets} scaled copies of {REFERENCE.name} in {args.work / 'cohort'} "
          f"({time.perf_counter() - started:.0f} s)", flush=True)
    print(f"{'configuration':<14} {'targets':>7} {'ok':>4} {'time [s]':>9} {'targets/min':>12} "
          f"{'ref cold [s]':>13} {'ref cached [s]':>15} {'worker MiB':>11} "
          f"{'CPU/target [s]':>15} {'from CPU: /min':>15}")
    environment = {**os.environ, "PYTHONPATH": str(REPO)}
    for configuration in args.configuration or ["local1", "local2", "dask2"]:
        output = subprocess.run(
            [sys.executable, __file__, "--inner", configuration, "--work", str(args.work),
             "--targets", str(args.targets), "--n-eval", str(args.n_eval)],
            check=True, capture_output=True, text=True, env=environment).stdout
        r = json.loads(output.strip().splitlines()[-1])
        print(f"{r['configuration']:<14} {r['targets']:>7} {r['ok']:>4} {r['seconds']:>9.1f} "
              f"{r['targets_per_minute']:>12.1f} {r['reference_cold_s']:>13.2f} "
              f"{r['reference_cached_s']:>15.3f} {r['worker_peak_mib']:>11.0f} "
              f"{_optional(r['cpu_per_target'], '15.3f')} "
              f"{_optional(r['cpu_targets_per_minute'], '15.0f')}", flush=True)


def _optional(value, spec: str) -> str:
    return format(value, spec) if value is not None else format("-", f">{spec.split('.')[0]}")


if __name__ == "__main__":
    main()
