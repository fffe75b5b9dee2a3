"""A plain `muscleopt scale` run imports neither pandas (~0.35 s) nor numba (~0.5 s) nor
scipy.optimize (~0.5 s) nor Pinocchio (~0.05 s; the inverse dynamics' RNEA
only): start-up is most of a small job's time."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path


from conftest import shared_model

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("pandas", "scipy.optimize", "pinocchio", "numba")


def imported_by_scale(reference, target, output, *options):
    """The heavy modules in sys.modules after the CLI's scale command ran."""
    code = ("import sys\nfrom muscleopt.cli import console\n"
            f"sys.argv = ['muscleopt', '-q', 'scale', {str(reference)!r}, {str(target)!r}, "
            f"'-o', {str(output)!r}, '--force', *{list(options)!r}]\n"
            "try:\n    console()\nexcept SystemExit as stop:\n    assert not stop.code, stop.code\n"
            f"print(' '.join(m for m in {HEAVY!r} if m in sys.modules))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    return done.stdout.split()


def test_scale_of_the_sample_models_imports_no_pandas_nor_scipy_optimize(tmp_path):
    sample = ROOT / "sample_models"
    assert imported_by_scale(sample / "leg_reference.osim", sample / "leg_target.osim",
                             tmp_path / "out.osim") == []


def test_the_nnls_fallback_needs_no_scipy_optimize(tmp_path):
    """test2's pect_r goes through NNLS to the tendon-fraction fallback."""
    reference = shared_model("MuscleParamOptimizer-tests/test2_reference.osim")
    target = shared_model("MuscleParamOptimizer-tests/test2_target.osim")
    assert imported_by_scale(reference, target, tmp_path / "out.osim", "--n-eval", "3") == []


def test_reports_need_no_pandas_either(tmp_path):
    """CSV and JSON reports are written with the standard library."""
    sample = ROOT / "sample_models"
    for report in ("r.csv", "r.json"):
        assert imported_by_scale(sample / "leg_reference.osim", sample / "leg_target.osim",
                                 tmp_path / "out.osim", "--report", str(tmp_path / report)) == []
