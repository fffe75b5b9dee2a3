"""Passive calibration: the data sets, the fit, the writer and the command
(OpenSim comparisons in test_calibrate_opensim.py)."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import SAMPLE_MODELS, SHARED_MODELS

from muscleopt.calibrate.data import (bundled_passive_moments, check_against_model,
                                      parse_passive_moments, read_passive_moments)
from muscleopt.errors import UserError
from muscleopt.io.models import read_model

PASSIVE_DATA = SHARED_MODELS.parent / "data" / "passive-moments"
LEG = SAMPLE_MODELS / "leg_reference.osim"


def test_bundled_silder2007_is_the_mat_file():
    """Every sample of the .mat, its angles and the moment of the joint moved, same signs."""
    mat = PASSIVE_DATA / "DigitizedPassiveMoments_Silder2007.mat"
    if not mat.exists():
        pytest.skip(f"{mat} is not here (the passive-moment data live in ../shared/data)")
    import scipy.io

    raw = scipy.io.loadmat(str(mat))
    angles = np.vstack([block[:, [0, 2, 3]] for block in raw["JAngles"].ravel()])
    full = bundled_passive_moments("silder2007-full")
    assert full.moment_coordinates == ("hip_flexion_r", "knee_angle_r", "ankle_angle_r")
    assert len(full) == len(angles) == 1072
    for k, name in enumerate(full.moment_coordinates):
        assert np.array_equal(full.poses[name], np.deg2rad(angles[:, k]))
    start = 0
    for joint, block in enumerate(raw["PassiveM"].ravel()):
        rows = slice(start, start + block.size)
        assert np.array_equal(full.moments[rows, joint], block.ravel())
        assert np.isnan(np.delete(full.moments[rows], joint, axis=1)).all()
        start += block.size


def test_silder2007_keeps_uhlrichs_ranges():
    full, kept = bundled_passive_moments("silder2007-full"), bundled_passive_moments("silder2007")
    assert len(kept) == 493
    degrees = {n: np.rad2deg(v) for n, v in kept.poses.items()}
    assert degrees["hip_flexion_r"].min() == pytest.approx(-15) and degrees["hip_flexion_r"].max() == pytest.approx(40)
    assert degrees["knee_angle_r"].min() == pytest.approx(0) and degrees["knee_angle_r"].max() == pytest.approx(75)
    assert degrees["ankle_angle_r"].min() == pytest.approx(-30) and degrees["ankle_angle_r"].max() <= 30
    # The edges are kept (a sample at exactly -15 degrees of hip flexion).
    inside = np.all([(np.round(np.rad2deg(full.poses[n]), 9) >= lo) & (np.round(np.rad2deg(full.poses[n]), 9) <= hi)
                     for n, (lo, hi) in {"hip_flexion_r": (-15, 40), "knee_angle_r": (0, 75),
                                         "ankle_angle_r": (-30, 30)}.items()], axis=0)
    assert inside.sum() == 493
    assert "Silder" in kept.comments and "Uhlrich" in kept.comments


def test_a_users_csv_in_degrees_with_empty_cells():
    text = "# a comment\nknee,moment_knee,moment_hip\n90,-1.5,\n45,,2\n"
    data = parse_passive_moments(text, "mine.csv", degrees=True)
    assert data.poses["knee"] == pytest.approx([np.pi / 2, np.pi / 4])
    assert data.moment_coordinates == ("knee", "hip")
    assert np.array_equal(data.moments, [[-1.5, np.nan], [np.nan, 2.0]], equal_nan=True)
    assert list(data.lines) == [3, 4]
    radians = parse_passive_moments("knee,moment_knee\n1.5,-1\n", "r.csv")
    assert radians.poses["knee"] == pytest.approx([1.5])


@pytest.mark.parametrize("text, message", [
    ("knee,hip\n1,2\n", "m.csv:1: no moment column"),
    ("knee,moment_knee\n1,nan\n", "m.csv:2: column 'moment_knee' holds 'nan'"),
    ("knee,moment_knee\n1,2\n1,1e999\n", "m.csv:3: column 'moment_knee' holds 1e999, not a finite"),
    ("# c\nknee,moment_knee\n1,2\n,3\n", "m.csv:4: column 'knee' holds ''"),
    ("knee,moment_knee\n1,2,3\n", "m.csv:2: 3 fields"),
    ("knee,knee,moment_knee\n1,2,3\n", "m.csv:1: column 'knee' is given twice"),
    ("knee,moment_knee\n", "m.csv: no samples"),
])
def test_bad_tables_are_one_line(text, message):
    with pytest.raises(UserError, match="^" + message.replace("(", r"\(")):
        parse_passive_moments(text, "m.csv")


def test_data_against_a_model(tmp_path):
    model = read_model(LEG)
    knee = next(n for n in model.coordinates if "knee" in n)
    low, high = model.coordinates[knee].range
    data = parse_passive_moments(f"{knee},moment_{knee}\n{low},1\n{high + 0.5},2\n{high + 1},3\n",
                                 "d.csv")
    warnings = check_against_model(data, model)
    assert len(warnings) == 1 and "2 of 3 poses are outside" in warnings[0]
    assert "line 3" in warnings[0]
    with pytest.raises(UserError, match="refused with --strict"):
        check_against_model(data, model, strict=True)
    inside = parse_passive_moments(f"{knee},moment_{knee}\n{low},1\n", "d.csv")
    assert check_against_model(inside, model) == ()
    alien = parse_passive_moments(f"{knee},wrist,moment_elbow\n0,0,1\n", "d.csv")
    with pytest.raises(UserError, match=r"^d.csv: .* has no coordinate 'wrist', 'elbow'$"):
        check_against_model(alien, model)
    path = tmp_path / "m.csv"
    path.write_text(f"{knee},moment_{knee}\n0.5,1\n")
    assert read_passive_moments(path).poses[knee] == pytest.approx([0.5])
