"""The least-squares fit of l_o and l_s (mapping/fit.py) on systems whose
solution is known by hand, and its fallbacks (Modenese et al. 2016; the
published MuscleParamOptimizer rule). Units: metres."""
from __future__ import annotations

import numpy as np
import pytest

from muscleopt.mapping.fit import fit_parameters

OPTIMAL, SLACK = 0.12, 0.25  # the "true" l_o, l_s of the synthesized targets


def _reference_like(rng, count):
    """Columns as a reference muscle gives them: l~m cos(alpha) over the
    operating range, l~t a few percent above 1."""
    fiber_on_tendon = rng.uniform(0.55, 1.25, count)
    normalized_tendon_length = 1.0 + rng.uniform(0.0, 0.04, count)
    return fiber_on_tendon, normalized_tendon_length


def _fit(a1, a2, target, tendon=None, length=None):
    tendon = np.full_like(target, 0.5) if tendon is None else tendon
    length = np.ones_like(target) if length is None else length
    return fit_parameters(a1, a2, target, tendon, length)


def test_noise_free_system_returns_the_values_it_was_made_of(rng):
    a1, a2 = _reference_like(rng, 200)
    target = OPTIMAL * a1 + SLACK * a2
    fit = _fit(a1, a2, target)
    assert fit.method == "lstsq" and fit.reason == ""
    assert fit.optimal_fiber_length == pytest.approx(OPTIMAL, rel=1e-12)
    assert fit.tendon_slack_length == pytest.approx(SLACK, rel=1e-12)
    assert fit.sum_of_squares < 1e-28 and fit.rmse < 1e-14
    assert fit.attempts == (("lstsq", fit.optimal_fiber_length, fit.tendon_slack_length),)


def test_noisy_system_equals_the_normal_equations_and_its_residual(rng):
    a1, a2 = _reference_like(rng, 300)
    noise = rng.normal(0.0, 1e-3, a1.size)
    target = OPTIMAL * a1 + SLACK * a2 + noise
    fit = _fit(a1, a2, target)
    # Independently: the 2 x 2 normal equations written out.
    g11, g12, g22 = a1 @ a1, a1 @ a2, a2 @ a2
    b1, b2 = a1 @ target, a2 @ target
    det = g11 * g22 - g12 * g12
    expected = np.array([(g22 * b1 - g12 * b2) / det, (g11 * b2 - g12 * b1) / det])
    assert fit.method == "lstsq"
    np.testing.assert_allclose([fit.optimal_fiber_length, fit.tendon_slack_length], expected,
                               rtol=1e-9)
    # The noise moves the estimate, but not far (1 mm noise over 300 poses).
    assert fit.optimal_fiber_length != OPTIMAL
    assert abs(fit.optimal_fiber_length - OPTIMAL) < 5e-3
    residual = expected[0] * a1 + expected[1] * a2 - target
    assert fit.sum_of_squares == pytest.approx(residual @ residual, rel=1e-9)
    assert fit.rmse == pytest.approx(np.sqrt(np.mean(residual ** 2)), rel=1e-9)
    assert fit.rmse == pytest.approx(1e-3, rel=0.15)  # about the noise's standard deviation


def test_condition_number_is_that_of_the_system_matrix(rng):
    a1, a2 = _reference_like(rng, 50)
    fit = _fit(a1, a2, OPTIMAL * a1 + SLACK * a2)
    assert fit.condition_number == pytest.approx(np.linalg.cond(np.column_stack([a1, a2])),
                                                 rel=1e-10)
    # By hand: columns [1, 1, 1] and [1, 2, 3]: A'A = [[3, 6], [6, 14]], eigenvalues
    # (17 +- sqrt(265)) / 2; the condition number is the square root of their ratio.
    fit = _fit(np.ones(3), np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.6, 0.7]))
    by_hand = np.sqrt((17 + np.sqrt(265)) / (17 - np.sqrt(265)))
    assert fit.condition_number == pytest.approx(by_hand, rel=1e-12)
    # Nearly parallel columns: ill-conditioned.
    fit = _fit(np.ones(4), np.array([1.0, 1.0, 1.0, 1.0 + 1e-10]), np.array([1.0, 1.0, 1.0, 1.0]))
    assert fit.condition_number > 1e10


# Three poses, by hand: columns [1, 1, 1] and [1, 2, 3], target [0.3, 0.2, 0.1].
# Least squares: the line 0.4 - 0.1 x, so l_o = 0.4, l_s = -0.1 (not positive).
# Non-negative least squares: l_s = 0, l_o = mean(target) = 0.2.
# Tendon fraction 1/2 of every l_mt: l_o = (a1 . target/2) / (a1 . a1) = 0.1;
# then l_s = a2 . (target - 0.1 a1) / (a2 . a2) = (0.2 + 0.2 + 0) / 14.
A1, A2, TARGET = np.ones(3), np.array([1.0, 2.0, 3.0]), np.array([0.3, 0.2, 0.1])


