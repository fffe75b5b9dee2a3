"""OpenSim's force-sharing objective, sum |x|^p over every unknown (muscle
activations and actuator controls of either sign), for p = 1, 2, 3, and its
per-frame certificate (issue 23), against independent solutions: a brute
force over bound sets (p = 2), HiGHS's interior point on another LP
formulation (p = 1), scipy's trust-constr (p = 3); and the feasibility
thresholds (issue 28)."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from muscleopt.forces.sharing import (objective_values,
                                      optimal_activations, solve_sharing)

# Five muscles (0.01..1) and three bidirectional actuators: unbounded, -2..3,
# unbounded.
LOW = np.array([0.01] * 5 + [-np.inf, -2.0, -np.inf])
HIGH = np.array([1.0] * 5 + [np.inf, 3.0, np.inf])


def random_problems(seed, frames=25, coordinates=3):
    rng = np.random.default_rng(seed)
    matrix = rng.normal(size=(frames, coordinates, 8)) * rng.uniform(1, 50, (frames, 1, 8))
    matrix[:, :, 5:] = rng.normal(size=(frames, coordinates, 3)) * 2.0  # weak actuators
    # Moments of activations inside the bounds (some optima reach them).
    x = np.concatenate([rng.uniform(0.02, 0.98, (frames, 5)), rng.normal(size=(frames, 3))], 1)
    return matrix, np.einsum("fcm,fm->fc", matrix, x)


def lp_reference(A, tau, low, high):
    """min sum t, -t <= x <= t, A x = tau: HiGHS's interior point on (x, t)."""
    from scipy.optimize import linprog

    m = A.shape[1]
    identity = np.eye(m)
    result = linprog(np.concatenate([np.zeros(m), np.ones(m)]),
                     A_ub=np.block([[identity, -identity], [-identity, -identity]]),
                     b_ub=np.zeros(2 * m), A_eq=np.hstack([A, np.zeros_like(A)]), b_eq=tau,
                     bounds=[(None if np.isinf(l) else l, None if np.isinf(h) else h)
                             for l, h in zip(low, high)] + [(0, None)] * m,
                     method="highs-ipm")
    assert result.status == 0
    return result.x[:m]


def qp_reference(A, tau, low, high):
    """min |x|^2 by every bound set (each unknown at a finite bound or free)."""
    best, best_value = None, np.inf
    states = [(0, 1, 2) if np.isfinite(l) and np.isfinite(h) else (1,) for l, h in zip(low, high)]
    for sets in itertools.product(*states):
        sets = np.array(sets)
        x = np.where(sets == 0, low, np.where(sets == 2, high, 0.0))
        free = sets == 1
        x[free] = np.linalg.lstsq(A[:, free], tau - A[:, ~free] @ x[~free], rcond=None)[0]
        if (np.abs(A @ x - tau).max() < 1e-9 and np.all(x >= low - 1e-12)
                and np.all(x <= high + 1e-12) and x @ x < best_value):
            best, best_value = x, x @ x
    return best


def cubic_reference(A, tau, low, high):
    from scipy.optimize import Bounds, LinearConstraint, minimize

    result = minimize(lambda x: np.sum(np.abs(x) ** 3), np.zeros(A.shape[1]),
                      jac=lambda x: 3 * np.sign(x) * x * x,
                      hess=lambda x: np.diag(6 * np.abs(x)), method="trust-constr",
                      bounds=Bounds(low, high), constraints=[LinearConstraint(A, tau, tau)],
                      options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 5000})
    assert np.abs(A @ result.x - tau).max() < 1e-7
    return result.x


@pytest.mark.parametrize("exponent, reference", [(1.0, lp_reference), (2.0, qp_reference),
                                                 (3.0, cubic_reference)])
