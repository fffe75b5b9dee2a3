"""Passive calibration to Silder et al. 2007 (``silder2007``) on Uhlrich et
al.'s two start models (../shared/data/passive-moments), compliant tendons as
the models have them, every 4th sample held out.

    python benchmarks/bench_calibrate.py [--no-opensim] [--rigid-tendon] [--tendon-slack]

Prints per model the held-out RMSE before (muscleopt, and OpenSim 4.6 for the
same quantity: its passive fiber force along the tendon after
equilibrateMuscles at zero activation times computeMomentArm), after, the
mean absolute parameter changes, and the CPU time of the fit (process time,
one thread; the goal is < 30 s)."""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the CLI: CPU time is one core's

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
DATA = REPO.parent / "shared" / "data" / "passive-moments"
MODELS = {"Rajagopal_modifiedAbductors.osim": (17.6, 3.5, 3.0),
          "LaiUhlrich2022.osim": (9.2, 2.8, 2.5)}  # issue 25: before, published, goal (N m)


def opensim_rmse(path, result) -> float:
    sys.path.insert(0, str(REPO / "tests"))
    from opensim_passive import opensim_passive

    rows = result.holdout_rows
    poses = {n: v[rows] for n, v in result.data.poses.items()}
    with tempfile.TemporaryDirectory() as folder:
        found = opensim_passive(path, poses, result.data.moment_coordinates, Path(folder))
    error = found["moments"] - result.data.moments[rows]
    error = error[np.isfinite(error)]
    return float(np.sqrt(np.mean(error ** 2)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-opensim", action="store_true", help="skip OpenSim's before")
    parser.add_argument("--rigid-tendon", action="store_true")
    parser.add_argument("--tendon-slack", action="store_true",
                        help="also fit tendon_slack_length (--fit tendon-slack)")
    args = parser.parse_args()
    from muscleopt.calibrate.data import bundled_passive_moments
    from muscleopt.calibrate.fit import CalibrationSettings, calibrate
    from muscleopt.io.models import read_model

    if not DATA.is_dir():
        sys.exit(f"{DATA} is not here (the passive-moment data live in ../shared/data)")
    data = bundled_passive_moments("silder2007")
    print(f"silder2007: {len(data)} samples; held out every 4th; "
          f"{'rigid' if args.rigid_tendon else 'compliant'} tendons")
    header = (f"{'model':<30}{'before':>8}{'OpenSim':>9}{'after':>7}{'goal':>6}{'publ.':>6}"
              f"{'|d e0|':>8}{'|d e1|':>8}{'evals':>7}{'CPU s':>7}")
    lines = []
    for name, (issue_before, published, goal) in MODELS.items():
        path = DATA / name
        model = read_model(path)
        started = time.process_time()
        result = calibrate(model, data, CalibrationSettings(rigid_tendon=args.rigid_tendon,
                                                            fit_tendon_slack=args.tendon_slack))
        cpu = time.process_time() - started  # paths, moment arms and the fit
        before = result.rmse(result.before, result.holdout_rows)
        after = result.rmse(result.after, result.holdout_rows)
        reference = float("nan") if args.no_opensim or args.rigid_tendon else opensim_rmse(path, result)
        changes = result.changes()
        lines.append(f"{path.stem:<30}{before:>8.2f}{reference:>9.2f}{after:>7.2f}{goal:>6.1f}"
                     f"{published:>6.1f}{changes.get('strain_at_zero_force', 0):>8.3f}"
                     f"{changes.get('strain_at_one_norm_force', 0):>8.3f}{result.evaluations:>7d}"
                     f"{cpu:>7.1f}")
        per_joint = ", ".join(
            f"{c} {result.rmse(result.before, result.holdout_rows, c):.2f} -> "
            f"{result.rmse(result.after, result.holdout_rows, c):.2f}"
            for c in data.moment_coordinates)
        lines.append(f"    held out per joint [N m]: {per_joint}")
        if args.tendon_slack:
            lines.append(f"    mean |change| of tendon_slack_length: "
                         f"{changes['tendon_slack_length'] * 1000:.1f} mm")
    print(header)
    for line in lines:
        print(line)
    print("RMSE in N m on the held-out samples; |d e0|, |d e1|: mean absolute change of the "
          "FiberForceLengthCurve strains at zero and at one normalized force.")


if __name__ == "__main__":
    main()
