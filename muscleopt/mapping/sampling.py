"""Sampling muscles over a pose grid: musculotendon lengths (chunked so that
memory stays bounded on large grids) and, in the reference, the muscle
equilibrated in every pose.

A ``ReferenceSample`` is everything the fit needs from the reference model;
it does not depend on the target, so a batch over many targets computes it
once. Units: metres, radians.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from muscleopt.kinematics.skeleton import Skeleton, coordinate_values
from muscleopt.mapping.grid import PoseGrid
from muscleopt.paths.length import musculotendon_lengths

# Poses per chunk: bounds the (joints x poses x 3 x 3) kinematics arrays.
CHUNK = 4096
# OpenSim's maximum pennation angle (acos 0.1): fibers shorter than
# l_o sin(alpha_o) / sin(acos 0.1) would be pennated beyond it.
MAXIMUM_PENNATION_ANGLE = math.acos(0.1)
# Fibers shorter than half their optimal length produce no active force
# (Zajac 1989): the published tool drops such poses.
MINIMUM_NORMALIZED_FIBER_LENGTH = 0.5


def minimum_normalized_fiber_length(pennation_angle_at_optimal: float) -> float:
    return max(MINIMUM_NORMALIZED_FIBER_LENGTH,
               math.sin(pennation_angle_at_optimal) / math.sin(MAXIMUM_PENNATION_ANGLE))


def grid_lengths(skeleton: Skeleton, grid: PoseGrid, muscles: Iterable[str],
                 chunk: int = CHUNK) -> dict[str, np.ndarray]:
    """Musculotendon lengths (grid.size,) of ``muscles`` over the grid; other
    coordinates at their defaults, couplers applied."""
    muscles = list(muscles)
    poses = grid.poses()
    result = {name: np.empty(grid.size) for name in muscles}
    for start in range(0, grid.size, chunk):
        block = poses[start:start + chunk]
        given = {name: block[:, j] for j, name in enumerate(grid.coordinates)}
        coordinates = coordinate_values(skeleton, given, block.shape[0])
        for name, lengths in musculotendon_lengths(skeleton, coordinates, muscles).items():
            result[name][start:start + chunk] = lengths
    return result


@dataclass(frozen=True)
class ReferenceSample:
    muscle: str
    grid: PoseGrid
    musculotendon_length: np.ndarray  # (n,)
    equilibrium: object  # muscleopt.mechanics.EquilibriumResult over the n poses
    minimum_normalized_fiber_length: float
    used: np.ndarray  # (n,) bool: poses that enter the fit
    not_converged: int  # poses dropped because no equilibrium was found

    @property
    def fiber_on_tendon(self) -> np.ndarray:
        """l~m cos(alpha) in every pose (n,)."""
        e = self.equilibrium
        return np.asarray(e.normalized_fiber_length) * np.cos(e.pennation_angle)


def sample_reference(skeleton: Skeleton, grid: PoseGrid, muscles: Iterable[str],
                     activation: float = 1.0, fiber_range: tuple[float, float] | None = None,
                     lengths: dict[str, np.ndarray] | None = None) -> dict[str, ReferenceSample]:
    from muscleopt.mechanics import equilibrate

    muscles = list(muscles)
    if lengths is None:
        lengths = grid_lengths(skeleton, grid, muscles)
    samples = {}
    for name in muscles:
        muscle = skeleton.model.muscles[name]
        equilibrium = equilibrate(muscle, lengths[name], activation)
        lowest = minimum_normalized_fiber_length(muscle.pennation_angle_at_optimal)
        fiber = equilibrium.normalized_fiber_length
        # A path OpenSim cannot wrap in a pose has no length there (NaN, as in
        # OpenSim's WrapEllipsoid); such poses cannot enter the fit.
        converged = np.asarray(equilibrium.converged, dtype=bool) & np.isfinite(lengths[name])
        used = converged & (fiber > lowest)
        if fiber_range is not None:
            used &= (fiber >= fiber_range[0]) & (fiber <= fiber_range[1])
        samples[name] = ReferenceSample(name, grid, lengths[name], equilibrium, lowest, used,
                                        int(np.count_nonzero(~converged)))
    return samples
