"""Every model of a folder loads, and scales onto itself unchanged (issue 17).

For each .osim file under FOLDER (recursively): read it as `muscleopt inspect`
does; if it has muscles, scale it onto itself (muscleopt.mapping.scale.scale,
defaults unless given) and report the worst relative deviation of the
returned optimal fiber and tendon slack lengths from the file's own, with the
time and a status. Mapping a model onto itself must return its parameters:
anything else is a bug in reading, kinematics, paths, equilibria or the fit.

    git --git-dir=<mirror of opensim-org/opensim-models> archive HEAD | tar -x -C /tmp/opensim-models
    .venv/bin/python benchmarks/sweep_collection.py /tmp/opensim-models --muscles-max-coordinates 4

Muscles spanning more than K coordinates (a grid of n_eval^K poses) can be
left out with --muscles-max-coordinates K. Exit status 1 when a file fails
to load, fails to scale, or deviates by more than --tolerance.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path


def escape_pattern(name: str) -> str:
    """A muscle name as an fnmatch pattern matching only itself."""
    return "".join(f"[{c}]" if c in "[]*?" else c for c in name)


def sweep_file(path: Path, n_eval: int, max_coordinates: int | None, tolerance: float) -> dict:
    from muscleopt.errors import UserError
    from muscleopt.mapping.inspection import describe
    from muscleopt.io.models import read_model
    from muscleopt.kinematics.skeleton import build_skeleton
    from muscleopt.mapping.coordinates import spanned_coordinates
    from muscleopt.mapping.scale import scale

    row = {"file": str(path), "muscles": 0, "scaled": 0, "left_out": 0, "skipped": 0,
           "deviation": math.nan, "load_s": math.nan, "scale_s": math.nan, "status": "",
           "ok": False}
    started = time.perf_counter()
    try:
        model = read_model(path)
        describe(model)
    except UserError as error:
        row["status"] = f"LOAD FAILED: {error}"
        return row
    row["load_s"] = time.perf_counter() - started
    row["muscles"] = len(model.muscles)
    if not model.muscles:
        row["status"], row["ok"] = "loads (no muscles)", True
        return row
    chosen = list(model.muscles)
    if max_coordinates is not None:
        skeleton = build_skeleton(model)
        spans = {name: len(spanned_coordinates(skeleton, name).coordinates) for name in chosen}
        chosen = [name for name in chosen if spans[name] <= max_coordinates]
        row["left_out"] = len(model.muscles) - len(chosen)
    if not chosen:
        row["status"], row["ok"] = f"loads; every muscle spans > {max_coordinates} coordinates", True
        return row
    started = time.perf_counter()
    try:
        result = scale(path, path, n_eval=n_eval, muscles=[escape_pattern(n) for n in chosen])
    except UserError as error:
        row["status"] = f"SCALE FAILED: {error}"
        return row
    row["scale_s"] = time.perf_counter() - started
    worst, worst_muscle, reasons = 0.0, "", {}
    for muscle in result.muscles:
        if muscle.status != "optimized":
            row["skipped"] += 1
            reasons[muscle.reason.split(" (")[0]] = reasons.get(muscle.reason.split(" (")[0], 0) + 1
            continue
        row["scaled"] += 1
        original = model.muscles[muscle.muscle]
        for new, old in ((muscle.optimal_fiber_length, original.optimal_fiber_length),
                         (muscle.tendon_slack_length, original.tendon_slack_length)):
            deviation = abs(new - old) / abs(old) if math.isfinite(new) else math.inf
            if deviation > worst or not math.isfinite(deviation):
                worst, worst_muscle = deviation, muscle.muscle
    row["deviation"] = worst
    notes = [f"{count} skipped: {reason}" for reason, count in reasons.items()]
    if row["left_out"]:
        notes.append(f"{row['left_out']} left out (> {max_coordinates} coordinates)")
    if worst > tolerance or not math.isfinite(worst):
        row["status"] = f"DEVIATES ({worst_muscle})"
    else:
        row["status"], row["ok"] = "ok", True
    if notes:
        row["status"] += "; " + "; ".join(notes)
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="folder of .osim files (searched recursively)")
    parser.add_argument("--n-eval", type=int, default=10, help="points per coordinate (default 10)")
    parser.add_argument("--muscles-max-coordinates", type=int, default=None, metavar="K",
                        help="leave out muscles spanning more than K coordinates")
    parser.add_argument("--tolerance", type=float, default=1e-9,
                        help="largest relative deviation accepted (default 1e-9)")
    args = parser.parse_args(argv)
    files = sorted(args.folder.rglob("*.osim"))
    if not files:
        print(f"no .osim files under {args.folder}", file=sys.stderr)
        return 2
    rows = []
    print(f"{'file':<72} {'muscles':>7} {'scaled':>6} {'max rel dev':>11} {'load s':>7} "
          f"{'scale s':>7}  status")
    for path in files:
        row = sweep_file(path, args.n_eval, args.muscles_max_coordinates, args.tolerance)
        rows.append(row)
        name = str(path.relative_to(args.folder))
        deviation = "" if math.isnan(row["deviation"]) else f"{row['deviation']:.1e}"
        load = "" if math.isnan(row["load_s"]) else f"{row['load_s']:.2f}"
        scaled = "" if math.isnan(row["scale_s"]) else f"{row['scale_s']:.2f}"
        print(f"{name:<72} {row['muscles']:>7} {row['scaled']:>6} {deviation:>11} {load:>7} "
              f"{scaled:>7}  {row['status']}", flush=True)
    loaded = [r for r in rows if not r["status"].startswith("LOAD FAILED")]
    with_muscles = [r for r in loaded if r["muscles"]]
    within = [r for r in with_muscles if r["ok"]]
    print(f"\n{len(loaded)}/{len(rows)} files load; {len(within)}/{len(with_muscles)} with muscles "
          f"scale onto themselves within {args.tolerance:g}")
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
