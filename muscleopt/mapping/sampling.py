"""Sampling muscles over a pose design: musculotendon lengths and, in the
reference, the muscle equilibrated in every pose.

Designs are processed in blocks, so memory stays flat in the number of
poses except for the per-pose arrays the fit needs (five per muscle, kept in
a ``ReferenceSample``; one more per muscle for the target's lengths).

A ``ReferenceSample`` is everything the fit needs from the reference model;
it does not depend on the target, so a batch over many targets computes it
once. Units: metres, radians.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from muscleopt.constants import CHUNK
from muscleopt.kinematics.skeleton import Skeleton, coordinate_values
from muscleopt.mapping.design import PoseDesign
from muscleopt.paths.length import musculotendon_lengths

# Poses per equilibrium solve: bounds the solver's temporaries. Fixed (not a
# parameter) because the solver's warm start depends on the block's lengths:
# the equilibria are then a function of the design alone.
EQUILIBRIUM_CHUNK = 65536
# OpenSim's maximum pennation angle (acos 0.1): fibers shorter than
# l_o sin(alpha_o) / sin(acos 0.1) would be pennated beyond it.
MAXIMUM_PENNATION_ANGLE = math.acos(0.1)
# Fibers shorter than half their optimal length produce no active force
# (Zajac 1989): the published tool drops such poses.
MINIMUM_NORMALIZED_FIBER_LENGTH = 0.5


def minimum_normalized_fiber_length(pennation_angle_at_optimal: float) -> float:
    return max(MINIMUM_NORMALIZED_FIBER_LENGTH,
               math.sin(pennation_angle_at_optimal) / math.sin(MAXIMUM_PENNATION_ANGLE))


def design_lengths(skeleton: Skeleton, design: PoseDesign, muscles: Iterable[str],
                   chunk: int = CHUNK) -> dict[str, np.ndarray]:
    """Musculotendon lengths (design.size,) of ``muscles`` over the design;
    other coordinates at their defaults, couplers applied."""
    muscles = list(muscles)
    result = {name: np.empty(design.size) for name in muscles}
    for start, stop in design.blocks(chunk):
        given = design.given(start, stop)
        coordinates = coordinate_values(skeleton, given, stop - start)
        for name, lengths in musculotendon_lengths(skeleton, coordinates, muscles).items():
            result[name][start:stop] = lengths
    return result


@dataclass(frozen=True)
class ReferenceSample:
    """A reference muscle over its pose design: what the fit needs of it."""

    muscle: str
    design: PoseDesign
    musculotendon_length: np.ndarray  # (n,) m
    normalized_fiber_length: np.ndarray  # (n,) l_m / l_o at equilibrium
    fiber_on_tendon: np.ndarray  # (n,) l~m cos(alpha): normalized fiber length along the tendon
    normalized_tendon_length: np.ndarray  # (n,) l_t / l_s
    tendon_length: np.ndarray  # (n,) m
    minimum_normalized_fiber_length: float
    used: np.ndarray  # (n,) bool: poses that enter the fit
    not_converged: int  # poses dropped because no equilibrium was found


def sample_reference(skeleton: Skeleton, design: PoseDesign, muscles: Iterable[str],
                     activation: float = 1.0, fiber_range: tuple[float, float] | None = None,
                     lengths: dict[str, np.ndarray] | None = None) -> dict[str, ReferenceSample]:
    from muscleopt.mechanics import equilibrate

    muscles = list(muscles)
    if lengths is None:
        lengths = design_lengths(skeleton, design, muscles)
    samples = {}
    for name in muscles:
        muscle = skeleton.model.muscles[name]
        length = lengths[name]
        lowest = minimum_normalized_fiber_length(muscle.pennation_angle_at_optimal)
        normalized_fiber, fiber_on_tendon, normalized_tendon, tendon = (
            np.empty(design.size) for _ in range(4))
        used = np.empty(design.size, dtype=bool)
        not_converged = 0
        for start, stop in design.blocks(EQUILIBRIUM_CHUNK):
            block = length[start:stop]
            equilibrium = equilibrate(muscle, block, activation)
            fiber = equilibrium.normalized_fiber_length
            normalized_fiber[start:stop] = fiber
            fiber_on_tendon[start:stop] = fiber * np.cos(equilibrium.pennation_angle)
            normalized_tendon[start:stop] = equilibrium.normalized_tendon_length
            tendon[start:stop] = equilibrium.tendon_length
            # A path OpenSim cannot wrap in a pose has no length there (NaN, as in
            # OpenSim's WrapEllipsoid); such poses cannot enter the fit.
            converged = np.asarray(equilibrium.converged, dtype=bool) & np.isfinite(block)
            keep = converged & (fiber > lowest)
            if fiber_range is not None:
                keep &= (fiber >= fiber_range[0]) & (fiber <= fiber_range[1])
            used[start:stop] = keep
            not_converged += int(np.count_nonzero(~converged))
        samples[name] = ReferenceSample(name, design, length, normalized_fiber, fiber_on_tendon,
                                        normalized_tendon, tendon, lowest, used, not_converged)
    return samples


def kept_poses_rule(sample: ReferenceSample, fiber_range: tuple[float, float] | None,
                    whose: str = "") -> str:
    """What the poses ``sample`` keeps have, in words, naming only the rules
    that dropped poses (so a skip reason points at the rule to relax): the
    minimum normalized fiber length, the fiber range with its bounds, or
    for want of either, the equilibrium. ``whose``: "the reference's " or ""."""
    fiber = np.asarray(sample.normalized_fiber_length, dtype=float)
    lowest = sample.minimum_normalized_fiber_length
    minimum = f"{whose}normalized fiber length above {lowest:.3g}"
    if fiber_range is None:
        return minimum
    finite = np.isfinite(fiber)
    above = finite & (fiber > lowest)
    within = (fiber >= fiber_range[0]) & (fiber <= fiber_range[1])
    # The fiber range counts only where the minimum rule keeps a pose (the built-in rule first).
    rules = [minimum] if np.any(finite & ~above) else []
    if np.any(above & ~within):
        bounds = f"within the fiber range [{fiber_range[0]:g}, {fiber_range[1]:g}]"
        rules.append(bounds if rules else f"{whose}normalized fiber length {bounds}")
    if not rules:
        return "an equilibrium" if sample.not_converged else minimum
    return " and ".join(rules)