def test_negative_slack_falls_back_to_nnls_then_to_the_tendon_fraction():
    fit = _fit(A1, A2, TARGET, tendon=np.array([0.1, 0.2, 0.3]), length=np.array([0.2, 0.4, 0.6]))
    assert fit.method == "tendon_fraction"
    (m0, lo0, ls0), (m1, lo1, ls1), (m2, lo2, ls2) = fit.attempts
    assert (m0, m1, m2) == ("lstsq", "nnls", "tendon_fraction")
    assert lo0 == pytest.approx(0.4, rel=1e-12) and ls0 == pytest.approx(-0.1, rel=1e-12)
    assert lo1 == pytest.approx(0.2, rel=1e-12) and ls1 == 0.0
    assert lo2 == pytest.approx(0.1, rel=1e-12) and ls2 == pytest.approx(0.4 / 14, rel=1e-12)
    assert (fit.optimal_fiber_length, fit.tendon_slack_length) == (lo2, ls2)
    assert fit.reason == ("least squares gave l_o=0.4 m, l_s=-0.1 m; "
                          "non-negative least squares gave l_o=0.2 m, l_s=0 m")
    residual = 0.1 * A1 + (0.4 / 14) * A2 - TARGET
    assert fit.sum_of_squares == pytest.approx(residual @ residual, rel=1e-12)
    assert fit.rmse == pytest.approx(np.sqrt(residual @ residual / 3), rel=1e-12)


def test_tendon_fraction_uses_each_poses_own_fraction():
    # Fractions 0.25, 0.5, 0.75: fiber parts 0.225, 0.1, 0.025; l_o = 0.35 / 3.
    fit = _fit(A1, A2, TARGET, tendon=np.array([0.25, 1.0, 3.0]), length=np.array([1.0, 2.0, 4.0]))
    # Then target - l_o = [0.55, 0.25, -0.05] / 3, so l_s = (0.55 + 0.5 - 0.15) / 3 / 14.
    optimal, slack = 0.35 / 3, 0.3 / 14
    assert fit.method == "tendon_fraction"
    assert fit.optimal_fiber_length == pytest.approx(optimal, rel=1e-12)
    assert fit.tendon_slack_length == pytest.approx(slack, rel=1e-12)
    # The tendon length changes by 2.75 m here: no "hardly changes" remark.
    assert "hardly changes" not in fit.reason


def test_a_reference_tendon_that_hardly_changes_is_named_in_the_reason():
    """pect_r of the toolbox's test2: its tendon is nearly rigid over the hip's
    range, so least squares cannot separate l_s (the toolbox's log: lstsq
    l_s = -0.0084691, lsqnonneg 0, tendon fraction 0.14995 / 0.0010021)."""
    tendon = np.array([0.0010, 0.0010 + 5e-5, 0.0010 + 9e-5])  # changes by 90 um < 0.1 mm
    fit = _fit(A1, A2, TARGET, tendon=tendon, length=np.full(3, 0.002))
    assert fit.method == "tendon_fraction"
    assert fit.reason.endswith("; the reference tendon length hardly changes over the "
                               "range of motion")


def test_a_positive_least_squares_solution_is_not_replaced():
    # Columns [1, 1, 1] and [1, 2, 3], target on the line 0.1 + 0.05 x.
    fit = _fit(A1, A2, 0.1 + 0.05 * A2)
    assert fit.method == "lstsq" and len(fit.attempts) == 1
    assert fit.optimal_fiber_length == pytest.approx(0.1, rel=1e-12)
    assert fit.tendon_slack_length == pytest.approx(0.05, rel=1e-12)


def test_a_few_poses_dominating_the_residual_are_found():
    """1 % of the poses carrying most of the residual (Rajagopal's glmax1 at
    its range limits) is named; an even residual, few poses or an exact fit
    are not."""
    from muscleopt.mapping.fit import dominant_poses

    rng = np.random.default_rng(3)
    residual = rng.normal(0.0, 2e-3, 1000)
    assert dominant_poses(residual) is None
    residual[[10, 500, 900, 901, 902]] = [0.05, -0.08, 0.1, 0.06, -0.07]
    found = dominant_poses(residual)
    assert found is not None and (found.count, found.poses) == (10, 1000)
    assert set(found.indices[:5]) == {10, 500, 900, 901, 902}
    assert found.rmse == pytest.approx(np.sqrt(np.mean(residual ** 2)), rel=1e-12)
    assert found.rmse_without < 0.5 * found.rmse
    assert dominant_poses(residual[:99]) is None
    assert dominant_poses(np.full(1000, 1e-9)) is None
