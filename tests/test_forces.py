"""Muscle force sharing against OpenSim 4.6's StaticOptimization on the
arm26 motion (issue 13, item 4)."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import shared_model
from muscleopt.forces.sharing import muscle_capacities, share_forces, thelen_force_velocity
from muscleopt.io import read_osim
from muscleopt.io.motion import read_motion
from muscleopt.kinematics.dynamics import build_dynamics, inverse_dynamics
from muscleopt.kinematics.motion import coordinate_trajectories
from muscleopt.kinematics.skeleton import build_skeleton

FOLDER = "opensim-static-optimization/"


@pytest.fixture(scope="module")
def arm26():
    """Capacities and inverse-dynamics moments over the setup's window
    (0.25-0.75 s, coordinates low-passed at 6 Hz)."""
    model = read_osim(shared_model("opensim-models/arm26.osim"))
    skeleton = build_skeleton(model)
    trajectories = coordinate_trajectories(
        model, read_motion(shared_model(FOLDER + "arm26_InverseKinematics.mot")), 6.0, 0.25, 0.75)
    capacities = muscle_capacities(skeleton, trajectories)
    order = [trajectories.coordinates.index(c) for c in skeleton.coordinate_names]
    moments = inverse_dynamics(build_dynamics(skeleton), trajectories.values[:, order],
                               trajectories.speeds[:, order], trajectories.accelerations[:, order])
    return capacities, np.column_stack([moments.of(c) for c in capacities.coordinates])


def opensim_result(name, muscles):
    activation = read_motion(shared_model(FOLDER + f"{name}_StaticOptimization_activation.sto"))
    force = read_motion(shared_model(FOLDER + f"{name}_StaticOptimization_force.sto"))
    return (activation.time, np.column_stack([activation.column(m) for m in muscles]),
            np.column_stack([force.column(m) for m in muscles]))


def test_force_per_activation_equals_opensim(arm26):
    """OpenSim reports force = a * F1 with F1 from
    calcInextensibleTendonActiveFiberForce(s, 1): its force / activation is
    our F1 to round-off at every frame and muscle (fiber length, velocity,
    Thelen's f_L and f_V, pennation all enter it)."""
    capacities, _ = arm26
    time, activations, forces = opensim_result("arm26", capacities.muscles)
    np.testing.assert_allclose(capacities.time, time, rtol=0, atol=1e-12)
    assert capacities.coordinates == ("r_shoulder_elev", "r_elbow_flex")
    ratio = forces / activations / capacities.force_per_activation
    print(f"max |F_OpenSim / (a_OpenSim F1) - 1| = {np.abs(ratio - 1).max():.1e}")
    assert np.abs(ratio - 1).max() < 1e-9


def test_activation_squared_equals_opensim(arm26):
    capacities, moments = arm26
    result = share_forces(capacities, moments, "activation-squared")
    time, activations, forces = opensim_result("arm26", capacities.muscles)
    assert result.feasible.all() and set(result.status) == {"optimal"}
    activation_error = np.abs(result.activations - activations).max()
    force_error = np.abs(result.forces - forces).max()
    print(f"p = 2: max |a - a_OpenSim| = {activation_error:.1e}, "
          f"max |F - F_OpenSim| = {force_error:.2f} N")
    assert activation_error < 0.005 and force_error < 2.0  # issue: 0.025 and 4 N
    matrix = capacities.moment_matrix()
    produced = np.einsum("fcm,fm->fc", matrix, result.activations)
    assert np.abs(produced - moments).max() < 1e-9
    # Where we differ, OpenSim's interior-point answer (which meets the same
    # moments) has the larger objective: the gap is its stopping tolerance.
    opensim_produced = np.einsum("fcm,fm->fc", matrix, activations)
    assert np.abs(opensim_produced - moments).max() < 1e-5  # 4.7e-7 measured
    assert np.all((result.activations ** 2).sum(1) <= (activations ** 2).sum(1) + 1e-12)
    # Exactness, by the KKT conditions of min |a|^2 / 2: the free activations
    # are A_free^T lambda, and a muscle at its lower bound would not gain from
    # leaving it (a_i - (A^T lambda)_i >= 0).
    low = capacities.minimum_activation
    for f in range(len(moments)):
        a = result.activations[f]
        free = (a > low + 1e-9) & (a < capacities.maximum_activation - 1e-9)
        multipliers, *_ = np.linalg.lstsq(matrix[f][:, free].T, a[free], rcond=None)
        stationarity = a - matrix[f].T @ multipliers
        assert np.abs(stationarity[free]).max() < 1e-10, f
        assert np.all(stationarity[~free & (a <= low + 1e-9)] >= -1e-10), f


def test_activation_lp_equals_opensim_p1(arm26):
    capacities, moments = arm26
    result = share_forces(capacities, moments, "activation")
    _, activations, _ = opensim_result("arm26_p1", capacities.muscles)
    assert result.feasible.all() and set(result.status) == {"optimal"}
    produced = np.einsum("fcm,fm->fc", capacities.moment_matrix(), result.activations)
    assert np.abs(produced - moments).max() < 1e-6
    excess = result.activations.sum(1) - activations.sum(1)
    print(f"p = 1: max (sum a - sum a_OpenSim) = {excess.max():.1e}, "
          f"max |a - a_OpenSim| = {np.abs(result.activations - activations).max():.1e}")
    assert excess.max() <= 1e-3
    assert np.all(result.activations >= capacities.minimum_activation - 1e-12)


def test_infeasible_frames_report_the_missing_moment(arm26):
    capacities, moments = arm26
    heavy = moments.copy()
    heavy[5, 1] += 1e4  # far beyond the elbow muscles' strength
    for criterion in ("activation-squared", "activation"):
        result = share_forces(capacities, heavy, criterion)
        assert list(result.infeasible_frames) == [5]
        assert result.status[5] == "infeasible"
        assert result.missing_moment[5, 1] > 9e3
        assert np.all(result.missing_moment[np.arange(len(heavy)) != 5] == 0)
        produced = np.einsum("cm,m->c", capacities.moment_matrix()[5], result.activations[5])
        np.testing.assert_allclose(produced + result.missing_moment[5], heavy[5], atol=1e-6)


def test_thelen_force_velocity_values():
    """Thelen 2003 eq. 6-7 at activation 1 (Af 0.25, Flen 1.4): isometric 1,
    zero at the maximum shortening velocity, half force at v = -1/6
    ((1 + v)/(1 - 4 v) = 1/2), eccentric toward Flen, linear past
    0.95 Flen, continuous at the joins."""
    assert thelen_force_velocity(0.0) == pytest.approx(1.0)
    assert thelen_force_velocity(-1.0) == pytest.approx(0.0)
    assert thelen_force_velocity(-1.5) == 0.0
    assert thelen_force_velocity(-1.0 / 6.0) == pytest.approx(0.5)
    eccentric = thelen_force_velocity(np.array([0.05, 0.2]))
    assert np.all((eccentric > 1.0) & (eccentric < 1.4))
    c = (2 + 2 / 0.25) / 0.4
    join = (0.95 * 1.4 - 1) / (c * (1.4 - 0.95 * 1.4))
    around = thelen_force_velocity(np.array([join - 1e-9, join + 1e-9]))
    assert around == pytest.approx([0.95 * 1.4] * 2, abs=1e-6)
    assert thelen_force_velocity(join + 1.0) > 0.95 * 1.4


def test_passive_forces_act_with_the_activations(arm26):
    """--passive (Kaufman et al. 1991): each muscle's passive force is a known
    force per frame. The total, a F1 + F_passive, produces the moments; where
    the stretched muscles' passive moments point the way the motion needs
    (the first frames here: the elbow's extensors and BIClong stretched), the
    activations drop; where they oppose it, they rise."""
    capacities, moments = arm26
    plain = share_forces(capacities, moments, "activation-squared")
    kaufman = share_forces(capacities, moments, "activation-squared", passive=True)
    assert kaufman.passive and kaufman.feasible.all() and set(kaufman.status) == {"optimal"}
    assert np.all(plain.passive_forces == 0)
    np.testing.assert_array_equal(kaufman.passive_forces, capacities.passive_force)
    np.testing.assert_allclose(kaufman.forces, kaufman.activations
                               * capacities.force_per_activation + capacities.passive_force,
                               rtol=0, atol=1e-9)
    produced = np.einsum("fmc,fm->fc", capacities.moment_arms, kaufman.forces)
    assert np.abs(produced - moments).max() < 1e-9
    # The passive moments are not small here: up to 2.3 N m at the shoulder.
    assert np.abs(capacities.passive_moments()).max() > 1.0
    passive = dict(zip(capacities.muscles, capacities.passive_force.max(0)))
    assert passive["TRIlong"] > 50 and passive["BIClong"] > 50 and passive["TRIlat"] == 0
    change = (kaufman.activations ** 2).sum(1) - (plain.activations ** 2).sum(1)
    assert change[0] < -0.02 and change[-1] > 0.2
    # The LP takes the same right-hand side.
    linear = share_forces(capacities, moments, "activation", passive=True)
    produced = np.einsum("fmc,fm->fc", capacities.moment_arms, linear.forces)
    assert linear.feasible.all() and np.abs(produced - moments).max() < 1e-6


def test_muscle_types_without_a_rigid_tendon_rule_are_refused():
    """Millard2012AccelerationMuscle is read but not computed: refused in one
    line naming the muscle, its type and the file."""
    import dataclasses

    from muscleopt.errors import UnsupportedError

    model = read_osim(shared_model("opensim-models/arm26.osim"))
    muscles = dict(model.muscles)
    muscles["BRA"] = dataclasses.replace(muscles["BRA"], type="Millard2012AccelerationMuscle")
    model = dataclasses.replace(model, muscles=muscles)
    skeleton = build_skeleton(model)
    trajectories = coordinate_trajectories(
        model, read_motion(shared_model(FOLDER + "arm26_InverseKinematics.mot")), -1, 0.3, 0.31)
    with pytest.raises(UnsupportedError) as raised:
        muscle_capacities(skeleton, trajectories)
    message = str(raised.value)
    assert "BRA" in message and "Millard2012AccelerationMuscle" in message
    assert "arm26.osim" in message and "\n" not in message
    # The others alone are fine.
    muscle_capacities(skeleton, trajectories, muscles=["TRIlong", "BIClong"])



def test_coupled_motion_and_moments_follow_a_nonlinear_coupler():
    """leg6dof9musc with its patella coupler made nonlinear, f(q) = 0.3 q^2
    - 0.5 q + 0.1: the dependent coordinate's speed and acceleration are the
    time derivatives of f(q(t)) (checked by differencing in time), and the
    knee's balance is tau_knee + f'(q) tau_patella (checked by virtual
    work: moving the knee by dq does tau_knee dq + tau_pat df)."""
    import dataclasses

    from muscleopt.forces.sharing import coupled_motion, unconstrained_moments
    from muscleopt.model.functions import PolynomialFunction

    model = read_osim(shared_model("opensim-models/leg6dof9musc.osim"))
    coupler = dataclasses.replace(model.couplers[0],
                                  function=PolynomialFunction((0.3, -0.5, 0.1)))
    model = dataclasses.replace(model, couplers=(coupler,))
    skeleton = build_skeleton(model)
    names = skeleton.coordinate_names
    knee, patella = names.index("knee_angle_r"), names.index("knee_angle_pat_r")
    time = np.linspace(0.0, 1.0, 2001)
    values = np.tile([model.coordinates[n].default_value for n in names], (time.size, 1))
    values[:, knee] = -1.0 + 0.6 * np.sin(3.0 * time)
    speeds = np.zeros_like(values)
    accelerations = np.zeros_like(values)
    speeds[:, knee] = 1.8 * np.cos(3.0 * time)
    accelerations[:, knee] = -5.4 * np.sin(3.0 * time)
    q, u, a = coupled_motion(skeleton, values, speeds, accelerations)
    f = 0.3 * values[:, knee] ** 2 - 0.5 * values[:, knee] + 0.1
    np.testing.assert_allclose(q[:, patella], f, rtol=0, atol=1e-15)
    step = time[1] - time[0]
    np.testing.assert_allclose(u[1:-1, patella], (f[2:] - f[:-2]) / (2 * step), rtol=0,
                               atol=1e-5)
    np.testing.assert_allclose(a[1:-1, patella], (f[2:] - 2 * f[1:-1] + f[:-2]) / step ** 2,
                               rtol=0, atol=1e-4)
    np.testing.assert_array_equal(u[:, knee], speeds[:, knee])
    forces = np.zeros_like(values)
    forces[:, knee], forces[:, patella] = 2.0, 3.0
    reduced = unconstrained_moments(skeleton, q, forces, ("hip_flexion_r", "knee_angle_r"))
    slope = 0.6 * values[:, knee] - 0.5
    np.testing.assert_allclose(reduced[:, 1], 2.0 + 3.0 * slope, rtol=0, atol=1e-8)
    np.testing.assert_array_equal(reduced[:, 0], 0.0)


def _brute_force_least_norm(A, tau, low, high):
    """min |a|^2, A a = tau, low <= a <= high by trying every bound set
    (each activation at its lower bound, free or at its upper bound): the
    reference for a handful of muscles."""
    import itertools

    best, best_value = None, np.inf
    for sets in itertools.product((0, 1, 2), repeat=A.shape[1]):
        sets = np.array(sets)
        a = np.where(sets == 0, low, np.where(sets == 2, high, 0.0))
        free = sets == 1
        rhs = tau - A[:, ~free] @ a[~free]
        if free.any():
            a[free] = np.linalg.lstsq(A[:, free], rhs, rcond=None)[0]
        if (np.abs(A @ a - tau).max() < 1e-9 and np.all(a >= low - 1e-12)
                and np.all(a <= high + 1e-12) and a @ a < best_value):
            best, best_value = a, a @ a
    return best


def test_batched_least_norm_activations_are_the_qp_optimum():
    """The all-frames active-set solve against trying every bound set, on
    random 2-coordinate, 5-muscle frames with some activations at bounds;
    from a given start too; unreachable frames are not solved."""
    from muscleopt.forces.sharing import least_norm_activations

    rng = np.random.default_rng(3)
    frames = 60
    matrix = rng.normal(size=(frames, 2, 5)) * rng.uniform(1, 50, size=(frames, 1, 5))
    low, high = np.full(5, 0.01), np.ones(5)
    # Moments of random activations, some at or beyond the bounds' reach.
    moments = np.einsum("fcm,fm->fc", matrix, rng.uniform(0, 1.2, size=(frames, 5)))
    moments[7] = 1e5  # unreachable
    activations, solved = least_norm_activations(matrix, moments, low, high)
    assert not solved[7]
    checked = at_bound = 0
    for f in range(frames):
        reference = _brute_force_least_norm(matrix[f], moments[f], low, high)
        if reference is None:
            assert not solved[f], f
            continue
        assert solved[f], f
        np.testing.assert_allclose(activations[f], reference, rtol=0, atol=1e-9)
        checked += 1
        at_bound += np.any((reference <= low + 1e-9) | (reference >= high - 1e-9))
    assert checked > 40 and at_bound > 20  # the bounds were really in play
    again, settled = least_norm_activations(matrix, moments, low, high,
                                            np.roll(activations, 1, axis=0))
    assert np.array_equal(settled, solved)
    np.testing.assert_allclose(again[solved], activations[solved], rtol=0, atol=1e-9)


def test_activation_squared_solves_every_arm26_frame_at_once(arm26, monkeypatch):
    """p = 2 on the arm26 motion needs no per-frame (scipy) solve."""
    import muscleopt.forces.sharing as sharing

    def per_frame(matrix, moments, low, high, exponent, frames):
        assert len(frames) == 0, f"frames {list(frames)} fell back to the per-frame solve"
        return iter(())

    monkeypatch.setattr(sharing, "_share_per_frame", per_frame)
    capacities, moments = arm26
    result = sharing.share_forces(capacities, moments, "activation-squared")
    assert result.feasible.all() and set(result.status) == {"optimal"}
