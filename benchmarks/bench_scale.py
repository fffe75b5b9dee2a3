"""Speed of `muscleopt scale` on the shared real models (issue 5's goals).

Each case runs in its own process so that its peak memory is its own. Prints
wall time, poses per second (reference and target poses evaluated) and peak
resident memory. Run:

    .venv/bin/python benchmarks/bench_scale.py [--case NAME] [--opensim]

Goals on a 2-core machine: Arnold -> LHDL (test2) N=10 end to end < 1.5 s;
Rajagopal2016 onto itself N=10 (all 80 muscles) < 10 s, N=15 < 60 s; peak
memory < 1 GB.

``--opensim`` also runs the first case's job (default test2) through OpenSim
4.6's Python API in the same run, the algorithm of tests/opensim_algorithm.py
(sample the reference with equilibria and the target's lengths in the same
poses, then the least squares), and prints both times and the ratio. By
default muscle by muscle, as the published tools do (MuscleParamOptimizer and
the MuscleOptimizer plugin sample each muscle on its own; minutes);
``--opensim-grouped`` samples all muscles of a coordinate set in one pass
over the poses (the fastest use of OpenSim's API; seconds). The machine is shared: the load average is printed with each row, and
the CPU time (user + sys of the case's process) is the figure that depends
least on it.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

SHARED = Path(__file__).resolve().parents[2] / "shared" / "models"
TESTS = Path(__file__).resolve().parents[1] / "tests"
CASES = {
    "test2-N10": ("MuscleParamOptimizer-tests/test2_reference.osim",
                  "MuscleParamOptimizer-tests/test2_target.osim", 10, 1.5),
    "gait2392-self-N5": ("MuscleParamOptimizer-tests/gait2392_simbody.osim",
                         "MuscleParamOptimizer-tests/gait2392_simbody.osim", 5, None),
    "gait10dof-subject-N10": ("opensim-models/gait10dof18musc.osim",
                              "opensim-models/gait10dof18musc_subject01.osim", 10, None),
    "rajagopal-self-N10": ("opensim-models/Rajagopal2016.osim", "opensim-models/Rajagopal2016.osim",
                           10, 10.0),
    "rajagopal-self-N15": ("opensim-models/Rajagopal2016.osim", "opensim-models/Rajagopal2016.osim",
                           15, 60.0),
    # Pose designs (issue 17): 4-coordinate grids of 810,000 poses exceed the
    # default budget and become Sobol 2^16; wrist's finger muscles cross 8.
    "rajagopal-self-N30": ("opensim-models/Rajagopal2016.osim", "opensim-models/Rajagopal2016.osim",
                           30, None),
    "wrist-self-N10": ("more/opensim-models/wrist.osim", "more/opensim-models/wrist.osim", 10, 60.0),
}


def run_case(name: str) -> dict:
    """End to end, as the CLI does it: read both files, scale, edit the target's bytes."""
    reference, target, n_eval, goal = CASES[name]
    started, cpu = time.perf_counter(), time.process_time()
    from muscleopt.mapping.scale import scale

    result = scale(SHARED / reference, SHARED / target, n_eval=n_eval)
    result.model_bytes()
    seconds, cpu = time.perf_counter() - started, time.process_time() - cpu
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # MiB (Linux: KiB)
    return {"case": name, "seconds": seconds, "muscles": len(result.optimized),
            "poses": result.poses_evaluated, "poses_per_second": result.poses_evaluated / seconds,
            "peak_mib": peak, "goal_seconds": goal, "cpu": cpu}


