"""musculotendon_lengths batches what it can (placements once, all fixed
points of a body at once, the unwrapped muscles' straight lengths together,
placements and axis functions computed once when a pose-independent); the
batching must not change a bit: a muscle's length equals the one-muscle path
(path_points, straight_path_length, wrap_frame: what moment_arms uses), and a
pose's length does not depend on the other poses of the call."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import SHARED_PARAMS
from opensim_poses import random_independent_values
from muscleopt.io import read_osim
from muscleopt.kinematics.skeleton import (body_placements, build_skeleton, configurations,
                                           coordinate_values)
from muscleopt.paths.length import muscle_length, musculotendon_lengths


def _model(path):
    model = read_osim(path)
    if not model.muscles:
        pytest.skip("no muscles")
    return model, build_skeleton(model)


@pytest.mark.parametrize("path", SHARED_PARAMS)
def test_batched_lengths_equal_the_one_muscle_path_bit_for_bit(path, rng):
    model, skeleton = _model(path)
    count = 40
    coordinates = coordinate_values(skeleton, random_independent_values(model, rng, count), count)
    batched = musculotendon_lengths(skeleton, coordinates)
    placements = body_placements(skeleton, configurations(skeleton, coordinates))
    for name, muscle in model.muscles.items():
        alone = muscle_length(skeleton, muscle, coordinates, placements)
        np.testing.assert_array_equal(batched[name], alone, err_msg=name)


def _recorded(monkeypatch, skeleton, coordinates, names):
    """Lengths, with the wrap engine's inputs recorded (muscle -> points,
    active, frames) and zeros for its lengths: the engine is not ours (its
    ellipsoid is not pose-independent to the bit)."""
    import muscleopt.paths.length as length

    seen = []

    def engine(points, active, wraps, frames):
        seen.append((points, active, frames))
        return np.zeros(points.shape[0])

    monkeypatch.setattr(length, "wrapped_path_length", engine)
    lengths = musculotendon_lengths(skeleton, coordinates, names)
    monkeypatch.undo()
    wrapped = [n for n in names if any(skeleton.model.wrap_objects[w.wrap_object].active
                                       for w in skeleton.model.muscles[n].wraps)]
    assert len(seen) == len(wrapped)
    return lengths, dict(zip(wrapped, seen))


def _assert_rows_equal(a, b, rows, name):
    """Every array of the nested ``a`` equals rows ``rows`` of ``b``'s."""
    if isinstance(a, (tuple, list)):
        for x, y in zip(a, b, strict=True):
            _assert_rows_equal(x, y, rows, name)
        return
    np.testing.assert_array_equal(a, b[rows], err_msg=name)


@pytest.mark.parametrize("path", SHARED_PARAMS)
def test_a_poses_length_does_not_depend_on_the_other_poses(path, rng, monkeypatch):
    model, skeleton = _model(path)
    count = 30
    varying = random_independent_values(model, rng, count)
    first = next(iter(varying))
    # A design block: one coordinate varies, the others keep their defaults
    # (constant columns: placements and functions evaluated once, broadcast).
    design = coordinate_values(skeleton, {first: varying[first]}, count)
    # The same poses among random ones (nothing constant), and one pose alone.
    mixed = np.concatenate([design, coordinate_values(skeleton, varying, count)])
    names = list(model.muscles)
    some = names[::3]
    in_design, engine_design = _recorded(monkeypatch, skeleton, design, names)
    in_mixed, engine_mixed = _recorded(monkeypatch, skeleton, mixed, names)
    alone, engine_alone = _recorded(monkeypatch, skeleton, design[7:8], names)
    subset, engine_subset = _recorded(monkeypatch, skeleton, mixed, some)
    for name in names:
        _assert_rows_equal(in_design[name], in_mixed[name], slice(0, count), name)
        _assert_rows_equal(alone[name], in_design[name], slice(7, 8), name)
    for name, inputs in engine_design.items():
        _assert_rows_equal(inputs, engine_mixed[name], slice(0, count), name)
        _assert_rows_equal(engine_alone[name], inputs, slice(7, 8), name)
    for name in some:  # a subset of the muscles gets the same bits as all of them
        _assert_rows_equal(subset[name], in_mixed[name], slice(None), name)
    for name, inputs in engine_subset.items():
        _assert_rows_equal(inputs, engine_mixed[name], slice(None), name)
