"""Force sharing against OpenSim 4.6's AnalyzeTool + StaticOptimization, run
in the test on short synthetic motions (issue 13, item 4): Millard2012 and
DeGrooteFregly2016 muscles, a coupled knee, an exponent of 3 and
use_muscle_physiology false. Each OpenSim run: a few coordinates free, the
rest locked, 7 frames (4 for gait2392), IPOPT converged tightly.

Tolerances: 1e-5 and 0.01 N, thousands of times tighter than OpenSim's own test
(0.025, 4 N); what is left is IPOPT's constraint tolerance."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import opensim_or_skip, shared_model
from muscleopt.forces.sharing import share_forces
from opensim_static_optimization import muscleopt_inputs, prepare, run_opensim

LEG = ("hip_flexion_r", "knee_angle_r", "ankle_angle_r")
ACTIVATION_TOLERANCE = 1e-5  # measured <= 1.2e-7
FORCE_TOLERANCE = 0.01  # N; measured <= 6.4e-4


def compare(job, exponent=2.0):
    """Run both; return (capacities, moments, ours, OpenSim's a, OpenSim's F)."""
    activation, force = run_opensim(job)
    setup, capacities, moments = muscleopt_inputs(job)
    ours = share_forces(capacities, moments, "activation-squared", exponent)
    np.testing.assert_allclose(capacities.time, activation.time, rtol=0, atol=1e-12)
    theirs_a = np.column_stack([activation.column(m) for m in capacities.muscles])
    theirs_f = np.column_stack([force.column(m) for m in capacities.muscles])
    return capacities, moments, ours, theirs_a, theirs_f


def check(name, capacities, moments, ours, theirs_a, theirs_f, physiology=True):
    assert ours.feasible.all() and set(ours.status) == {"optimal"}, ours.status
    # Force per unit activation: OpenSim's F / a is our F1 wherever a is not
    # negligible (its type's calcInextensibleTendonActiveFiberForce); a
    # fiber at its minimum length has none in both.
    strengthless = capacities.force_per_activation == 0
    assert np.all(theirs_f[strengthless] == 0)
    used = (theirs_a > 1e-3) & ~strengthless
    ratio = theirs_f[used] / theirs_a[used] / capacities.force_per_activation[used]
    activation_error = np.abs(ours.activations - theirs_a).max()
    force_error = np.abs(ours.forces - theirs_f).max()
    matrix = capacities.moment_matrix()
    theirs_residual = np.abs(np.einsum("fcm,fm->fc", matrix, theirs_a) - moments).max()
    print(f"{name}: max |F/(a F1) - 1| = {np.abs(ratio - 1).max():.1e}, max |a - a_OpenSim| = "
          f"{activation_error:.1e}, max |F - F_OpenSim| = {force_error:.1e} N, OpenSim's "
          f"activations leave {theirs_residual:.1e} N m of our moments")
    assert np.abs(ratio - 1).max() < (1e-14 if not physiology else 1e-7)
    assert activation_error < ACTIVATION_TOLERANCE and force_error < FORCE_TOLERANCE
    # Ours meets the moments exactly; OpenSim's meets our moments (inverse
    # dynamics, couplers, moment arms) to its constraint tolerance.
    assert np.abs(np.einsum("fcm,fm->fc", matrix, ours.activations) - moments).max() < 1e-9
    assert theirs_residual < 1e-4  # measured <= 2.8e-5


def job_muscles(job):
    from muscleopt.io import read_osim
    return list(read_osim(job.model).muscles.values())


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    opensim_or_skip()
    return tmp_path_factory.mktemp("static_optimization")


def test_millard_muscles_equal_opensim(folder):
    """gait2392 with Millard2012Equilibrium muscles (pennated, damped): F1
    reproduces OpenSim's calcPennationAngle(lceN), the normalized-length
    argument that makes its cos(phi) ~ 1."""
    job = prepare(folder / "millard", "millard", shared_model(
        "opensim-models/gait2392_millard2012muscle.osim"), LEG, end=0.33,
        keep=lambda name: name.endswith("_r"))  # the right leg and trunk: 46 muscles
    capacities, moments, ours, a, f = compare(job)
    assert len(capacities.time) == 4 and capacities.coordinates == LEG
    check("gait2392 Millard", capacities, moments, ours, a, f)
    assert len(capacities.muscles) == 46
    # Pennated muscles are in (the quirk's cos(phi) differs from the true one).
    assert max(m.pennation_angle_at_optimal for m in job_muscles(job)) > 0.3


def test_coupled_knee_equals_opensim(folder):
    """leg6dof9musc: the patella follows the knee through a
    CoordinateCouplerConstraint; the knee's balance includes the patella's
    inverse-dynamics force (0.019 N m of it here)."""
    job = prepare(folder / "coupled", "coupled",
                  shared_model("opensim-models/leg6dof9musc.osim"), LEG)
    capacities, moments, ours, a, f = compare(job)
    assert "knee_angle_pat_r" not in capacities.coordinates
    check("leg6dof9musc coupled", capacities, moments, ours, a, f)


def test_exponent_three_equals_opensim(folder):
    job = prepare(folder / "p3", "p3", shared_model("opensim-models/leg6dof9musc.osim"), LEG,
                  exponent=3.0)
    capacities, moments, ours, a, f = compare(job, exponent=3.0)
    check("leg6dof9musc p = 3", capacities, moments, ours, a, f)
    squared = share_forces(capacities, moments, "activation-squared", 2.0)
    assert np.abs(squared.activations - ours.activations).max() > 0.01  # p matters


def test_ideal_force_generators_equal_opensim(folder):
    """use_muscle_physiology false: F1 = F_iso, whatever the fiber state."""
    job = prepare(folder / "ideal", "ideal", shared_model("opensim-models/leg6dof9musc.osim"), LEG,
                  physiology=False)
    capacities, moments, ours, a, f = compare(job)
    assert not capacities.use_muscle_physiology
    check("leg6dof9musc ideal", capacities, moments, ours, a, f, physiology=False)


def test_degroote_muscles_equal_opensim(folder):
    """leg6dof9musc converted by OpenSim (DeGrooteFregly2016Muscle::
    replaceMuscles), 6x stronger so that every frame is feasible. OpenSim's
    DeGroote F1 is the active force along the fiber: no cos(alpha)."""
    job = prepare(folder / "degroote", "degroote",
                  shared_model("opensim-models/leg6dof9musc.osim"), LEG, degroote=True,
                  strength=6.0)
    capacities, moments, ours, a, f = compare(job)
    check("leg6dof9musc DeGroote", capacities, moments, ours, a, f)
