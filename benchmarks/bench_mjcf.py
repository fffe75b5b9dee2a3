"""MuJoCo (MJCF) end to end (issue 16): MyoSuite's MyoLeg, 80 muscles, scaled at N=10.

The reference is MyoLeg from the installed myo-sim package (a top level of our own that
includes its files, tools/scale_mjcf.py); the target is its scaled copy, each body
with its own factors (sx, sy, sz) drawn in [0.9, 1.15] (seeded: the same target on every
run), written as one file. Then, in separate processes of the `muscleopt` CLI:

1. `muscleopt scale REF TARGET -o OUT --n-eval N`: CPU (user + sys of the process) and
   wall seconds, goal < 10 s;
2. the comparison issue 16 asks for: each muscle's RMSE of the normalized length over
   the assessment grid (`muscleopt assess`, N points a coordinate) between the
   reference and
   (a) muscleopt's OUT,
   (b) the target with MuJoCo's own lengthrange, recomputed by mj_setLengthRange on the
       target (muscleopt.io.formats.mjcf_lengthrange; muscles where MuJoCo's run does not
       converge keep the target's value and are counted apart),
   (c) the target as written: its lengthrange times the Scale tool's length ratio at
       qpos0.

    python benchmarks/bench_mjcf.py [--n-eval 10] [--model myolegs|myoarm] [--keep DIR]
                                    [--uniform S] [--json]

Prints one line per stage and a summary; --json prints the numbers as JSON as well.
The machine is shared: the load average is printed, and CPU seconds are the figure that
depends least on it.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
import scale_mjcf  # noqa: E402  (the MJCF model generator, in tools/)

GOAL_SECONDS = 10.0
FACTOR_RANGE = (0.9, 1.15)


def subject_factors(reference: Path, seed: int = 16, uniform: float | None = None):
    """Per-body scale factors of a made-up subject: every named body but the world."""
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(reference))
    names = [model.body(b).name for b in range(1, model.nbody) if model.body(b).name]
    if uniform is not None:
        return {name: uniform for name in names}
    rng = np.random.default_rng(seed)
    return {name: tuple(rng.uniform(*FACTOR_RANGE, 3)) for name in names}


def run_cli(arguments, folder: Path) -> tuple[float, float, str]:
    """(CPU seconds, wall seconds, stdout) of `python -m muscleopt ARGUMENTS`, run in
    `folder` (so that a checkout's own folder cannot shadow the installed package)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    completed = subprocess.run([sys.executable, "-m", "muscleopt", *map(str, arguments)],
                               cwd=folder, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if completed.returncode != 0:
        raise SystemExit(f"muscleopt {' '.join(map(str, arguments[:1]))} failed "
                         f"({completed.returncode}): {completed.stderr.strip()[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall, completed.stdout


def read_metrics(report: Path) -> dict[str, dict[str, float]]:
    """{model file name: {muscle: RMSE}} from `muscleopt assess --report X.csv` (muscles
    that could not be assessed are left out)."""
    table: dict[str, dict[str, float]] = {}
    with open(report, newline="") as stream:
        for row in csv.DictReader(stream):
            if row["status"] == "assessed":
                table.setdefault(row["model"], {})[row["muscle"]] = float(row["rmse"])
    return table


def renamed(path: Path, name: str) -> Path:
    """A flattened (one-file) model under another name, so that assess tells them apart."""
    new = path.with_name(name)
    path.replace(new)
    return new


def summarize(values) -> str:
    values = np.asarray(list(values), dtype=float)
    return (f"median {np.median(values):.4f}, mean {values.mean():.4f}, "
            f"max {values.max():.4f} (n={len(values)})")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n-eval", type=int, default=10)
    parser.add_argument("--model", choices=scale_mjcf.MYOSUITE_MODELS, default="myolegs")
    parser.add_argument("--uniform", type=float, help="one factor on every body instead")
    parser.add_argument("--keep", type=Path, help="write the models here (else a temporary folder)")
    parser.add_argument("--json", action="store_true")
    arguments = parser.parse_args(argv)

    from muscleopt.io.formats.mjcf_lengthrange import compute_length_ranges, muscle_actuators

    with tempfile.TemporaryDirectory(prefix="bench_mjcf_") as temporary:
        folder = arguments.keep or Path(temporary)
        folder.mkdir(parents=True, exist_ok=True)
        print(f"load average {os.getloadavg()[0]:.2f}; models in {folder}")
        reference = scale_mjcf.write_myosuite_top_level(arguments.model, folder / "reference")
        factors = subject_factors(reference, uniform=arguments.uniform)
        start = time.process_time()
        target = scale_mjcf.write_scaled_mjcf(reference, folder / "target", factors,
                                              flatten=True, overwrite=True).top_level
        target = renamed(target, f"{arguments.model}_target.xml")
        print(f"target: {len(factors)} bodies scaled, {time.process_time() - start:.2f} CPU s")

        optimized = folder / "optimized" / f"{arguments.model}_muscleopt.xml"
        optimized.parent.mkdir(exist_ok=True)
        cpu, wall, _ = run_cli(["-q", "scale", reference, target, "-o", optimized, "--n-eval",
                                arguments.n_eval, "--report", folder / "scale_report.csv",
                                "--force"], folder)
        verdict = "ok" if cpu < GOAL_SECONDS else "ABOVE GOAL"
        print(f"muscleopt scale N={arguments.n_eval}: {cpu:.2f} CPU s, {wall:.2f} wall s "
              f"(goal < {GOAL_SECONDS:.0f} s: {verdict})")

        import mujoco

        start = time.process_time()
        target_model = mujoco.MjModel.from_xml_path(str(target))
        muscles = muscle_actuators(target_model)
        names = [target_model.actuator(i).name for i in muscles]
        recomputed = compute_length_ranges(target_model, on_failure="nan")
        failed = [name for name, row in zip(names, recomputed) if np.isnan(row).any()]
        mj_cpu = time.process_time() - start
        print(f"mj_setLengthRange on the target: {mj_cpu:.2f} CPU s; did not converge: "
              f"{len(failed)} ({', '.join(failed) or 'none'})")
        given = {name: tuple(row) for name, row in zip(names, recomputed) if name not in failed}
        baseline = scale_mjcf.write_scaled_mjcf(reference, folder / "mujoco_lengthrange", factors,
                                                lengthrange=given, flatten=True,
                                                overwrite=True).top_level
        baseline = renamed(baseline, f"{arguments.model}_mj_setlengthrange.xml")

        report = folder / "assess.csv"
        cpu_assess, wall_assess, _ = run_cli(
            ["-q", "assess", reference, optimized, baseline, target, "--n-error",
             arguments.n_eval, "--report", report, "--force"], folder)
        print(f"muscleopt assess (3 models): {cpu_assess:.2f} CPU s, {wall_assess:.2f} wall s")
        metrics = read_metrics(report)
        rows = {label: metrics[path.name] for label, path in
                (("muscleopt", optimized), ("mj_setLengthRange", baseline), ("scale tool", target))}
        converged = [n for n in names if n not in failed and all(n in r for r in rows.values())]
        print("RMSE of the normalized length against the reference, per muscle "
              f"({len(converged)} where MuJoCo's run converged):")
        for label, values in rows.items():
            print(f"  {label:18s} {summarize(values[n] for n in converged)}")
        better = sum(rows["muscleopt"][n] < rows["mj_setLengthRange"][n] for n in converged)
        print(f"muscleopt better than mj_setLengthRange on {better} of {len(converged)} muscles")
        if failed:
            print(f"  the {len(failed)} muscles MuJoCo could not compute, muscleopt: "
                  f"{summarize(rows['muscleopt'][n] for n in failed if n in rows['muscleopt'])}")
        if arguments.json:
            print(json.dumps({
                "model": arguments.model, "n_eval": arguments.n_eval, "muscles": len(names),
                "scale_cpu_seconds": cpu, "scale_wall_seconds": wall,
                "mj_setlengthrange_cpu_seconds": mj_cpu, "not_converged": failed,
                "muscleopt_better": better, "compared": len(converged),
                "rmse": rows,
            }, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
