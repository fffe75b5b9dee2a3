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


# -- the fit, the writer and the command, on the sample leg (Thelen2003 and Millard2012) --

LEG_COORDINATES = ("hip_flexion_r", "knee_angle_r", "ankle_angle_r")
# Parameters the synthetic data are made with (the fit should find moments this close).
TRUE_CHANGES = {"strain_at_zero_force": 0.05, "strain_at_one_norm_force": -0.08,
                "FmaxMuscleStrain": 0.1}


def leg_data(count=120, seed=7, changes=TRUE_CHANGES, rigid_tendon=True):
    """Poses over the leg's ranges, one joint's moment a row, from the leg
    with its passive parameters changed by ``changes``."""
    from muscleopt.calibrate.data import PassiveMomentData
    from muscleopt.calibrate.fit import overrides_for, parameters_of, start_value
    from muscleopt.calibrate.passive import model_passive_moments

    model = read_model(LEG)
    rng = np.random.default_rng(seed)
    poses = {n: rng.uniform(*model.coordinates[n].range, size=count) for n in LEG_COORDINATES}
    overrides = {}
    for name, muscle in model.muscles.items():
        parameters = parameters_of(muscle, False)
        values = {p.tag: start_value(muscle, p) + changes[p.tag] for p in parameters}
        overrides[name] = overrides_for(values, parameters)
    moments = model_passive_moments(model, poses, LEG_COORDINATES, overrides, rigid_tendon)
    measured = np.full_like(moments, np.nan)
    joint = np.arange(count) % 3
    measured[np.arange(count), joint] = moments[np.arange(count), joint]
    return model, PassiveMomentData("synthetic", poses, LEG_COORDINATES, measured,
                                    np.arange(count) + 2)


def test_the_fit_finds_moments_the_model_can_make():
    """Data made by the model with other passive parameters: without
    regularization the fit reproduces them (the data are in the model's
    family), held-out samples included; the projected gradient vanishes."""
    from muscleopt.calibrate.fit import CalibrationSettings, calibrate

    model, data = leg_data()
    result = calibrate(model, data, CalibrationSettings(rigid_tendon=True, regularization=0.0,
                                                        max_evaluations=200))
    before = result.rmse(result.before, result.fit_rows)
    after = result.rmse(result.after, result.fit_rows)
    held = result.rmse(result.after, result.holdout_rows)
    print(f"fit RMSE {before:.3f} -> {after:.2e} N m, held out {held:.2e}, "
          f"{result.evaluations} evaluations")
    assert before > 5.0
    assert after < 1e-3 * before and held < 1e-2 * before
    assert result.holdout_rows.size == 30 and result.fit_rows.size == 90
    assert set(result.muscles) == set(model.muscles)


def test_regularization_trades_fit_for_smaller_changes():
    from muscleopt.calibrate.fit import CalibrationSettings, calibrate

    model, data = leg_data(count=60)
    loose = calibrate(model, data, CalibrationSettings(rigid_tendon=True, regularization=0.0))
    tight = calibrate(model, data, CalibrationSettings(rigid_tendon=True, regularization=100.0))
    assert sum(tight.changes().values()) < 0.5 * sum(loose.changes().values())
    assert tight.rmse(tight.after, tight.fit_rows) > loose.rmse(loose.after, loose.fit_rows)
    # Bounds hold: Uhlrich et al.'s strain ranges and Thelen's.
    for muscle in tight.muscles:
        for tag, value in loose.final[muscle].items():
            low, high = {"strain_at_zero_force": (-0.2, 0.2), "strain_at_one_norm_force": (0.5, 0.9),
                         "FmaxMuscleStrain": (0.3, 1.2)}[tag]
            assert low - 1e-12 <= value <= high + 1e-12


def test_groups_share_one_change():
    from muscleopt.calibrate.fit import CalibrationSettings, calibrate

    model, data = leg_data(count=60)
    groups = {"vas_int_r": "knee", "rect_fem_r": "knee", "med_gas_r": "calf", "tib_ant_r": "calf"}
    result = calibrate(model, data, CalibrationSettings(rigid_tendon=True, groups=groups))
    for tag in ("strain_at_zero_force", "strain_at_one_norm_force"):
        for a, b in (("vas_int_r", "rect_fem_r"), ("med_gas_r", "tib_ant_r")):
            change_a = result.final[a][tag] - result.start[a][tag]
            assert change_a != 0.0
            assert change_a == pytest.approx(result.final[b][tag] - result.start[b][tag], abs=1e-12)
    mixed = {"vas_int_r": "g", "vas_lat_r": "g"}  # Millard and Thelen
    with pytest.raises(UserError, match="group g: its muscles have different parameters"):
        calibrate(model, data, CalibrationSettings(rigid_tendon=True, groups=mixed))


