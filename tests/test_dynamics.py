"""Generalized forces of external wrenches (J^T w by virtual work) against
Pinocchio's own RNEA with external forces."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from conftest import shared_model
from muscleopt.io import read_osim
from muscleopt.kinematics.dynamics import (_coordinate_forces, _euler_rate_maps, build_dynamics,
                                           wrench_generalized_forces)
from muscleopt.kinematics.skeleton import (axis_slopes, build_skeleton, configurations,
                                           coordinate_values)
from muscleopt.paths.moment_arms import independent_coordinates

SAMPLE = Path(__file__).resolve().parents[1] / "sample_models" / "leg_reference.osim"


def random_poses(path, count, rng):
    """The model's skeleton, its dynamics and ``count`` uniform random poses
    over the independent coordinates' ranges."""
    model = read_osim(path)
    skeleton = build_skeleton(model)
    given = {c: rng.uniform(*model.coordinates[c].range, count)
             for c in independent_coordinates(skeleton)}
    return skeleton, build_dynamics(skeleton), coordinate_values(skeleton, given, count)


@pytest.mark.parametrize("where", ["sample", "gait2392_thelen2003muscle.osim"])
def test_wrench_generalized_forces_equal_pinocchio_rnea_with_external_forces(where):
    path = SAMPLE if where == "sample" else shared_model("opensim-models/" + where)
    rng = np.random.default_rng(11)
    count = 12
    skeleton, dynamics, coordinates = random_poses(path, count, rng)
    njoints = skeleton.pin_model.njoints
    wrenches = rng.normal(scale=50.0, size=(count, njoints, 6))
    wrenches[:, 0] = 0.0
    wrenches[:, rng.random(njoints) < 0.3] = 0.0  # some joints unloaded
    ours = wrench_generalized_forces(dynamics, coordinates, wrenches).values
    q = configurations(skeleton, coordinates)
    data = dynamics.pin_model.createData()
    zero = np.zeros(skeleton.nq)
    axis = np.empty_like(q)
    for p in range(count):
        fext = pin.StdVec_Force()
        for wrench in wrenches[p]:
            fext.append(pin.Force(wrench[:3], wrench[3:]))
        axis[p] = (pin.rnea(dynamics.pin_model, data, q[p], zero, zero)
                   - pin.rnea(dynamics.pin_model, data, q[p], zero, zero, fext))
    expected = _coordinate_forces(skeleton, axis_slopes(skeleton, coordinates),
                                  _euler_rate_maps(skeleton, coordinates), axis)
    assert np.abs(expected).max() > 10.0
    np.testing.assert_allclose(ours, expected, rtol=0, atol=1e-9 * np.abs(expected).max())


def test_wrench_generalized_forces_of_several_sets_at_once_are_each_sets():
    """A leading axis of wrench sets (one per actuator) gives each set's
    generalized forces, as one call per set does."""
    rng = np.random.default_rng(5)
    count = 8
    skeleton, dynamics, coordinates = random_poses(SAMPLE, count, rng)
    sets = rng.normal(scale=20.0, size=(3, count, skeleton.pin_model.njoints, 6))
    sets[:, :, 0] = 0.0
    sets[0, :, 3:] = 0.0  # the sets load different joints
    together = wrench_generalized_forces(dynamics, coordinates, sets).values
    assert together.shape == (3, count, len(skeleton.coordinate_names))
    for k in range(3):
        alone = wrench_generalized_forces(dynamics, coordinates, sets[k]).values
        assert np.abs(alone).max() > 1.0
        np.testing.assert_allclose(together[k], alone, rtol=0, atol=1e-12 * np.abs(alone).max())