def run_opensim(name: str, grouped: bool) -> dict:
    """The same job through OpenSim 4.6's API (tests/opensim_algorithm.py): the
    poses and muscle groups come from muscleopt's plan (not timed), then
    OpenSim loads both models, sets every pose, equilibrates the reference's
    muscles and measures the target's; one least squares per muscle."""
    reference, target, n_eval, _ = CASES[name]
    sys.path.insert(0, str(TESTS))
    from muscleopt.mapping.design import pose_grid
    from muscleopt.mapping.scale import scale

    result = scale(SHARED / reference, SHARED / target, n_eval=n_eval)
    groups: dict[tuple[str, ...], list] = {}
    for muscle in result.optimized:
        key = muscle.coordinates if grouped else (muscle.muscle,)
        groups.setdefault(key, []).append(muscle)
    grids = {key: pose_grid(result.reference, muscles[0].coordinates, n_eval).given()
             for key, muscles in groups.items()}
    started, cpu = time.perf_counter(), time.process_time()
    import opensim
    from opensim_algorithm import opensim_fit, opensim_sample

    opensim.Logger.setLevelString("error")
    poses = 0
    for key, muscles in groups.items():
        names = [m.muscle for m in muscles]
        theirs = opensim_sample(opensim, SHARED / reference, grids[key], names, True)
        their_target = opensim_sample(opensim, SHARED / target, grids[key], names, False)
        for muscle in muscles:
            described = result.reference.muscles[muscle.muscle]
            opensim_fit(theirs[muscle.muscle], their_target[muscle.muscle]["length"],
                        described.optimal_fiber_length, described.tendon_slack_length,
                        described.pennation_angle_at_optimal)
        poses += 2 * len(next(iter(grids[key].values())))
    seconds, cpu = time.perf_counter() - started, time.process_time() - cpu
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    how = "grouped" if grouped else "per muscle"
    return {"case": f"{name} (OpenSim, {how})", "cpu": cpu, "seconds": seconds,
            "muscles": len(result.optimized), "poses": poses,
            "poses_per_second": poses / seconds, "peak_mib": peak, "goal_seconds": None}


def _measure(args: list[str]) -> dict:
    """Run this file with ``args`` in a new process: its JSON line (with the
    CPU time, user + sys, of the timed part: threads included) and the load
    average at its end."""
    output = subprocess.run([sys.executable, __file__, *args], check=True,
                            capture_output=True, text=True).stdout
    r = json.loads(output.strip().splitlines()[-1])
    r["load"] = os.getloadavg()[0]
    return r


def _row(r: dict) -> str:
    goal = f"{r['goal_seconds']:.1f}" if r["goal_seconds"] else "-"
    return (f"{r['case']:<34} {r['muscles']:>7} {r['poses']:>9} {r['seconds']:>9.2f} {goal:>6} "
            f"{r['cpu']:>8.2f} {r['poses_per_second']:>10.0f} {r['peak_mib']:>9.0f} "
            f"{r['load']:>5.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=sorted(CASES), action="append")
    parser.add_argument("--opensim", action="store_true",
                        help="also run the first case through OpenSim 4.6's API, muscle by "
                             "muscle as the published tools (minutes)")
    parser.add_argument("--opensim-grouped", action="store_true",
                        help="also run it through OpenSim's API, all muscles in one pass")
    parser.add_argument("--inner", help=argparse.SUPPRESS)
    parser.add_argument("--inner-opensim", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.inner:
        print(json.dumps(run_case(args.inner)))
        return
    if args.inner_opensim:
        name, how = args.inner_opensim.split(":")
        print(json.dumps(run_opensim(name, how == "grouped")))
        return
    if not SHARED.is_dir():
        sys.exit(f"{SHARED} is not here: the benchmark needs the shared real models")
    package = Path(__file__).resolve().parents[1] / "muscleopt"
    if sys.flags.dont_write_bytecode and not (package / "__pycache__").is_dir():
        # Each case's process then compiles muscleopt's ~50 modules: ~7 % of test2's
        # instructions (issue 29: 0.49 G of 7.0 G), counted in its time.
        print("note: PYTHONDONTWRITEBYTECODE is set and muscleopt has no __pycache__: every "
              "case compiles muscleopt's modules (~0.1 s of CPU a case)", flush=True)
    print(f"{'case':<34} {'muscles':>7} {'poses':>9} {'time [s]':>9} {'goal':>6} "
          f"{'cpu [s]':>8} {'poses/s':>10} {'peak MiB':>9} {'load':>5}")
    names = args.case or list(CASES)
    ours = {}
    for name in names:
        ours[name] = _measure(["--inner", name])
        print(_row(ours[name]), flush=True)
    name = names[0]
    for how, wanted in (("grouped", args.opensim_grouped), ("per-muscle", args.opensim)):
        if not wanted:
            continue
        theirs = _measure(["--inner-opensim", f"{name}:{how}"])
        print(_row(theirs), flush=True)
        print(f"{theirs['case']}: {theirs['seconds']:.1f} s against muscleopt's "
              f"{ours[name]['seconds']:.2f} s end to end, {theirs['seconds'] / ours[name]['seconds']:.0f}x; "
              f"CPU {theirs['cpu']:.1f} s against {ours[name]['cpu']:.2f} s, "
              f"{theirs['cpu'] / ours[name]['cpu']:.0f}x", flush=True)


if __name__ == "__main__":
    main()