def test_objective_is_the_optimum_of_sum_abs_x_to_the_p(exponent, reference):
    matrix, moments = random_problems(int(exponent))
    solution = solve_sharing(matrix, moments, LOW, HIGH, exponent)
    assert solution.feasible.all() and set(solution.status) == {"optimal"}, solution.status
    negative = 0
    for f in range(len(moments)):
        theirs = reference(matrix[f], moments[f], LOW, HIGH)
        theirs_objective = np.sum(np.abs(theirs) ** exponent)
        assert solution.objective[f] <= theirs_objective + 1e-9, f
        negative += np.any(solution.activations[f, 5:] < -1e-3)
    np.testing.assert_allclose(solution.objective, objective_values(solution.activations,
                                                                    exponent), rtol=1e-15)
    assert np.all(np.abs(solution.activations).sum(1) > 0)
    assert negative >= 2  # the actuators' negative controls are in play
    assert np.all(solution.activations >= LOW - 1e-12) and np.all(solution.activations
                                                                   <= HIGH + 1e-12)
    # The certificate: moments met, the duality gap and KKT residual ~0.
    assert solution.moment_residual.max() < 1e-9
    assert np.abs(solution.duality_gap).max() < 1e-9 * max(1.0, solution.objective.max())
    assert solution.kkt_residual.max() < 1e-6


def test_certificate_sees_a_sub_optimal_answer():
    """The certificate is no formality: the optimum moved along the
    constraints' null space is still feasible, and its gap and KKT residual
    are far from 0."""
    from muscleopt.forces.sharing import certificate

    matrix, moments = random_problems(7, frames=5)
    for exponent in (1.0, 2.0, 3.0):
        solution = solve_sharing(matrix, moments, LOW, HIGH, exponent)
        moved = solution.activations.copy()
        inside = np.zeros(5, dtype=bool)
        for f in range(5):
            a = solution.activations[f]
            free = (a > LOW + 1e-6) & (a < HIGH - 1e-6)
            null = np.zeros(8)  # A null = 0, moving free unknowns only
            null[free] = np.linalg.svd(matrix[f][:, free])[2][-1]
            for step in (0.05, 0.01, 0.002, -0.002, -0.01, -0.05):
                trial = a + step * null
                if np.all((trial >= LOW) & (trial <= HIGH)):
                    moved[f], inside[f] = trial, True
                    break
        objective, gap, kkt, residual = certificate(matrix, moments, LOW, HIGH, moved, exponent)
        assert residual.max() < 1e-9 and inside.sum() >= 3
        assert np.all(objective[inside] > solution.objective[inside])
        assert np.all(gap[inside] > 1e-6) and np.all(kkt[inside] > 1e-6)


def test_minimal_sum_is_not_minimal_signed_sum():
    """The bug of issue 23: minimizing sum x drives a bidirectional reserve
    negative and the muscles to their upper bound. One coordinate, a muscle
    (r F1 = 10 N m) and a reserve (1 N m, unbounded): the moment 5 N m costs
    a = 0.5 by the muscle alone; sum |x| is 0.5 there."""
    matrix = np.array([[[10.0, 1.0]]])
    for exponent in (1.0, 3.0):
        solution = solve_sharing(matrix, np.array([[5.0]]), np.array([0.0, -np.inf]),
                                 np.array([1.0, np.inf]), exponent)
        expected = [0.5, 0.0] if exponent == 1.0 else None
        if expected is not None:
            np.testing.assert_allclose(solution.activations[0], expected, atol=1e-12)
        assert solution.activations[0, 1] > -1e-9 or exponent != 1.0
        assert solution.objective[0] <= (0.5 if exponent == 1.0 else 0.125) + 1e-12
    # p = 3: muscle a and reserve r with 10 a + r = 5: 3 a^2 / 10 = 3 r^2 at the optimum.
    a = solution.activations[0]
    assert abs(3 * a[0] ** 2 / 10 - 3 * a[1] ** 2) < 1e-8 and a[1] > 0


def test_single_entry_point_takes_forces_and_moment_arms():
    """optimal_activations(F1, moment arms, moments, bounds, p, fixed
    forces): the problem A x = tau - sum r F_fixed with A = r F1."""
    rng = np.random.default_rng(4)
    arms = rng.normal(size=(6, 8, 3)) * 0.05
    strength = rng.uniform(100, 1000, (6, 8))
    fixed = rng.uniform(0, 50, (6, 8))
    x = rng.uniform(0.1, 0.9, (6, 8))
    moments = np.einsum("fmc,fm->fc", arms, x * strength + fixed)
    low, high = np.full(8, 0.01), np.ones(8)
    for exponent in (1.0, 2.0, 3.0):
        solution = optimal_activations(strength, arms, moments, low, high, exponent, fixed)
        produced = np.einsum("fmc,fm->fc", arms, solution.activations * strength + fixed)
        assert set(solution.status) == {"optimal"}
        np.testing.assert_allclose(produced, moments, rtol=0, atol=1e-9)
        assert np.all(solution.objective <= objective_values(x, exponent) + 1e-12)
    for bad in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(ValueError, match="finite number above 0"):
            optimal_activations(strength, arms, moments, low, high, bad)


