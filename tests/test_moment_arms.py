"""Moment arms in `muscleopt sample --moment-arms` and the library's shape rules."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from conftest import opensim_or_skip, shared_model
from muscleopt.cli import entry
from muscleopt.io import read_osim
from muscleopt.kinematics.skeleton import build_skeleton, coordinate_values
from muscleopt.paths.length import musculotendon_lengths
from muscleopt.paths.moment_arms import independent_coordinates, moment_arms

GAIT = "opensim-models/gait10dof18musc.osim"


def test_sample_adds_moment_arm_columns_equal_to_opensim(tmp_path, capsys):
    path = shared_model(GAIT)
    poses = tmp_path / "poses.csv"
    poses.write_text("knee_angle_r,hip_flexion_r,ankle_angle_r\n-0.5,0.2,0.1\n-1.0,0.4,-0.2\n")
    output = tmp_path / "lengths.csv"
    code = entry(["sample", str(path), "--poses", str(poses), "-o", str(output),
                  "--moment-arms"])
    assert code == 0, capsys.readouterr().err
    table = pd.read_csv(output)
    model = read_osim(path)
    names = independent_coordinates(build_skeleton(model))
    assert [c for c in table.columns if c.startswith("moment_arm_")] == \
        [f"moment_arm_{n}" for n in names]
    hamstrings = table[table.muscle == "hamstrings_r"]
    assert np.all(hamstrings.moment_arm_ankle_angle_r == 0.0)  # does not cross the ankle
    assert np.all(hamstrings.moment_arm_knee_angle_l == 0.0)
    opensim = opensim_or_skip()
    osim_model = opensim.Model(str(path))
    state = osim_model.initSystem()
    coordinates = osim_model.getCoordinateSet()
    for i, (knee, hip, ankle) in enumerate([(-0.5, 0.2, 0.1), (-1.0, 0.4, -0.2)]):
        for name, value in (("knee_angle_r", knee), ("hip_flexion_r", hip),
                            ("ankle_angle_r", ankle)):
            coordinates.get(name).setValue(state, value, False)
        osim_model.realizePosition(state)
        for muscle in ("vasti_r", "hamstrings_r", "gastroc_r"):
            row = table[(table.muscle == muscle) & (table.pose == i)]
            for name in ("knee_angle_r", "hip_flexion_r", "ankle_angle_r"):
                expected = osim_model.getMuscles().get(muscle).computeMomentArm(
                    state, coordinates.get(name))
                assert row[f"moment_arm_{name}"].item() == pytest.approx(expected, abs=1e-9)


def test_moment_arms_chunk_and_reject_dependent_coordinates(rng):
    model = read_osim(shared_model("MuscleParamOptimizer-tests/gait2392_simbody.osim"))
    skeleton = build_skeleton(model)
    coordinates = coordinate_values(skeleton, {"knee_angle_r": rng.uniform(-1.5, 0, 300)}, 300)
    whole = moment_arms(skeleton, coordinates, ["vas_int_r", "bifemsh_r"])
    assert whole.values.shape == (300, 2, len(whole.coordinates))
    halves = np.concatenate([moment_arms(skeleton, coordinates[:150], whole.muscles).values,
                             moment_arms(skeleton, coordinates[150:], whole.muscles).values])
    np.testing.assert_array_equal(whole.values, halves)
    knee = whole.coordinates.index("knee_angle_r")
    assert np.all(whole.values[:, 0, knee] > 0.01)  # the vasti extend the knee


def test_moment_arms_reject_dependent_coordinates():
    model = read_osim(shared_model("opensim-models/Rajagopal2016.osim"))
    skeleton = build_skeleton(model)
    assert model.couplers
    dependent = model.couplers[0].dependent
    assert dependent not in independent_coordinates(skeleton)
    with pytest.raises(ValueError, match="dependent"):
        moment_arms(skeleton, coordinate_values(skeleton), about=[dependent])


@pytest.mark.parametrize("name", ["arm26.osim", "leg6dof9musc.osim"])
def test_moment_arms_carry_the_musculotendon_lengths_of_their_poses(name):
    """The lengths MomentArms reports (from the paths the moment arms are
    taken along) are musculotendon_lengths' at the same poses, bit for bit,
    wrapping and couplers included, and for muscles about no given
    coordinate too."""
    model = read_osim(shared_model("opensim-models/" + name))
    skeleton = build_skeleton(model)
    rng = np.random.default_rng(7)
    independent = independent_coordinates(skeleton)
    given = {c: rng.uniform(*model.coordinates[c].range, 40) for c in independent}
    coordinates = coordinate_values(skeleton, given, 40)
    names = tuple(model.muscles)
    lengths = musculotendon_lengths(skeleton, coordinates, names)
    for about in (None, independent[-1:]):
        arms = moment_arms(skeleton, coordinates, names, about)
        assert arms.lengths.shape == (40, len(names))
        for m, name in enumerate(names):
            np.testing.assert_array_equal(arms.lengths[:, m], lengths[name])
