"""Pose designs: the poses at which the muscles spanning a set of coordinates
are sampled.

A ``grid`` design is the paper's full-factorial grid (n_eval evenly spaced
values per coordinate, end points included; every combination, the first
coordinate slowest). Its size grows as n_eval^k, so beyond a pose budget a
``sobol`` design takes its place: a scrambled Sobol' sequence (low
discrepancy, quasi-random; Owen scrambling with a fixed seed, so every run
samples the same poses) over the same ranges, of a power-of-two size (the
sizes at which its balance properties hold).

A design is plain data; ``poses(start, stop)`` computes any block of rows
from their indices (grid rows by unravelling the index, Sobol rows by
fast-forwarding the sequence), so no design is ever held in memory whole.
Pose counts are Python integers: n_eval may be arbitrarily large.

Units: radians for rotational coordinates, metres for translational ones;
``min_increment`` is in radians.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Iterable, Iterator, Sequence

import numpy as np

from muscleopt.model.description import Model

GRID, SOBOL, AUTO = "grid", "sobol", "auto"
SOBOL_SEED = 20161  # fixed: one design per (coordinates, size), run after run


@dataclass(frozen=True)
class PoseDesign:
    """A pose design over coordinates: a grid or Sobol points within their ranges."""

    coordinates: tuple[str, ...]
    kind: str  # grid | sobol
    size: int  # number of poses
    ranges: tuple[tuple[float, float], ...]  # [low, high] of each coordinate
    values: tuple[np.ndarray, ...] = ()  # grid: the sampled values of each coordinate
    seed: int = SOBOL_SEED  # sobol: the scrambling seed

    def poses(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """(stop - start, n_coordinates): the design's rows start..stop-1."""
        stop = self.size if stop is None else min(stop, self.size)
        start = min(max(start, 0), stop)
        count = stop - start
        if not self.coordinates:
            return np.zeros((count, 0))
        if self.kind == GRID:
            shape = tuple(v.size for v in self.values)
            indices = np.unravel_index(np.arange(start, stop, dtype=np.int64), shape)
            return np.stack([v[i] for v, i in zip(self.values, indices)], axis=1)
        unit = _sobol_rows(len(self.coordinates), self.seed, start, count)
        low, high = np.array(self.ranges, dtype=float).T
        return low + unit * (high - low)

    def given(self, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
        """The rows start..stop-1 as {coordinate: values}."""
        poses = self.poses(start, stop)
        return {name: poses[:, j] for j, name in enumerate(self.coordinates)}

    def blocks(self, chunk: int) -> Iterator[tuple[int, int]]:
        """(start, stop) of consecutive blocks of at most ``chunk`` rows."""
        for start in range(0, self.size, chunk):
            yield start, min(start + chunk, self.size)


def _sobol_rows(dimension: int, seed: int, start: int, count: int) -> np.ndarray:
    from scipy.stats import qmc  # imported only when a Sobol design is sampled

    try:
        engine = qmc.Sobol(dimension, scramble=True, rng=seed)
    except TypeError:  # scipy < 1.15 calls it seed
        engine = qmc.Sobol(dimension, scramble=True, seed=seed)
    with warnings.catch_warnings():
        # Blocks of a power-of-two design need not start at a power of two;
        # the design as a whole keeps the balance properties scipy warns about.
        warnings.simplefilter("ignore", UserWarning)
        if start:
            engine.fast_forward(start)
        return engine.random(count)


def sample_count(low: float, high: float, n_eval: int, min_increment: float | None = None,
                 rotational: bool = True) -> int:
    """How many values ``coordinate_samples`` takes over [low, high]."""
    if high <= low:
        return 1
    if min_increment and rotational:
        return max(2, min(n_eval, int(np.floor((high - low) / min_increment + 1e-9)) + 1))
    return n_eval


def coordinate_samples(low: float, high: float, n_eval: int, min_increment: float | None = None,
                       rotational: bool = True) -> np.ndarray:
    """``n_eval`` evenly spaced values over [low, high], end points included;
    fewer when that would space them closer than ``min_increment``
    (rotational coordinates only)."""
    if high <= low:
        return np.array([low])
    return np.linspace(low, high, sample_count(low, high, n_eval, min_increment, rotational))


def _ranges(model: Model, coordinates: Sequence[str]) -> tuple[tuple[float, float], ...]:
    return tuple((float(model.coordinates[c].range[0]), float(model.coordinates[c].range[1]))
                 for c in coordinates)


def _rotational(model: Model, name: str) -> bool:
    return model.coordinates[name].motion_type != "translational"


def grid_counts(model: Model, coordinates: Sequence[str], n_eval: int,
                min_increment: float | None = None) -> tuple[int, ...]:
    """Values per coordinate of the full grid (nothing is allocated)."""
    return tuple(sample_count(*model.coordinates[c].range, n_eval, min_increment,
                              _rotational(model, c)) for c in coordinates)


def grid_size(model: Model, coordinates: Sequence[str], n_eval: int,
              min_increment: float | None = None) -> int:
    return math.prod(grid_counts(model, coordinates, n_eval, min_increment))


def pose_grid(model: Model, coordinates: Sequence[str], n_eval: int,
              min_increment: float | None = None) -> PoseDesign:
    """The paper's full-factorial grid over the coordinates' ranges."""
    coordinates = tuple(coordinates)
    values = tuple(coordinate_samples(*model.coordinates[c].range, n_eval, min_increment,
                                      _rotational(model, c)) for c in coordinates)
    return PoseDesign(coordinates, GRID, math.prod(v.size for v in values),
                      _ranges(model, coordinates), values)


def sobol_design(model: Model, coordinates: Sequence[str], size: int,
                 seed: int = SOBOL_SEED) -> PoseDesign:
    """A scrambled Sobol' design of ``size`` poses (a power of two) over the
    coordinates' ranges."""
    if size < 1 or size & (size - 1):
        raise ValueError(f"a Sobol design's size must be a power of two, got {size}")
    coordinates = tuple(coordinates)
    return PoseDesign(coordinates, SOBOL, size, _ranges(model, coordinates), seed=seed)


def sobol_size(max_poses: int) -> int:
    """The largest power of two within the budget."""
    return 1 << (max_poses.bit_length() - 1)


def largest_fitting_n_eval(model: Model, coordinates: Sequence[str], n_eval: int,
                           min_increment: float | None, max_poses: int) -> int | None:
    """The largest n below ``n_eval`` whose grid fits ``max_poses`` (None if
    not even 2 does). Grid sizes grow with n, so bisect."""
    def fits(n):
        return grid_size(model, coordinates, n, min_increment) <= max_poses

    if not fits(2):
        return None
    low, high = 2, n_eval  # fits(low), not fits(high)
    while high - low > 1:
        middle = (low + high) // 2
        low, high = (middle, high) if fits(middle) else (low, middle)
    return low


def pose_design(model: Model, coordinates: Sequence[str], n_eval: int,
                min_increment: float | None, sampling: str, max_poses: int) -> PoseDesign:
    """The design ``sampling`` asks for: ``grid`` always the full grid (the
    caller checks the budget first), ``sobol`` always Sobol, ``auto`` the grid
    when it fits ``max_poses``, otherwise Sobol."""
    if sampling == GRID or (sampling == AUTO
                            and grid_size(model, coordinates, n_eval, min_increment) <= max_poses):
        return pose_grid(model, coordinates, n_eval, min_increment)
    return sobol_design(model, coordinates, sobol_size(max_poses))


def design_label(designs: Iterable[PoseDesign], n_eval: int) -> str:
    """How a run chose its poses, for file names: ``N<n_eval>`` for grids,
    ``S<size>`` for Sobol designs, joined by ``_`` when it used both
    (``auto`` with some groups over the budget): N10, S65536, N10_S65536."""
    designs = list(designs)
    grids = not designs or any(design.kind == GRID for design in designs)
    sobol_sizes = sorted({design.size for design in designs if design.kind == SOBOL})
    return "_".join(([f"N{n_eval}"] if grids else []) + [f"S{size}" for size in sobol_sizes])