def test_the_written_model_changes_only_the_fitted_values(tmp_path):
    """Every other byte is kept; a muscle without a FiberForceLengthCurve gets
    one (the default case); reading the output gives the fitted values."""
    from muscleopt.calibrate.fit import CalibrationSettings, calibrate
    from muscleopt.calibrate.write import calibrated_osim

    text = LEG.read_text()
    start = text.index("<FiberForceLengthCurve", text.index('name="tib_ant_r"'))
    end = text.index("</FiberForceLengthCurve>", start) + len("</FiberForceLengthCurve>")
    copy = tmp_path / "leg.osim"
    copy.write_text(text[:start] + text[end:])
    model = read_model(copy)
    _, data = leg_data(count=60)
    result = calibrate(model, data, CalibrationSettings(rigid_tendon=True))
    written = calibrated_osim(result).decode()
    out = tmp_path / "out.osim"
    out.write_text(written)
    again = read_model(out)
    for muscle in result.muscles:
        from muscleopt.calibrate.fit import parameters_of, start_value

        for p in parameters_of(again.muscles[muscle], False):
            assert start_value(again.muscles[muscle], p) == result.final[muscle][p.tag]
    import difflib

    changed = [line for line in difflib.ndiff(copy.read_text().splitlines(), written.splitlines())
               if line[:1] in "+-"]
    tags = ("strain_at_zero_force", "strain_at_one_norm_force", "FmaxMuscleStrain",
            "FiberForceLengthCurve")
    assert changed and all(any(t in line for t in tags) for line in changed)
    inserted = written[written.index('name="tib_ant_r"'):]
    inserted = inserted[inserted.index("<FiberForceLengthCurve>"):]
    assert inserted.index("</FiberForceLengthCurve>") < inserted.index("</Millard2012EquilibriumMuscle>")


def _leg_csv(tmp_path, rows=None, header=None):
    """A user's CSV of the synthetic leg data, in degrees."""
    _, data = leg_data(count=36)
    header = header or (list(LEG_COORDINATES) + [f"moment_{c}" for c in LEG_COORDINATES])
    lines = [",".join(header)]
    for i in range(len(data)):
        cells = [repr(float(np.rad2deg(data.poses[c][i]))) for c in LEG_COORDINATES]
        cells += ["" if np.isnan(m) else repr(float(m)) for m in data.moments[i]]
        lines.append(",".join(cells))
    for line in rows or []:
        lines.append(line)
    path = tmp_path / "moments.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_the_command_writes_model_report_and_figures(tmp_path, capsys):
    from conftest import run_cli

    csv_path = _leg_csv(tmp_path)
    out, report, plots = tmp_path / "leg_cal.osim", tmp_path / "report.csv", tmp_path / "figures"
    code, stdout, stderr = run_cli(capsys, "calibrate", LEG, "--passive-moments", csv_path,
                                   "--degrees", "--rigid-tendon", "-o", out, "--report", report,
                                   "--plots", plots)
    assert code == 0, stderr
    assert "holdout" in stdout and "wrote" in stdout
    import pandas as pd

    table = pd.read_csv(report)
    muscles = table[table.what == "muscle"]
    assert len(muscles) == 7 * 2 + 6  # Millard: two strains; Thelen: FmaxMuscleStrain
    rmse = table[table.what == "rmse"].set_index(["name", "quantity"])
    assert rmse.loc[("all", "fit"), "after"] < 0.1 * rmse.loc[("all", "fit"), "before"]
    assert set(rmse.index.get_level_values(1)) == {"fit", "holdout"}
    assert sorted(p.name for p in plots.iterdir()) == sorted(
        f"passive_moment_{c}.png" for c in LEG_COORDINATES)
    assert read_model(out).muscles["soleus_r"].properties["FmaxMuscleStrain"] == pytest.approx(
        muscles[(muscles.name == "soleus_r")].after.iloc[0])
    # Not over existing outputs without --force.
    code, _, stderr = run_cli(capsys, "calibrate", LEG, "--passive-moments", csv_path, "--degrees",
                              "--rigid-tendon", "-o", out)
    assert code == 2 and stderr.count("\n") == 1


@pytest.mark.parametrize("case", ["alien", "no_moment", "non_finite", "outside_strict",
                                  "unsupported", "bundled_unknown"])
