"""How a muscle type splits its musculotendon length at a given normalized
fiber length: the two columns of the mapping's linear system
(muscleopt.mapping.fit), from the *target's* own muscle model.

In every pose the target must reproduce the reference's normalized fiber
length l~m. With the target's optimal fiber length l_o and tendon slack
length l_s, its musculotendon length is then

    l_mt = c_fiber(l~m) * l_o + c_tendon(l~m) * l_s

where c_fiber = l~m cos(alpha(l~m)) is the normalized fiber length along the
tendon under the target's pennation rule (the fiber width l_o sin(alpha_o) is
a fixed fraction of l_o, so cos(alpha) depends on l~m alone) and c_tendon is
the target's normalized tendon length l_t / l_s:

- a rigid tendon (MuJoCo's muscle, RigidTendonMuscle, a Millard or
  DeGrooteFregly muscle with ignore_tendon_compliance): 1;
- a compliant tendon: the target's own tendon force-length curve inverted at
  the force its fiber produces at l~m (activation as for the reference,
  force-velocity at rest, along the tendon): the tendon strain at which the
  target, with its own curves, is in static equilibrium with that fiber
  length. That is the state the target's own equilibrium (and ``assess``)
  finds at l_mt, whatever l_o and l_s are, because both sides of the balance
  are functions of l~m and l_t / l_s only.

When the target's muscle model is the reference's (same type, curves and
alpha_o), its equilibrium at l~m is the reference's, so the columns are the
reference's l~m cos(alpha) and l~t: Modenese et al. (2016), eq. 6. The
mapping then uses the reference's columns as they are (bit-identical).

Units: dimensionless (columns), activation in [0, 1].
"""
from __future__ import annotations

import numpy as np

from muscleopt.mechanics.equilibrium import FORCE_TOLERANCE, MuscleMechanics
from muscleopt.mechanics.solver import bracketed_newton


def fiber_column(mechanics: MuscleMechanics, normalized_fiber_length) -> np.ndarray:
    """l~m cos(alpha) under the target's pennation rule: the fiber's width
    w = fiber_width / l_o (normalized), along = sqrt(l~m^2 - w^2)."""
    normalized = np.asarray(normalized_fiber_length, dtype=float)
    width = mechanics.fiber_width / mechanics.optimal_fiber_length
    if width == 0:
        return normalized.copy()
    return np.sqrt(np.maximum(normalized * normalized - width * width, 0.0))


def tendon_column(mechanics: MuscleMechanics, normalized_fiber_length, activation) -> np.ndarray:
    """l_t / l_s of the target in equilibrium with its fiber at l~m: 1 for a
    rigid tendon, else its tendon force-length inverted at the normalized
    fiber force along the tendon (NaN where no tendon strain in the curve's
    range carries that force)."""
    normalized = np.asarray(normalized_fiber_length, dtype=float)
    if mechanics.rigid_tendon:
        return np.ones_like(normalized)
    along = fiber_column(mechanics, normalized) * mechanics.optimal_fiber_length
    activation = np.broadcast_to(mechanics.clamp_activation(activation), normalized.shape)
    force, _ = mechanics.fiber_force_along_tendon(along, activation)
    return tendon_stretch(mechanics.tendon_force_length, force,
                          mechanics.maximum_norm_tendon_force)


def tendon_stretch(curve, force, maximum_force: float = np.inf) -> np.ndarray:
    """x >= 1 with curve(x) = force (normalized), vectorized; 1 where the
    force is not positive (a slack tendon carries none), NaN where the force
    exceeds ``maximum_force`` or the curve never reaches it."""
    force = np.asarray(force, dtype=float)
    stretch = np.ones_like(force)
    solve = np.flatnonzero(np.isfinite(force) & (force > 0) & (force <= maximum_force))
    stretch[~np.isfinite(force) | (force > maximum_force)] = np.nan
    if solve.size == 0:
        return stretch
    wanted = force[solve]
    # Bracket: double the strain until the curve passes the force (tendon
    # curves are increasing above slack; 2^20 strain is far beyond any curve).
    upper = np.full(solve.size, 1.0 + 1e-3)
    for _ in range(20):
        short = curve(upper) < wanted
        if not short.any():
            break
        upper[short] = 1.0 + 2.0 * (upper[short] - 1.0)
    reached = curve(upper) >= wanted

    def residual(x, index):
        value, slope = curve.value_and_derivative(x)
        return value - wanted[index], slope

    lower = np.ones(solve.size)
    x, _, _ = bracketed_newton(residual, lower, upper, 0.5 * (lower + upper), FORCE_TOLERANCE)
    stretch[solve] = np.where(reached, x, np.nan)
    return stretch


def length_columns(mechanics: MuscleMechanics, normalized_fiber_length,
                   activation=1.0) -> tuple[np.ndarray, np.ndarray]:
    """The two columns (c_fiber, c_tendon), each (n,), of a muscle type
    described by its resolved mechanics (every registered type's default)."""
    return (fiber_column(mechanics, normalized_fiber_length),
            tendon_column(mechanics, normalized_fiber_length, activation))
