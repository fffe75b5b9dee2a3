"""Maximum isometric force of the subject (muscleopt.mapping.force): values
computed by hand for each method, the direction of every change, the file
changed in exactly three values per optimized muscle, OpenSim reading them."""
from __future__ import annotations

import json
import math
import re
from dataclasses import replace

import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st

from conftest import SAMPLE_MODELS, opensim_or_skip, shared_model
from muscleopt.cli import entry
from muscleopt.io.models import read_model
from muscleopt.mapping.force import (ForceSettings, MissingSettingError, mass_scaled_force,
                                     muscle_volume, scale_forces, total_muscle_volume,
                                     volume_scaled_force)
from muscleopt.mapping.scale import SKIPPED, scale
from muscleopt.mapping.settings import SettingError

LEG_REFERENCE = SAMPLE_MODELS / "leg_reference.osim"
LEG_TARGET = SAMPLE_MODELS / "leg_target.osim"
ARM_REFERENCE = SAMPLE_MODELS / "arm_reference.urdf"
ARM_TARGET = SAMPLE_MODELS / "arm_target.urdf"
GAIT = "opensim-models/gait10dof18musc.osim"
SUBJECT = "opensim-models/gait10dof18musc_subject01.osim"
TAGS = ("optimal_fiber_length", "tendon_slack_length", "max_isometric_force")

VOLUME = ForceSettings("volume", height=1.8, mass=80, reference_height=1.7, reference_mass=75)
MASS = ForceSettings("mass", mass=80, reference_mass=75)
# By hand: 47.05 * 1.8 * 80 + 1289.6 = 6775.2 + 1289.6; 47.05 * 1.7 * 75 + 1289.6 = 5998.875 + 1289.6
V_SUBJECT, V_REFERENCE = 8064.8, 7288.475


@pytest.fixture(scope="module")
def leg():
    return scale(LEG_REFERENCE, LEG_TARGET, n_eval=4)


# -- the formulas ------------------------------------------------------------------------

def test_the_peers_case_gets_the_volume_ratio_the_right_way_up():
    # mrrezaie/muscleOptimizer's addbrev_r: V_ref / V_subject = 1.1145; it wrote 635.25 N.
    # 625.82 / 1.1145 = 561.5253 N; x 0.1031 / 0.11320 = 0.9107774 -> 511.4246 N.
    force = volume_scaled_force(625.82, 0.1031, 0.11320, 1 / 1.1145)
    assert force == pytest.approx(511.4246, abs=1e-4)
    assert force != pytest.approx(635.25, abs=1)


def test_total_volume_and_muscle_volume_by_hand():
    assert total_muscle_volume(1.8, 80) == pytest.approx(V_SUBJECT, abs=1e-9)
    assert total_muscle_volume(1.7, 75) == pytest.approx(V_REFERENCE, abs=1e-9)
    # 600 N at 60 N/cm^2 is 10 cm^2; times l_o = 12 cm: 120 cm^3.
    assert muscle_volume(600, 0.12, 60) == pytest.approx(120.0, rel=1e-15)
    # (16/15)^(2/3) = 1.04396...: 1365 N -> 1425.0118 N
    assert mass_scaled_force(1365, 80, 75) == pytest.approx(1425.0118, abs=1e-4)
    assert VOLUME.ratio() == pytest.approx(V_SUBJECT / V_REFERENCE, rel=1e-15)
    assert MASS.ratio() == pytest.approx((80 / 75) ** (2 / 3), rel=1e-15)
    assert ForceSettings().ratio() == 1.0


@settings(max_examples=200, deadline=None)
@given(height=st.floats(0.5, 2.5), mass=st.floats(10, 200), extra=st.floats(1e-6, 1.0),
       force=st.floats(1, 1e4), length=st.floats(0.01, 0.5))
