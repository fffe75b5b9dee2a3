"""The Pinocchio model built from a description, and our vectorized forward
kinematics, agree with pinocchio.forwardKinematics."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from conftest import SHARED_PARAMS
from opensim_poses import random_independent_values
from muscleopt.io import read_osim
from muscleopt.kinematics.skeleton import (body_placements, build_skeleton, configurations,
                                           coordinate_values)


@pytest.mark.parametrize("path", SHARED_PARAMS)
def test_vectorized_kinematics_equal_pinocchio(path, rng):
    model = read_osim(path)
    skeleton = build_skeleton(model)
    count = 20
    coordinates = coordinate_values(skeleton, random_independent_values(model, rng, count), count)
    q = configurations(skeleton, coordinates)
    placements = body_placements(skeleton, q)
    data = skeleton.pin_model.createData()
    for i in range(count):
        pin.forwardKinematics(skeleton.pin_model, data, q[i])
        pin.updateFramePlacements(skeleton.pin_model, data)
        for frame_id, frame in enumerate(skeleton.pin_model.frames):
            if frame.type != pin.FrameType.BODY:
                continue
            rotation, translation = placements[frame.name]
            np.testing.assert_allclose(rotation[i], data.oMf[frame_id].rotation, atol=1e-12)
            np.testing.assert_allclose(translation[i], data.oMf[frame_id].translation, atol=1e-12)


def test_every_moving_axis_is_one_pinocchio_joint():
    from conftest import shared_model
    model = read_osim(shared_model("opensim-models/gait10dof18musc.osim"))
    skeleton = build_skeleton(model)
    moving = sum(1 for joint in model.joints for axis in (*joint.rotations, *joint.translations)
                 if not axis.function.is_constant())
    assert skeleton.pin_model.nq == moving == skeleton.pin_model.njoints - 1
    # The knee's translations are splines of knee_angle: three axes of one coordinate.
    knee = [d for d in skeleton.drivers if d.coordinate == "knee_angle_r"]
    assert len(knee) == 3


def test_coupled_coordinate_follows_its_coupler():
    from conftest import shared_model
    model = read_osim(shared_model("opensim-models/leg6dof9musc.osim"))
    skeleton = build_skeleton(model)
    coupler = model.couplers[0]
    independent = model.coordinates[coupler.independents[0]]
    values = np.linspace(*independent.range, 7)
    coordinates = coordinate_values(skeleton, {independent.name: values}, 7)
    column = skeleton.coordinate_names.index(coupler.dependent)
    np.testing.assert_allclose(coordinates[:, column], coupler.function(values))
    assert np.ptp(coordinates[:, column]) > 0
