"""Issue 29's four goals in one run, each measured in a process of its own:

- µs of CPU per muscle-pose: Rajagopal2016's musculotendon lengths of the
  muscles with wrap objects at 2000 random poses, compiled kernels loaded;
- `map_onto` of one OpenSim-scaled Rajagopal copy at N = 10 (reading the
  target included; the reference's plan from a cache), CPU seconds;
- `batch` of 40 copies with 2 local workers (benchmarks/bench_batch.py):
  targets per minute, wall and from CPU;
- the test2 `scale` end to end (benchmarks/bench_scale.py's case: import,
  both reads, the scale, the written bytes), wall and CPU seconds.

Each number is the best of --reps runs; the load average at the end of each
is printed (the machine may be shared: compare CPU figures there). The
children run with muscleopt's bytecode compiled first, as an installed
package has it (PYTHONDONTWRITEBYTECODE=1, set on some machines, would make
every process compile ~50 modules again: ~0.1 s of a test2 run). Run:

    .venv/bin/python benchmarks/bench_goals.py [--reps 3] [--skip batch] [--baseline DIR]

Goals (issue 29): ≤ 0.5 µs, ≤ 0.3 s, ≥ 250 targets/min, ≤ 0.45 s.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "models"
RAJAGOPAL = SHARED / "opensim-models" / "Rajagopal2016.osim"
WORK = Path(tempfile.gettempdir()) / "muscleopt-bench-batch"
POSES = 2000

# case: (the "today", the goal, the unit, True when larger is better)
GOALS = {"lengths": (5.0, 0.5, "µs/muscle-pose", False),
         "map_onto": (1.03, 0.3, "s CPU", False),
         "batch": (90.0, 250.0, "targets/min", True),
         "test2": (0.67, 0.45, "s", False)}


def measure_lengths(reps: int) -> dict:
    from bench_lengths import best_cpu
    from bench_wrapping import measure_sliding, rajagopal_wrapped_case
    from muscleopt.paths.length import musculotendon_lengths
    from muscleopt.paths.wrapping import load_compiled_kernels

    compiled = load_compiled_kernels()
    skeleton, coordinates, wrapped = rajagopal_wrapped_case(POSES)
    musculotendon_lengths(skeleton, coordinates, wrapped)  # first calls load the kernels' code
    seconds = best_cpu(lambda: musculotendon_lengths(skeleton, coordinates, wrapped), reps)
    sliding = measure_sliding((skeleton, coordinates, wrapped), POSES, reps)
    return {"value": seconds / (len(wrapped) * POSES) * 1e6, "compiled": compiled,
            "detail": f"{len(wrapped)} muscles x {POSES} poses; the cylinders' sliding alone "
                      f"{sliding['us_a_pose'] / len(wrapped):.2f} ({sliding['iterations']:.0f} "
                      f"iterations a pose, {sliding['ns']:.0f} ns each)"}


def measure_map_onto(reps: int) -> dict:
    from bench_lengths import best_cpu
    from muscleopt.cohort.cache import cached_plan
    from muscleopt.mapping.scale import map_onto
    from muscleopt.mapping.settings import ScaleSettings
    from muscleopt.paths.wrapping import load_compiled_kernels

    targets = _cohort(1)
    compiled = load_compiled_kernels()
    with tempfile.TemporaryDirectory() as cache:
        plan = cached_plan(RAJAGOPAL, ScaleSettings(n_eval=10), cache_dir=cache)
        map_onto(plan, targets[0])
        seconds = best_cpu(lambda: map_onto(plan, targets[0]), reps)
    return {"value": seconds, "compiled": compiled, "detail": targets[0].name}


def _cohort(count: int) -> list[Path]:
    sys.path.insert(0, str(REPO / "benchmarks"))
    from bench_batch import generate  # the OpenSim-scaled copies (made once, with OpenSim)

    return generate(WORK, max(count, 40))[:count]


def _child(args: list[str], repo: Path = REPO) -> dict:
    environment = {key: value for key, value in os.environ.items()
                   if key != "PYTHONDONTWRITEBYTECODE"}
    environment["PYTHONPATH"] = str(repo)
    output = subprocess.run([sys.executable, *args], check=True, capture_output=True,
                            text=True, env=environment).stdout
    return json.loads(output.strip().splitlines()[-1])


def measure(case: str, reps: int, baseline: Path | None = None) -> dict:
    """One case in a new process (or several, best of). test2 with a
    ``baseline`` checkout: its runs alternate with the baseline's (the same
    job, the same machine state), and the detail gives the ratio."""
    if case == "batch":
        _cohort(40)
        runs = [_child([str(REPO / "benchmarks" / "bench_batch.py"), "--inner", "local2",
                        "--targets", "40", "--work", str(WORK)]) for _ in range(reps)]
        best = max(runs, key=lambda r: r["targets_per_minute"])
        return {"value": best["targets_per_minute"],
                "detail": f"from CPU {max(r['cpu_targets_per_minute'] for r in runs):.0f}/min, "
                          f"{min(r['cpu_per_target'] for r in runs):.3f} s CPU a target"}
    if case == "test2":
        runs, theirs = [], []
        for _ in range(reps):
            runs.append(_child([str(REPO / "benchmarks" / "bench_scale.py"), "--inner",
                                "test2-N10"]))
            if baseline is not None:
                theirs.append(_child([str(baseline / "benchmarks" / "bench_scale.py"),
                                      "--inner", "test2-N10"], baseline))
        seconds = min(r["seconds"] for r in runs)
        detail = f"CPU {min(r['cpu'] for r in runs):.2f} s"
        if theirs:
            before = min(r["seconds"] for r in theirs)
            detail += (f"; {baseline.name} {before:.3f} s here, {before / seconds:.2f}x "
                       f"(the goal's {GOALS['test2'][0] / GOALS['test2'][1]:.2f}x)")
        return {"value": seconds, "detail": detail}
    return _child([__file__, "--inner", case, "--reps", str(reps)])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--skip", choices=sorted(GOALS), action="append", default=[])
    parser.add_argument("--baseline", type=Path, metavar="DIR",
                        help="a checkout of an earlier commit (e.g. the issue's, "
                             "git worktree add ../base 8f7d35a): test2 there too, alternating")
    parser.add_argument("--inner", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.inner:
        measured = {"lengths": measure_lengths, "map_onto": measure_map_onto}[args.inner]
        print(json.dumps(measured(args.reps)))
        return
    if not RAJAGOPAL.exists():
        sys.exit(f"{RAJAGOPAL} is not here: the benchmark needs the shared real models")
    import compileall

    for repo in (REPO, args.baseline) if args.baseline else (REPO,):
        compileall.compile_dir(repo / "muscleopt", quiet=1)  # as pip install does
    print(f"{'case':<10} {'issue':>8} {'now':>9} {'goal':>8}  {'unit':<15} {'met':<4} "
          f"{'load':>5}  detail")
    for case, (before, goal, unit, larger) in GOALS.items():
        if case in args.skip:
            continue
        r = measure(case, args.reps, args.baseline)
        met = r["value"] >= goal if larger else r["value"] <= goal
        detail = r["detail"] + ("" if r.get("compiled", True) else ", numpy (no numba)")
        print(f"{case:<10} {before:>8.3g} {r['value']:>9.3g} {goal:>8.3g}  {unit:<15} "
              f"{'yes' if met else 'no':<4} {os.getloadavg()[0]:>5.1f}  {detail}", flush=True)


if __name__ == "__main__":
    main()