def test_bad_input_is_one_line_and_writes_nothing(case, tmp_path, capsys):
    from conftest import run_cli

    model = LEG
    extra = []
    if case == "alien":
        csv_path = _leg_csv(tmp_path, header=["hip_flexion_r", "wrist_flexion", "ankle_angle_r",
                                              "moment_hip_flexion_r", "moment_elbow", "moment_ankle_angle_r"])
        expected = "has no coordinate 'wrist_flexion', 'elbow'"
    elif case == "no_moment":
        csv_path = tmp_path / "m.csv"
        csv_path.write_text("knee_angle_r,hip_flexion_r\n-10,5\n")
        expected = "no moment column"
    elif case == "non_finite":
        csv_path = _leg_csv(tmp_path, rows=["-10,5,0,1e999,,"])
        expected = "moments.csv:38: column 'moment_hip_flexion_r' holds 1e999"
    elif case == "outside_strict":
        csv_path = _leg_csv(tmp_path, rows=["10,90,0,,5,"])
        extra = ["--strict"]
        expected = "1 of 37 poses are outside a coordinate's range"
    elif case == "unsupported":
        text = LEG.read_text().replace('<Thelen2003Muscle name="soleus_r"',
                                       '<Schutte1993Muscle_Deprecated name="soleus_r"')
        text = text.replace("</Thelen2003Muscle>\n\t\t\t\t<Millard2012EquilibriumMuscle name=\"tib_ant_r\"",
                            "</Schutte1993Muscle_Deprecated>\n\t\t\t\t<Millard2012EquilibriumMuscle name=\"tib_ant_r\"")
        model = tmp_path / "leg.osim"
        model.write_text(text)
        csv_path = _leg_csv(tmp_path)
        expected = "soleus_r is a Schutte1993Muscle_Deprecated, which has no fitted passive curve"
    else:
        csv_path = "silder2099"
        expected = "silder2099: no such file, nor a bundled data set"
    out, report = tmp_path / "out.osim", tmp_path / "report.csv"
    code, stdout, stderr = run_cli(capsys, "calibrate", model, "--passive-moments", csv_path,
                                   "--degrees", "--rigid-tendon", "-o", out, "--report", report,
                                   *extra)
    assert code == 2, stderr
    assert stderr.count("\n") == 1 and expected in stderr, stderr
    assert not out.exists() and not report.exists()


def test_outside_the_range_is_a_warning_that_counts(tmp_path, capsys):
    from conftest import run_cli

    csv_path = _leg_csv(tmp_path, rows=["10,90,0,,5,", "10,95,0,,6,"])
    code, _, stderr = run_cli(capsys, "calibrate", LEG, "--passive-moments", csv_path, "--degrees",
                              "--rigid-tendon", "-o", tmp_path / "out.osim")
    assert code == 0
    assert "warning:" in stderr and "2 of 38 poses are outside" in stderr


@pytest.mark.parametrize("rigid_tendon", [False, True])
def test_the_jacobian_is_the_derivative(rigid_tendon):
    """The analytic Jacobian (through the fiber-tendon balance) against central
    differences of the residuals, tendon slack lengths included."""
    from muscleopt.calibrate.fit import (CalibrationSettings, _Problem, parameters_of,
                                         start_value)
    from muscleopt.calibrate.passive import passive_geometry

    model, data = leg_data(count=24, rigid_tendon=rigid_tendon)
    geometry = passive_geometry(model, data.poses, data.moment_coordinates)
    settings = CalibrationSettings(rigid_tendon=rigid_tendon, fit_tendon_slack=True)
    parameters = {m: parameters_of(model.muscles[m], True) for m in geometry.muscles}
    start = {m: {p.tag: start_value(model.muscles[m], p) for p in parameters[m]}
             for m in geometry.muscles}
    problem = _Problem(model, geometry, data, np.arange(len(data)), geometry.muscles, parameters,
                       start, {}, settings)
    changes = np.random.default_rng(3).uniform(-0.02, 0.02, len(problem.units))
    values = problem.values(changes)
    forces, states = problem.evaluate(values)
    jacobian = problem.jacobian(changes, values, states)[:problem.count]
    step = 1e-5
    checked = 0
    for i in range(len(changes)):
        up, down = changes.copy(), changes.copy()
        up[i] += step
        down[i] -= step
        numeric = (problem.residuals(up, problem.evaluate(problem.values(up))[0])
                   - problem.residuals(down, problem.evaluate(problem.values(down))[0])
                   )[:problem.count] / (2 * step)
        scale = np.abs(numeric).max()
        if scale > 1e-3:
            checked += 1
            assert np.abs(jacobian[:, i] - numeric).max() < 1e-3 * scale, problem.units[i][:2]
    assert checked > len(changes) // 2
