"""Full-factorial grids of poses over the ranges of a set of coordinates.

Units: radians for rotational coordinates, metres for translational ones;
``min_increment`` is in radians (the CLI takes degrees).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muscleopt.model.description import Model


@dataclass(frozen=True)
class PoseGrid:
    coordinates: tuple[str, ...]
    values: tuple[np.ndarray, ...]  # the sampled values of each coordinate

    @property
    def size(self) -> int:
        return int(np.prod([v.size for v in self.values])) if self.values else 1

    def poses(self) -> np.ndarray:
        """(size, n_coordinates): every combination, the first coordinate slowest."""
        if not self.values:
            return np.zeros((1, 0))
        mesh = np.meshgrid(*self.values, indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)

    def given(self) -> dict[str, np.ndarray]:
        poses = self.poses()
        return {name: poses[:, j] for j, name in enumerate(self.coordinates)}


def coordinate_samples(low: float, high: float, n_eval: int, min_increment: float | None = None,
                       rotational: bool = True) -> np.ndarray:
    """``n_eval`` evenly spaced values over [low, high], end points included;
    fewer when that would space them closer than ``min_increment``
    (rotational coordinates only)."""
    if high <= low:
        return np.array([low])
    count = n_eval
    if min_increment and rotational:
        count = max(2, min(n_eval, int(np.floor((high - low) / min_increment + 1e-9)) + 1))
    return np.linspace(low, high, count)


def pose_grid(model: Model, coordinates, n_eval: int, min_increment: float | None = None) -> PoseGrid:
    values = []
    for name in coordinates:
        coordinate = model.coordinates[name]
        values.append(coordinate_samples(*coordinate.range, n_eval, min_increment,
                                         coordinate.motion_type != "translational"))
    return PoseGrid(tuple(coordinates), tuple(values))
