"""Which independent, unlocked coordinates a muscle spans.

Candidates are the coordinates of the joints on the tree paths joining every
body the muscle touches (path points and wrap objects) through their lowest
common ancestor — so a path from torso to femur, or across two branches,
works — plus the coordinates that drive moving or conditional path points.
A dependent (coupled) coordinate resolves to its independent coordinate;
locked ones are skipped. A candidate is kept only if the muscle's length
actually changes over the coordinate's range (others at their defaults).

Units: metres, radians.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np

from muscleopt.kinematics.skeleton import Skeleton, coordinate_values
from muscleopt.model.description import Model, Muscle
from muscleopt.paths.coordinates import path_coordinates
from muscleopt.paths.length import musculotendon_lengths

# A coordinate that changes the length by less than this over its range is
# not spanned (1 nm: far below any physiological effect, far above round-off).
LENGTH_CHANGE_TOLERANCE = 1e-9
_PROBE_POINTS = 9
_RANDOM_BACKGROUNDS = 3
_BACKGROUND_SEED = 2016


@dataclass(frozen=True)
class SpannedCoordinates:
    """The coordinates a muscle spans and the candidates skipped, with why."""

    muscle: str
    coordinates: tuple[str, ...]  # independent, unlocked, confirmed
    skipped: tuple[tuple[str, str], ...]  # (coordinate, reason)


def candidate_coordinates(model: Model, muscle: Muscle) -> tuple[list[str], list[tuple[str, str]]]:
    raw = path_coordinates(model, muscle)
    candidates: list[str] = []
    skipped: list[tuple[str, str]] = []
    for name in raw:
        resolved = name
        seen = set()
        while (coupler := model.coupler_of(resolved)) is not None and resolved not in seen:
            seen.add(resolved)
            resolved = coupler.independents[0]
        if resolved in candidates or any(s[0] == resolved for s in skipped):
            continue
        if model.coordinates[resolved].locked:
            reason = "locked" if resolved == name else f"locked (independent of {name})"
            skipped.append((resolved, reason))
            continue
        candidates.append(resolved)
    return candidates, skipped


def _length_changes(skeleton: Skeleton, muscle_names: list[str], swept: list[str],
                    backgrounds: list[dict[str, float]]) -> dict[str, np.ndarray]:
    """How much each muscle's length changes as each coordinate of ``swept``
    sweeps its range with the other coordinates at each background's values
    (a background gives every candidate a value): the largest change over the
    backgrounds. All probes of all the muscles go through one batch of poses
    (the poses depend only on the coordinates, not on the muscle)."""
    model = skeleton.model
    blocks = [(name, background) for background in backgrounds for name in swept]
    count = _PROBE_POINTS * len(blocks)
    given = {name: np.empty(count) for name in backgrounds[0]}
    for b, (name, background) in enumerate(blocks):
        rows = slice(b * _PROBE_POINTS, (b + 1) * _PROBE_POINTS)
        for other, value in background.items():
            given[other][rows] = value
        given[name][rows] = np.linspace(*model.coordinates[name].range, _PROBE_POINTS)
    coordinates = coordinate_values(skeleton, given, count)
    changes = {}
    for muscle_name, lengths in musculotendon_lengths(skeleton, coordinates, muscle_names).items():
        lengths = lengths.reshape(len(backgrounds), len(swept), _PROBE_POINTS)
        # NaN (a path that cannot wrap in some probe pose) counts as no information.
        with np.errstate(invalid="ignore"):
            spans = np.nan_to_num(np.nanmax(lengths, axis=2) - np.nanmin(lengths, axis=2), nan=0.0)
        changes[muscle_name] = spans.max(axis=0)
    return changes


def _confirm(skeleton: Skeleton, muscle_names: list[str],
             candidates: list[str]) -> dict[str, list[bool]]:
    """Whether each candidate changes each muscle's length (muscles with the
    same candidates): first with the others at their defaults; a candidate
    that seems not to is probed again with the others at fixed pseudo-random
    values, so that a coordinate whose effect vanishes only in the default
    pose is not missed."""
    model = skeleton.model
    defaults = {name: model.coordinates[name].default_value for name in candidates}
    changes = {muscle: list(change) for muscle, change in
               _length_changes(skeleton, muscle_names, candidates, [defaults]).items()}
    doubtful: dict[tuple[str, ...], list[str]] = {}  # the doubtful candidates -> muscles
    for muscle in muscle_names:
        names = tuple(name for name, change in zip(candidates, changes[muscle])
                      if not change > LENGTH_CHANGE_TOLERANCE)
        if names:
            doubtful.setdefault(names, []).append(muscle)
    if doubtful:
        generator = np.random.default_rng(_BACKGROUND_SEED)
        backgrounds = [{name: generator.uniform(*model.coordinates[name].range)
                        for name in candidates} for _ in range(_RANDOM_BACKGROUNDS)]
        for names, muscles in doubtful.items():
            for muscle, again in _length_changes(skeleton, muscles, list(names),
                                                 backgrounds).items():
                again = dict(zip(names, again))
                changes[muscle] = [again.get(name, change)
                                   for name, change in zip(candidates, changes[muscle])]
    return {muscle: [change > LENGTH_CHANGE_TOLERANCE for change in changes[muscle]]
            for muscle in muscle_names}


def spanned_coordinates(skeleton: Skeleton, muscle_name: str,
                        restrict: set[str] | None = None) -> SpannedCoordinates:
    return spanned_coordinates_of(skeleton, [muscle_name], restrict)[muscle_name]


def spanned_coordinates_of(skeleton: Skeleton, muscle_names: Iterable[str],
                           restrict: set[str] | None = None,
                           known: Callable[[str], None] | None = None
                           ) -> dict[str, SpannedCoordinates]:
    """``spanned_coordinates`` of several muscles, those with the same
    candidates probed together (one batch of poses: most of a model's muscles
    share their candidates with others). ``known(name)`` is called as each
    muscle's span is known."""
    model = skeleton.model
    muscle_names = list(muscle_names)
    prepared: dict[str, tuple[list[str], list[tuple[str, str]]]] = {}
    groups: dict[tuple[str, ...], list[str]] = {}
    for muscle_name in muscle_names:
        candidates, skipped = candidate_coordinates(model, model.muscles[muscle_name])
        if restrict is not None:
            for name in candidates:
                if name not in restrict:
                    skipped.append((name, "not among the requested coordinates"))
            candidates = [name for name in candidates if name in restrict]
        prepared[muscle_name] = candidates, skipped
        if candidates:
            groups.setdefault(tuple(candidates), []).append(muscle_name)
    confirmed: dict[str, list[str]] = {name: [] for name in muscle_names}
    for candidates, members in groups.items():
        for muscle_name, changes in _confirm(skeleton, members, list(candidates)).items():
            skipped = prepared[muscle_name][1]
            for name, changed in zip(candidates, changes):
                if changed:
                    confirmed[muscle_name].append(name)
                else:
                    skipped.append((name, "does not change the muscle's length"))
        if known is not None:
            for muscle_name in members:
                known(muscle_name)
    if known is not None:
        for muscle_name in muscle_names:
            if not prepared[muscle_name][0]:
                known(muscle_name)
    return {name: SpannedCoordinates(name, tuple(confirmed[name]), tuple(prepared[name][1]))
            for name in muscle_names}