def capacity_problem(scale):
    """Two coordinates; muscles 0-2 act on the first only, 3-5 on the
    second (twice as strongly), activations 0..1: the first coordinate's
    capacity is the sum of its row. Frames: 0 at 99.9 % of capacity, 1 at
    capacity (1 + 1e-9), 2 missing 1 % of its first moment (the second
    moment is larger: the miss is 0.53 % of the frame's largest moment), 3
    beyond by 5 %."""
    row = np.array([3.0, 2.0, 1.0]) * scale
    matrix = np.zeros((4, 2, 6))
    matrix[:, 0, :3] = row
    matrix[:, 1, 3:] = 2.0 * row
    capacity = row.sum()
    first = np.array([0.999, 1.0 + 1e-9, 1.0 / 0.99, 1.05]) * capacity
    return matrix, np.column_stack([first, np.full(4, 1.9 * capacity)]), capacity


@pytest.mark.parametrize("exponent", [2.0, 1.0, 3.0])
@pytest.mark.parametrize("scale", [1.0, 1e4 / 6.0])
def test_frames_beyond_capacity_are_infeasible(exponent, scale, monkeypatch):
    """A frame missing 1 % of its moment is infeasible whatever the size of
    the moments (a tolerance of 1e-2 would pass it); a frame at capacity
    within 1e-9 is not, also at 1e4 N m (an absolute 1e-6 N m would refuse
    it); the batched path (p = 2) and the per-frame one (p = 1, 3) agree."""
    import muscleopt.forces.sharing as sharing

    matrix, moments, capacity = capacity_problem(scale)
    assert (capacity > 5e3) == (scale > 1)
    low, high = np.zeros(6), np.ones(6)
    if exponent == 2.0:  # every feasible frame on the batched path
        original = sharing._share_per_frame

        def per_frame(matrix_, moments_, low_, high_, exponent_, frames):
            assert set(frames) <= {1, 2, 3}, frames  # 1: at capacity, degenerate
            return original(matrix_, moments_, low_, high_, exponent_, frames)

        monkeypatch.setattr(sharing, "_share_per_frame", per_frame)
    solution = solve_sharing(matrix, moments, low, high, exponent)
    assert list(solution.feasible) == [True, True, False, False]
    assert solution.status == ("optimal", "optimal", "infeasible", "infeasible")
    missing = moments[2, 0] - capacity
    np.testing.assert_allclose(solution.missing_moment[2], [missing, 0.0], rtol=1e-9,
                               atol=1e-9 * capacity)
    np.testing.assert_allclose(solution.activations[1, :3], 1.0, atol=1e-12)
    assert solution.moment_residual[1] < 2e-9 * capacity
    assert solution.moment_residual[0] < 1e-9 * capacity
    assert np.isnan(solution.duality_gap[2:]).all() and np.isnan(solution.kkt_residual[2:]).all()
    assert np.abs(solution.duality_gap[:2]).max() < 1e-8 * max(1.0, solution.objective.max())
    assert missing / moments[2].max() < 1e-2  # a tolerance of 1e-2 would pass it


@pytest.mark.parametrize("exponent", [1.0, 2.0, 3.0, 1.5])
def test_feasible_frames_need_no_per_frame_solve(exponent, monkeypatch):
    """p = 1 (one LP for all frames), 2 (the active set) and other p > 1 (the
    dual Newton) solve every feasible frame at once, negative controls
    included; only what they leave goes frame by frame."""
    import muscleopt.forces.sharing as sharing

    def per_frame(matrix, moments, low, high, exponent, frames):
        assert len(frames) == 0, f"frames {list(frames)} fell back to the per-frame solve"
        return iter(())

    monkeypatch.setattr(sharing, "_share_per_frame", per_frame)
    matrix, moments = random_problems(11)
    solution = sharing.solve_sharing(matrix, moments, LOW, HIGH, exponent)
    assert set(solution.status) == {"optimal"}
    assert solution.moment_residual.max() < 1e-9
    assert np.any(solution.activations[:, 5:] < -1e-3)
