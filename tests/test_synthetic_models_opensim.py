"""Model features the shared models never have, on a small synthetic model
(tests/synthetic_osim.py) against OpenSim 4.6 in a subprocess: products of
inertia on bodies turning about non-principal axes, a massless body that has
inertia, and a MovingPathPoint on a rotated offset frame (issue 28)."""
from __future__ import annotations

import numpy as np
import pytest

import synthetic_osim as synthetic
from conftest import opensim_or_skip
from muscleopt.io import read_osim
from muscleopt.kinematics.dynamics import body_inertia, build_dynamics, inverse_dynamics
from muscleopt.kinematics.skeleton import build_skeleton
from muscleopt.paths.moment_arms import moment_arms

FRAMES = 12


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """The model, random poses (speeds, accelerations) and OpenSim's answers there."""
    opensim_or_skip()
    folder = tmp_path_factory.mktemp("synthetic")
    path = synthetic.write_model(folder / "synthetic.osim")
    rng = np.random.default_rng(28)
    count = len(synthetic.COORDINATES)
    q = rng.uniform(-1.1, 1.1, (FRAMES, count))
    u = rng.uniform(-3.0, 3.0, (FRAMES, count))
    udot = rng.uniform(-30.0, 30.0, (FRAMES, count))
    model = read_osim(path)
    skeleton = build_skeleton(model)
    assert skeleton.coordinate_names == synthetic.COORDINATES
    return model, skeleton, q, u, udot, synthetic.opensim_kinematics(path, q, u, udot, folder)


def test_the_model_has_the_features_under_test(case):
    model, *_ = case
    for name in ("upper", "lower"):
        products = np.asarray(model.bodies[name].inertia)[3:]
        assert np.all(products != 0) and len(set(np.abs(products))) == 3
    link = model.bodies["link"]
    assert link.mass == 0 and np.any(np.asarray(link.inertia) != 0)
    # OpenSim's Body: a massless body has no inertia, whatever the file says.
    np.testing.assert_array_equal(body_inertia(link), np.zeros((3, 3)))
    [moving] = [p for p in model.muscles["flexor"].path if p.kind == "moving"]
    assert moving.frame.body == "lower"
    assert not np.allclose(moving.frame.offset.rotation, np.eye(3))


def test_inverse_dynamics_with_products_of_inertia_and_a_massless_body_equal_opensim(case):
    """Accelerations up to 30 rad/s^2 about axes off the bodies' principal ones:
    every product of inertia enters; the massless link's inertia does not."""
    _, skeleton, q, u, udot, opensim = case
    ours = inverse_dynamics(build_dynamics(skeleton), q, u, udot).values
    theirs = opensim["tau"]
    assert np.abs(theirs).max() > 1.0
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-8)


def test_lengths_and_moment_arms_over_a_moving_point_on_a_rotated_frame_equal_opensim(case):
    _, skeleton, q, _, _, opensim = case
    arms = moment_arms(skeleton, q)
    assert list(arms.muscles) == list(opensim["muscles"])
    np.testing.assert_allclose(arms.lengths, opensim["lengths"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(arms.values, opensim["arms"], rtol=0, atol=1e-9)
    # The moving point's muscle has a moment arm about the elbow it follows.
    flexor = list(opensim["muscles"]).index("flexor")
    assert np.abs(opensim["arms"][:, flexor, 1]).min() > 1e-3