def test_a_heavier_or_taller_subject_never_gets_a_smaller_force(height, mass, extra, force, length):
    reference = total_muscle_volume(1.75, 75)
    base = volume_scaled_force(force, length, length, total_muscle_volume(height, mass) / reference)
    taller = volume_scaled_force(force, length, length,
                                 total_muscle_volume(height * (1 + extra), mass) / reference)
    heavier = volume_scaled_force(force, length, length,
                                  total_muscle_volume(height, mass * (1 + extra)) / reference)
    assert taller >= base and heavier >= base
    # The total volume itself grows with each (so the ratio's sign cannot hide a wrong slope).
    volume = total_muscle_volume(height, mass)
    assert 0 < volume < total_muscle_volume(height * (1 + extra), mass)
    assert volume < total_muscle_volume(height, mass * (1 + extra))
    assert mass_scaled_force(force, mass * (1 + extra), 75) >= mass_scaled_force(force, mass, 75)


@settings(max_examples=200, deadline=None)
@given(force=st.floats(1, 1e4), reference_length=st.floats(0.01, 0.5),
       length=st.floats(0.01, 0.5), longer=st.floats(1e-6, 1.0), ratio=st.floats(0.2, 5))
def test_a_longer_fiber_at_equal_volume_gives_a_smaller_force(force, reference_length, length,
                                                               longer, ratio):
    short = volume_scaled_force(force, reference_length, length, ratio)
    long = volume_scaled_force(force, reference_length, length * (1 + longer), ratio)
    assert long < short
    # ... and the volume F l_o / sigma stays the reference's times the ratio.
    assert muscle_volume(long, length * (1 + longer)) == pytest.approx(
        muscle_volume(force, reference_length) * ratio, rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(height=st.floats(0.5, 2.5), mass=st.floats(10, 200), force=st.floats(1, 1e4),
       length=st.floats(0.01, 0.5))
def test_subject_equal_to_reference_and_unchanged_fiber_keep_the_force_exactly(height, mass,
                                                                                force, length):
    same = ForceSettings("volume", height=height, mass=mass, reference_height=height,
                         reference_mass=mass)
    assert volume_scaled_force(force, length, length, same.ratio()) == force
    assert mass_scaled_force(force, mass, mass) == force


# -- settings ----------------------------------------------------------------------------

@pytest.mark.parametrize("values, field", [
    (dict(method="volumes"), "method"),
    (dict(method="mass", mass=-80, reference_mass=75), "mass"),
    (dict(method="mass", mass=80, reference_mass=math.nan), "reference_mass"),
    (dict(method="volume", height=0, mass=80, reference_height=1.7, reference_mass=75), "height"),
    (dict(specific_tension=0), "specific_tension"),
    (dict(specific_tension=True), "specific_tension"),
])
def test_invalid_force_settings_name_their_field(values, field):
    with pytest.raises(SettingError) as raised:
        ForceSettings(**values)
    assert raised.value.field == field and str(raised.value).startswith(f"{field} must be ")


@pytest.mark.parametrize("values, field", [
    (dict(method="volume", mass=80, reference_height=1.7, reference_mass=75), "height"),
    (dict(method="volume", height=1.8, mass=80, reference_mass=75), "reference_height"),
    (dict(method="mass", mass=80), "reference_mass"),
    (dict(method="mass", reference_mass=75, height=1.8), "mass"),
])
def test_a_missing_value_names_the_method_that_needs_it(values, field):
    with pytest.raises(MissingSettingError) as raised:
        ForceSettings(**values)
    assert raised.value.field == field
    assert str(raised.value).startswith(f"{field} is required by force scaling "
                                        f"{values['method']!r}")


def test_the_method_none_needs_nothing_and_normalizes_numbers():
    assert not ForceSettings().enabled and ForceSettings().specific_tension == 60.0
    normalized = ForceSettings("mass", mass=80, reference_mass=75)
    assert isinstance(normalized.mass, float) and normalized.enabled


# -- on the sample models (always run) ---------------------------------------------------

def test_volume_method_on_the_leg_by_hand(leg):
    result = scale_forces(leg, VOLUME)
    glut = result.forces.of("glut_med_r")
    new_length = result.parameters()["glut_med_r"]["optimal_fiber_length"]
    # reference: F = 1365 N, l_o = 0.067 m
    assert glut.max_isometric_force == pytest.approx(
        1365 * (V_SUBJECT / V_REFERENCE) * (0.067 / new_length), rel=1e-12)
    assert 0.0700 < new_length < 0.0702 and 1443 < glut.max_isometric_force < 1445
    # V = F l_o / sigma: the reference's 1365 / 60 * 6.7 = 152.425 cm^3, times the ratio.
    assert glut.volume == pytest.approx(152.425 * V_SUBJECT / V_REFERENCE, rel=1e-12)
    assert glut.volume_before == pytest.approx(152.425, rel=1e-12)
    assert result.parameters()["glut_med_r"]["max_isometric_force"] == glut.max_isometric_force
    assert result.optimized_model().muscles["glut_med_r"].max_isometric_force == \
        glut.max_isometric_force
    frame = result.report().set_index("muscle")
    row = frame.loc["glut_med_r"]
    assert row.force_scaling == "volume" and row.max_isometric_force_before == 1365
    assert row.max_isometric_force_change_percent == pytest.approx(
        100 * (glut.max_isometric_force / 1365 - 1), rel=1e-12)
    assert row.muscle_volume_cm3 == pytest.approx(glut.volume, rel=1e-15)
    assert set(frame.force_scaling) == {"volume"}


def test_mass_method_on_the_leg_by_hand(leg):
    result = scale_forces(leg, MASS)
    assert result.forces.of("glut_med_r").max_isometric_force == pytest.approx(1425.0118, abs=1e-4)
    # soleus_r: 3549 N in the reference; (16/15)^(2/3) = 1.0439647 -> 3705.03 N
    assert result.forces.of("soleus_r").max_isometric_force == pytest.approx(
        3549 * 1.0439647, rel=1e-7)


def test_without_force_scaling_nothing_changes(leg):
    # No force scaling, or the method none: the two values only, forces as they were.
    for result in (leg, scale_forces(leg, ForceSettings(specific_tension=50))):
        assert all("max_isometric_force" not in v for v in result.parameters().values())
        frame = result.report()
        assert (frame.max_isometric_force == frame.max_isometric_force_before).all()
        assert set(frame.force_scaling) == {"none"}
    assert scale_forces(leg, ForceSettings()).model_bytes() == leg.model_bytes()
    frame = scale_forces(leg, ForceSettings(specific_tension=50)).report().set_index("muscle")
    assert frame.loc["glut_med_r"].muscle_volume_before_cm3 == pytest.approx(1365 / 50 * 6.7)


def test_skipped_muscles_keep_their_force_and_the_report_says_so(leg):
    muscles = tuple(replace(m, status=SKIPPED, reason="for this test", fit=None)
                    if m.muscle == "soleus_r" else m for m in leg.muscles)
    result = scale_forces(replace(leg, muscles=muscles), MASS)
    soleus = result.forces.of("soleus_r")
    assert soleus.status == "unchanged" and soleus.max_isometric_force == 3549
    assert "soleus_r" not in result.parameters()
    row = result.report().set_index("muscle").loc["soleus_r"]
    assert row.force_scaling == "none" and row.max_isometric_force == 3549
    assert "max_isometric_force kept: the muscle was skipped by the mapping" in row.warnings


def test_forces_come_from_the_reference_and_a_different_target_force_is_said(leg):
    # A target whose glut_med_r already had another force: the scaling starts from the
    # reference's 1365 N (its l_o and F belong together), and the report says what it replaced.
    muscles = dict(leg.target.muscles)
    muscles["glut_med_r"] = replace(muscles["glut_med_r"], max_isometric_force=2000.0)
    result = scale_forces(replace(leg, target=replace(leg.target, muscles=muscles)), MASS)
    glut = result.forces.of("glut_med_r")
    assert glut.max_isometric_force == pytest.approx(1425.0118, abs=1e-4)
    assert glut.max_isometric_force_before == 2000.0
    row = result.report().set_index("muscle").loc["glut_med_r"]
    assert "scaled from the reference's 1365 N; the target had 2000 N" in row.warnings
    assert row.max_isometric_force_change_percent == pytest.approx(100 * (1425.0118 / 2000 - 1),
                                                                   abs=1e-5)


def test_the_volume_method_starts_from_the_references_force_and_fiber(leg):
    """A target whose glut_med_r has another F_o and l_o before: the volume
    method scales the reference's F_o and l_o (1365 N, 0.067 m), not the
    target's, as the mass method does."""
    muscles = dict(leg.target.muscles)
    muscles["glut_med_r"] = replace(muscles["glut_med_r"], max_isometric_force=2000.0,
                                    optimal_fiber_length=0.09)
    target = replace(leg.target, muscles=muscles)
    entries = tuple(replace(m, target_optimal_fiber_length_before=0.09)
                    if m.muscle == "glut_med_r" else m for m in leg.muscles)
    result = scale_forces(replace(leg, target=target, muscles=entries), VOLUME)
    glut = result.forces.of("glut_med_r")
    new_length = result.parameters()["glut_med_r"]["optimal_fiber_length"]
    assert glut.max_isometric_force == pytest.approx(
        1365 * (V_SUBJECT / V_REFERENCE) * (0.067 / new_length), rel=1e-12)
    assert glut.max_isometric_force_before == 2000.0
    assert glut.volume_before == pytest.approx(2000 / 60 * 9.0, rel=1e-12)


def _expected_bytes(data: bytes, values) -> bytes:
    """``data`` with, in each muscle's element, the text of each named child
    replaced: an edit made independently of muscleopt's writer."""
    for muscle, tags in values.items():
        start = re.search(rb'<(\w+) name="' + muscle.encode() + rb'">', data)
        end = data.index(b"</" + start.group(1) + b">", start.end())
        block = data[start.end():end]
        for tag, value in tags.items():
            block, count = re.subn(rb"<" + tag.encode() + rb">[^<]*</" + tag.encode() + rb">",
                                   f"<{tag}>{value!r}</{tag}>".encode(), block, count=1)
            assert count == 1
        data = data[:start.end()] + block + data[end:]
    return data


@pytest.mark.parametrize("reference, target", [(LEG_REFERENCE, LEG_TARGET),
                                               (ARM_REFERENCE, ARM_TARGET)], ids=["osim", "urdf"])
def test_written_file_differs_only_in_three_values_per_muscle(reference, target):
    result = scale_forces(scale(reference, target, n_eval=3), VOLUME)
    values = result.parameters()
    assert values and all(set(v) == set(TAGS) for v in values.values())
    assert len(values) == len(result.optimized) == len(read_model(target).muscles)
    written = result.model_bytes()
    assert written == _expected_bytes(target.read_bytes(), values)
    assert written != target.read_bytes()


def test_opensim_reads_the_written_forces(tmp_path, leg):
    opensim = opensim_or_skip()
    result = scale_forces(leg, VOLUME)
    path = tmp_path / "leg_forces.osim"
    path.write_bytes(result.model_bytes())
    model = opensim.Model(str(path))
    muscles = model.getMuscles()
    for entry_ in result.forces.scaled:
        muscle = muscles.get(entry_.muscle)
        assert muscle.getMaxIsometricForce() == entry_.max_isometric_force
        assert muscle.getOptimalFiberLength() == \
            result.parameters()[entry_.muscle]["optimal_fiber_length"]
    assert len(result.forces.scaled) == 13


# -- on a real pair (skips without ../shared) --------------------------------------------

def test_gait10dof18musc_onto_subject01_by_hand(tmp_path):
    reference, target = shared_model(GAIT), shared_model(SUBJECT)
    fitted = scale(reference, target, n_eval=4)
    # The generic model's bodies weigh 75.1646 kg, subject01's 72.6 kg; heights as stated here.
    by_mass = scale_forces(fitted, ForceSettings("mass", mass=72.6, reference_mass=75.1646))
    # (72.6 / 75.1646)^(2/3) = 0.965880^(2/3) = 0.977122: hamstrings 2700 N -> 2638.2297 N
    assert by_mass.forces.of("hamstrings_r").max_isometric_force == pytest.approx(2638.2297,
                                                                                  abs=1e-4)
    by_volume = scale_forces(fitted, ForceSettings("volume", height=1.75, mass=72.6,
                                                   reference_height=1.80, reference_mass=75.1646))
    # 47.05 * 1.75 * 72.6 + 1289.6 = 7267.3025; 47.05 * 1.80 * 75.1646 + 1289.6 = 7655.289974
    length = by_volume.parameters()["hamstrings_r"]["optimal_fiber_length"]
    assert by_volume.forces.of("hamstrings_r").max_isometric_force == pytest.approx(
        2700 * (7267.3025 / 7655.289974) * (0.109 / length), rel=1e-9)
    # l_o grew (0.109 -> 0.1104 m), so the force falls more than the volume ratio 0.9493.
    assert 0.110 < length < 0.111
    assert by_volume.forces.of("hamstrings_r").max_isometric_force < 2700 * 0.9493
    written = by_volume.model_bytes()
    assert written == _expected_bytes(target.read_bytes(), by_volume.parameters())
    opensim = opensim_or_skip()
    path = tmp_path / "subject01_forces.osim"
    path.write_bytes(written)
    model = opensim.Model(str(path))  # kept: its muscles die with it
    muscles = model.getMuscles()
    for entry_ in by_volume.forces.scaled:
        assert muscles.get(entry_.muscle).getMaxIsometricForce() == entry_.max_isometric_force
    assert len(by_volume.forces.scaled) == 18


def test_cli_scale_with_force_scaling(tmp_path, capsys):
    output, report = tmp_path / "out.osim", tmp_path / "report.csv"
    code = entry(["scale", str(LEG_REFERENCE), str(LEG_TARGET), "-o", str(output), "--report",
                  str(report), "--n-eval", "3", "--force-scaling", "volume", "--height", "1.8",
                  "--mass", "80", "--reference-height", "1.7", "--reference-mass", "75"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "maximum isometric force scaled by volume" in captured.out
    frame = pd.read_csv(report).set_index("muscle")
    written = read_model(output).muscles["glut_med_r"]
    assert written.max_isometric_force == pytest.approx(
        1365 * (V_SUBJECT / V_REFERENCE) * (0.067 / written.optimal_fiber_length), rel=1e-12)
    assert frame.loc["glut_med_r"].max_isometric_force == pytest.approx(
        written.max_isometric_force, rel=1e-12)
    json_report = tmp_path / "report.json"
    code = entry(["scale", str(LEG_REFERENCE), str(LEG_TARGET), "-o", str(output), "--force",
                  "--report", str(json_report), "--n-eval", "3", "--force-scaling", "mass",
                  "--mass", "80", "--reference-mass", "75", "--specific-tension", "55"])
    assert code == 0, capsys.readouterr().err
    document = json.loads(json_report.read_text())
    assert document["force_settings"] == {"method": "mass", "height": None, "mass": 80.0,
                                          "reference_height": None, "reference_mass": 75.0,
                                          "specific_tension": 55.0}
    glut = next(m for m in document["muscles"] if m["muscle"] == "glut_med_r")
    assert glut["max_isometric_force"] == pytest.approx(1425.0118, abs=1e-4)
    assert glut["muscle_volume_cm3"] == pytest.approx(
        1425.0118 / 55 * 100 * glut["optimal_fiber_length"], rel=1e-6)


@pytest.mark.parametrize("args, message", [
    (["--force-scaling", "volume", "--height", "1.8", "--mass", "80"],
     "--reference-height is required by --force-scaling volume (the height of the reference "
     "model's subject, m)"),
    (["--force-scaling", "mass", "--mass", "80"],
     "--reference-mass is required by --force-scaling mass"),
    (["--mass", "80"], "--mass has no effect with --force-scaling none"),
    (["--force-scaling", "mass", "--mass", "80", "--reference-mass", "75", "--height", "2"],
     "--height has no effect with --force-scaling mass"),
    (["--force-scaling", "mass", "--mass", "0", "--reference-mass", "75"],
     "--mass must be a positive, finite number (kg), got 0.0"),
    (["--specific-tension", "-1"], "--specific-tension must be a positive, finite number"),
    (["--force-scaling", "weight"], "Invalid value for '--force-scaling'"),
])
def test_cli_force_errors_are_one_line_and_exit_2(tmp_path, capsys, args, message):
    output = tmp_path / "out.osim"
    code = entry(["scale", str(LEG_REFERENCE), str(LEG_TARGET), "-o", str(output)] + args)
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not output.exists()
