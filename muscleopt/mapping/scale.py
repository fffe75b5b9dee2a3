"""Estimate the optimal fiber length and tendon slack length of a target
model's muscles from a reference model (Modenese et al. 2016).

``scale(reference, target, ...)`` returns a ``ScaleResult``: one
``MuscleResult`` per reference muscle (values, method, diagnostics,
warnings), the report as a pandas DataFrame, and the bytes of the target file
with the new values. Nothing is written or printed here.

Units: metres, radians.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

from muscleopt.errors import UserError
from muscleopt.kinematics.skeleton import build_skeleton
from muscleopt.mapping.coordinates import SpannedCoordinates, spanned_coordinates_of
from muscleopt.mapping.fit import LinearFit, dominant_poses, fit_parameters
from muscleopt.mapping.result import OPTIMIZED, SKIPPED, MuscleResult, ScaleResult  # noqa: F401 (re-exported)
from muscleopt.mapping.design import (GRID, PoseDesign, grid_size, largest_fitting_n_eval,
                                      pose_design)
from muscleopt.mapping.sampling import (ReferenceSample, design_lengths, kept_poses_rule,
                                        sample_reference)
from muscleopt.mapping.selection import select_names
from muscleopt.mechanics.muscles import (equilibrate, equilibrium_fiber_length, length_columns,
                                         mechanics_of, muscle_type, signed_tendon_length)
from muscleopt.mapping.settings import PoseBudgetError, ScaleSettings, resolve_settings
from muscleopt.model.description import Model
from muscleopt.paths.length import compiled_wrap_savings
from muscleopt.paths.wrapping import load_compiled_kernels_if_they_pay

if TYPE_CHECKING:  # only named here: a plain scale reads no muscle map (csv, io.files)
    from muscleopt.mapping.names import MirrorPattern, MuscleMap


def _load(model) -> Model:
    if isinstance(model, Model):
        return model
    from muscleopt.io.models import read_model
    return read_model(model)


@dataclass(frozen=True)
class ReferencePlan:
    """Everything a scaling needs from the reference, independent of any
    target: the spanned coordinates of each muscle, the muscles grouped by
    the coordinates they span, each group's pose design and the muscles'
    equilibrated samples. Compute it once and map it onto many targets
    (``scale_many``)."""

    model: Model
    settings: ScaleSettings
    muscles: tuple[str, ...]  # the chosen reference muscles, in model order
    spans: Mapping[str, SpannedCoordinates]
    groups: Mapping[tuple[str, ...], tuple[str, ...]]  # coordinates -> muscles
    designs: Mapping[tuple[str, ...], PoseDesign]
    samples: Mapping[str, ReferenceSample]
    seconds: float


def plan_reference(reference, settings: ScaleSettings | None = None, *,
                   progress: Callable[[int, int], None] | None = None,
                   designs_known: Callable[[Mapping[tuple[str, ...], PoseDesign]], None]
                   | None = None, targets: int = 0, **options) -> ReferencePlan:
    """Sample and equilibrate the reference's muscles. ``settings`` (or
    keyword ``options``, ScaleSettings fields, applied over it) as for
    ``scale``; ``progress(done, total)`` counts the muscles whose spanned
    coordinates are known, then those sampled (so a long first step shows too);
    ``designs_known(designs)`` is called once the pose designs are chosen,
    before any sampling (the CLI names its default output by them).
    ``targets``: how many targets this process will map the plan onto (their
    wraps taken as the reference's), for deciding whether the compiled wrap
    kernels pay their start-up (muscleopt.paths.wrapping.kernels_would_pay)."""
    started = time.perf_counter()
    settings = resolve_settings(settings, options)
    model = _load(reference)
    layout = plan_layout(model, settings, progress)
    skeleton, chosen, spans, groups, designs = (layout.skeleton, layout.muscles, layout.spans,
                                                layout.groups, layout.designs)
    if designs_known is not None:
        designs_known(designs)
    poses = {name: designs[coordinates].size for coordinates, names in groups.items()
             for name in names}
    load_compiled_kernels_if_they_pay(compiled_wrap_savings(model, poses) * (1 + targets))
    samples = {}
    for coordinate_names, names in groups.items():
        samples.update(sample_reference(skeleton, designs[coordinate_names], names,
                                        settings.activation, settings.fiber_range))
        if progress is not None:  # muscles without a span count as sampled
            progress(2 * len(chosen) - sum(len(n) for n in groups.values()) + len(samples),
                     2 * len(chosen))
    return ReferencePlan(model, settings, chosen, spans, groups, designs, samples,
                         time.perf_counter() - started)


@dataclass(frozen=True)
class PlanLayout:
    """What a plan is before any sampling: the chosen muscles, their spanned
    coordinates, the groups and the groups' pose designs. Cheap to compute
    (no equilibrium), so a cached plan is checked against it."""

    skeleton: object  # muscleopt.kinematics.skeleton.Skeleton
    muscles: tuple[str, ...]
    spans: Mapping[str, SpannedCoordinates]
    groups: Mapping[tuple[str, ...], tuple[str, ...]]
    designs: Mapping[tuple[str, ...], PoseDesign]


def plan_layout(model: Model, settings: ScaleSettings,
                progress: Callable[[int, int], None] | None = None) -> PlanLayout:
    """The layout ``plan_reference`` samples: muscles chosen by the settings,
    grouped by the coordinates they span, one pose design a group (the grid's
    pose budget checked before any sampling). ``progress(done, 2 * muscles)``
    counts the muscles whose spans are known (the first half of a plan)."""
    where = "the reference model"
    chosen = select_names(list(model.muscles), settings.muscles, "muscle", where)
    restrict = None
    if settings.coordinates is not None:
        restrict = set(select_names(list(model.coordinates), settings.coordinates, "coordinate",
                                    where))
    skeleton = build_skeleton(model)
    spans_known = 0

    def known(_name):
        nonlocal spans_known
        spans_known += 1
        if progress is not None:
            progress(spans_known, 2 * len(chosen))

    spans = spanned_coordinates_of(skeleton, chosen, restrict, known)
    groups: dict[tuple[str, ...], list[str]] = {}
    for name in chosen:
        if spans[name].coordinates:
            groups.setdefault(spans[name].coordinates, []).append(name)
    if settings.sampling == GRID:
        _check_budget(model, groups, settings)  # before any sampling
    designs = {coordinate_names: pose_design(model, coordinate_names, settings.n_eval,
                                             settings.min_increment, settings.sampling,
                                             settings.max_poses)
               for coordinate_names in groups}
    return PlanLayout(skeleton, tuple(chosen), spans, {k: tuple(v) for k, v in groups.items()},
                      designs)


def _check_budget(model: Model, groups: Mapping[tuple[str, ...], Sequence[str]],
                  settings: ScaleSettings) -> None:
    """Refuse a requested grid larger than the pose budget, saying which
    muscles, over which coordinates, how many poses, and which n_eval fits."""
    over = []
    for coordinates, names in groups.items():
        poses = grid_size(model, coordinates, settings.n_eval, settings.min_increment)
        if poses > settings.max_poses:
            over.append((coordinates, tuple(names), poses))
    if not over:
        return
    fitting = [largest_fitting_n_eval(model, c, settings.n_eval, settings.min_increment,
                                      settings.max_poses) for c, _, _ in over]
    fits = None if None in fitting else min(fitting)
    described = "; ".join(f"{', '.join(names)} over {len(c)} coordinates ({', '.join(c)}): "
                          f"the full grid has {_count(poses)} poses" for c, names, poses in over)
    advice = (f"n_eval {fits} fits" if fits is not None
              else "no n_eval fits (2 points per coordinate are already too many)")
    message = (f"{described}, over the pose budget of {settings.max_poses:,} per muscle group; "
               f"{advice}; or sample with Sobol (sampling auto or sobol), or raise the budget "
               f"(max poses)")
    largest = max(over, key=lambda o: o[2])
    raise PoseBudgetError(message, tuple(n for _, names, _ in over for n in names), largest[0],
                          largest[2], settings.max_poses, fits)


def _count(number: int) -> str:
    """1,000,000 or, past 15 digits, 1.00e+160 (a Python int may not fit a float)."""
    digits = str(number)
    if len(digits) <= 15:
        return f"{number:,}"
    return f"{digits[0]}.{digits[1:3]}e+{len(digits) - 1}"


def map_onto(plan: ReferencePlan, target,
             progress: Callable[[int, int], None] | None = None,
             muscle_map: MuscleMap | None = None,
             symmetric: MirrorPattern | None = None) -> ScaleResult:
    """Fit the target's parameters to a reference plan. ``muscle_map``
    (muscleopt.mapping.names.read_muscle_map) names the target muscle of a
    reference muscle where the names differ; the others match by name.
    ``symmetric``: mirrored muscles (muscleopt.mapping.names.MirrorPattern)
    get one pair of values, fitted on both sides' poses; each side reports
    its own residual."""
    started = time.perf_counter()
    reference_model, target_model = plan.model, _load(target)
    pairs = {}
    if muscle_map is not None:
        muscle_map.check(reference_model.muscles, target_model.muscles)
        pairs = muscle_map.pairs()
    target_of = {name: pairs.get(name, name) for name in plan.muscles}
    target_skeleton = build_skeleton(target_model)
    results: dict[str, MuscleResult] = {}
    for name in plan.muscles:
        muscle, span = reference_model.muscles[name], plan.spans[name]
        renamed = dict(target_name=target_of[name]) if target_of[name] != name else {}
        if target_of[name] not in target_model.muscles:
            results[name] = MuscleResult(name, muscle.type, SKIPPED, "not in the target model")
            continue
        # Skipped before any fit: the report still shows the values the muscle keeps.
        own = target_model.muscles[target_of[name]]
        known = dict(coordinates=span.coordinates,
                     reference_optimal_fiber_length=muscle.optimal_fiber_length,
                     reference_tendon_slack_length=muscle.tendon_slack_length,
                     target_optimal_fiber_length_before=own.optimal_fiber_length,
                     target_tendon_slack_length_before=own.tendon_slack_length, **renamed)
        if not span.coordinates:
            detail = "; ".join(f"{c}: {r}" for c, r in span.skipped) or "no joint between its bodies"
            results[name] = MuscleResult(name, own.type, SKIPPED,
                                         f"spans no unlocked coordinate ({detail})", **known)
        elif missing := [c for c in span.coordinates if c not in target_model.coordinates]:
            results[name] = MuscleResult(name, own.type, SKIPPED,
                                         f"spans {', '.join(missing)}, which the target lacks",
                                         **known)
        elif fixed := immovable_coordinates(target_model, span.coordinates, "the target"):
            results[name] = MuscleResult(name, own.type, SKIPPED, f"spans {fixed}", **known)
    # The target's wraps may pay the compiled kernels by themselves (a plan
    # from the cache did not count them).
    load_compiled_kernels_if_they_pay(compiled_wrap_savings(
        target_model, {target_of[n]: plan.designs[c].size for c, names in plan.groups.items()
                       for n in names if n not in results}))
    done, evaluated = 0, 0
    total = sum(1 for names in plan.groups.values() for n in names if n not in results)
    mirrors = symmetric.pairs(plan.muscles) if symmetric is not None else {}
    lengths: dict[str, np.ndarray] = {}
    range_warnings: dict[str, tuple[str, ...]] = {}
    for coordinate_names, names in plan.groups.items():
        names = [n for n in names if n not in results]
        if not names:
            continue
        design = plan.designs[coordinate_names]
        evaluated += design.size * 2
        group_lengths = design_lengths(target_skeleton, design, [target_of[n] for n in names])
        warned = _range_warnings(reference_model, target_model, coordinate_names)
        for name in names:
            lengths[name], range_warnings[name] = group_lengths[target_of[name]], warned
    settings = plan.settings

    def system(name):
        return _system(reference_model.muscles[name], target_model.muscles[target_of[name]],
                       plan.samples[name], lengths[name], settings.activation)

    for coordinate_names, names in plan.groups.items():
        for name in [n for n in names if n not in results]:
            mirror = mirrors.get(name)
            # Fitted jointly with its mirror on both sides' poses, when the mirror can be.
            partner = system(mirror) if mirror in lengths else None
            results[name] = _fit_muscle(reference_model, target_model, plan.samples[name],
                                        lengths[name], plan.spans[name], range_warnings[name],
                                        settings.fiber_range, settings.activation,
                                        target_of[name], partner=partner, mirror=mirror)
            done += 1
            if progress is not None:
                progress(done, total)
    ordered = tuple(results[name] for name in plan.muscles)
    return ScaleResult(reference_model, target_model, plan.settings, ordered,
                       time.perf_counter() - started + plan.seconds, evaluated)


def immovable_coordinates(model: Model, coordinates: Sequence[str], where: str) -> str:
    """Which of ``coordinates`` (present in ``model``) cannot follow a
    sampled value there, in words ("" if all can): a locked coordinate stays
    at its default and a coupler's dependent follows its independent, so the
    model's lengths would not be those of the sampled poses."""
    driven = {coupler.dependent for coupler in model.couplers}
    locked = [c for c in coordinates if model.coordinates[c].locked]
    coupled = [c for c in coordinates if c in driven and c not in locked]
    said = ([f"{', '.join(locked)}, which {'is' if len(locked) == 1 else 'are'} locked in {where}"]
            if locked else [])
    if coupled:
        said.append(f"{', '.join(coupled)}, which a coupler drives in {where}")
    return "; ".join(said)


# Steps of each half of a scale's progress (the reference's plan, then the target's fit).
PROGRESS_STEPS = 1000


def progress_half(progress: Callable[[int, int], None], offset: int):
    """A ``progress(done, total)`` for one half of a run (``offset`` 0: the
    reference's plan, 1: the target's fit) that reports to ``progress`` on
    one scale of 2 * PROGRESS_STEPS, whatever each half counts."""
    return lambda done, total: progress(
        round(PROGRESS_STEPS * (offset + (done / total if total else 1.0))), 2 * PROGRESS_STEPS)


def scale(reference, target, settings: ScaleSettings | None = None, *,
          progress: Callable[[int, int], None] | None = None, **options) -> ScaleResult:
    """Map the reference's muscle operating ranges onto the target.
    ``reference``/``target`` are paths or ``Model``s; ``settings`` a
    ``ScaleSettings`` (or its fields as keyword ``options``: ``n_eval``,
    ``muscles`` and ``coordinates`` as names or glob patterns,
    ``min_increment`` in radians, ``sampling`` grid | sobol | auto and its
    pose budget ``max_poses``, ...); ``progress(done, total)`` is called
    as muscles complete."""
    def halves(offset):
        return None if progress is None else progress_half(progress, offset)

    plan = plan_reference(reference, resolve_settings(settings, options), progress=halves(0),
                          targets=1)
    return map_onto(plan, target, halves(1))


def scale_many(reference, targets: Iterable, settings: ScaleSettings | None = None,
               **options) -> Iterator[ScaleResult]:
    """Scale many targets from one reference, sampling the reference once."""
    plan = plan_reference(reference, settings, targets=1, **options)
    for target in targets:
        yield map_onto(plan, target)


def _range_warnings(reference: Model, target: Model, coordinates) -> tuple[str, ...]:
    warnings = []
    for name in coordinates:
        ours, theirs = reference.coordinates[name].range, target.coordinates[name].range
        if not np.allclose(ours, theirs, rtol=0, atol=1e-12):
            warnings.append(f"{name}: target range [{theirs[0]:.6g}, {theirs[1]:.6g}] differs from "
                            f"the reference's [{ours[0]:.6g}, {ours[1]:.6g}]; the reference's is sampled")
    return tuple(warnings)


SPLIT_REFERENCE, SPLIT_TARGET = "reference", "target"


def _system(muscle, target_muscle, sample: ReferenceSample, target_length: np.ndarray,
            activation: float):
    """The muscle's rows of the linear system: (fiber column, tendon column,
    used poses, whether the reference's split (eq. 6) applies, warnings).
    Same type: the reference's own columns (eq. 6). Another type: the
    target's model splits its length at the reference's normalized fiber length."""
    warnings = []
    used = sample.used
    unwrappable = np.count_nonzero(used & ~np.isfinite(target_length))
    if unwrappable:
        warnings.append(f"{unwrappable} poses where the target's path has no length were dropped")
        used = used & np.isfinite(target_length)
    same_type = target_muscle.type == muscle.type
    if same_type:
        fiber_column, tendon_column = sample.fiber_on_tendon, sample.normalized_tendon_length
    else:
        fiber_column, tendon_column = np.full(used.size, np.nan), np.full(used.size, np.nan)
        fiber_column[used], tendon_column[used] = length_columns(
            target_muscle, sample.normalized_fiber_length[used], activation)
        unbalanced = np.count_nonzero(used & ~np.isfinite(tendon_column))
        if unbalanced:
            warnings.append(f"{unbalanced} poses where the target's tendon cannot carry its "
                            "fiber's force were dropped")
            used = used & np.isfinite(tendon_column)
        warnings.append(f"the target's muscle type {target_muscle.type} differs from the "
                        f"reference's {muscle.type}: the target's own model splits its length")
    return _System(fiber_column, tendon_column, target_length, sample, used, same_type,
                   tuple(warnings))


@dataclass(frozen=True)
class _System:
    """A muscle's linear system over its poses (see ``_system``)."""

    fiber_column: np.ndarray
    tendon_column: np.ndarray
    target_length: np.ndarray
    sample: ReferenceSample
    used: np.ndarray
    same_type: bool
    warnings: tuple[str, ...]

    def rows(self):
        """(fiber column, tendon column, target length, reference tendon
        length, reference musculotendon length) over the used poses."""
        u = self.used
        return (self.fiber_column[u], self.tendon_column[u], self.target_length[u],
                self.sample.tendon_length[u], self.sample.musculotendon_length[u])


def _fit_muscle(reference: Model, target: Model, sample: ReferenceSample,
                target_length: np.ndarray, span, range_warnings,
                fiber_range: tuple[float, float] | None = None,
                activation: float = 1.0, target_name: str | None = None,
                partner: _System | None = None, mirror: str | None = None) -> MuscleResult:
    muscle = reference.muscles[sample.muscle]
    target_name = target_name or sample.muscle
    target_muscle = target.muscles[target_name]
    warnings = list(range_warnings)
    base = dict(muscle=sample.muscle, type=target_muscle.type, coordinates=span.coordinates,
                target_name=target_name if target_name != sample.muscle else "",
                sampling=sample.design.kind, poses_sampled=sample.design.size,
                reference_optimal_fiber_length=muscle.optimal_fiber_length,
                reference_tendon_slack_length=muscle.tendon_slack_length,
                target_optimal_fiber_length_before=target_muscle.optimal_fiber_length,
                target_tendon_slack_length_before=target_muscle.tendon_slack_length)
    # What the readers noted about a muscle (MJCF: a lengthrange MuJoCo computed).
    warnings += [f"reference: {note}" for note in muscle.properties.get("notes", ())]
    warnings += [f"target: {note}" for note in target_muscle.properties.get("notes", ())]
    if sample.not_converged:
        warnings.append(f"{sample.not_converged} poses without an equilibrium were dropped")
    own = _system(muscle, target_muscle, sample, target_length, activation)
    warnings += own.warnings
    used, same_type = own.used, own.same_type
    base["split"] = SPLIT_REFERENCE if same_type else SPLIT_TARGET
    base["poses_used"] = int(np.count_nonzero(used))
    signed = signed_tendon_length(target_muscle.type)
    if np.count_nonzero(used) < 2:
        kept = int(np.count_nonzero(sample.used))
        if kept >= 2:  # the reference kept enough: the target's path lost them
            reason = (f"only {np.count_nonzero(used)} of the {kept} poses the reference keeps has "
                      "a length of the target's path")
        else:
            reason = f"only {kept} poses with {kept_poses_rule(sample, fiber_range)}"
        return MuscleResult(status=SKIPPED, reason=reason, warnings=tuple(warnings), **base)
    rows = own.rows()
    if partner is not None and np.count_nonzero(partner.used) >= 2:
        # One (l_o, l_s) for both sides: the two systems stacked in name order,
        # so that both muscles of a pair solve the same system (identical values).
        first, second = (own, partner) if sample.muscle < partner.sample.muscle else (partner, own)
        stacked = [np.concatenate(pair) for pair in zip(first.rows(), second.rows())]
        joint = fit_parameters(*stacked, signed_tendon=signed)
        residual = rows[0] * joint.optimal_fiber_length + rows[1] * joint.tendon_slack_length \
            - rows[2]
        sum_of_squares = float(residual @ residual)
        fit = replace(joint, sum_of_squares=sum_of_squares,
                      rmse=float(np.sqrt(sum_of_squares / residual.size)))
        warnings.append(f"fitted jointly with its mirror {mirror} on both sides' poses "
                        f"({stacked[0].size}); the residual is this side's")
    else:
        fit = fit_parameters(*rows, signed_tendon=signed)
    dominant = dominant_poses(rows[0] * fit.optimal_fiber_length
                              + rows[1] * fit.tendon_slack_length - rows[2])
    if dominant is not None:
        warnings.append(f"{dominant.count} of {dominant.poses} poses dominate the residual "
                        f"({1e3 * dominant.rmse:.3g} mm RMS, {1e3 * dominant.rmse_without:.3g} mm "
                        "without them): look at the paths there (a wrap on its far side?)")
    if fit.condition_number > 1e8:
        warnings.append(f"the system is ill-conditioned (condition number {fit.condition_number:.3g})")
    if fit.optimal_fiber_length <= 0 or (fit.tendon_slack_length <= 0 and not signed):
        return MuscleResult(status=SKIPPED, reason=f"no positive solution ({fit.reason})", fit=fit,
                            warnings=tuple(warnings), **base)
    # The residual as normalized fiber length (what assess measures) where the
    # target's model differs, or where it costs nothing (a rigid tendon). A
    # compliant target of the reference's own type would need a second
    # equilibrium per pose (as much CPU again as the fit: batch's targets);
    # there the length residual is the paper's measure and assess gives the rest.
    warnings += _outside_operating_range(target_muscle, fit, target_length, sample, activation)
    fiber_rmse = math.nan
    if not same_type or mechanics_of(target_muscle).rigid_tendon:
        fiber_rmse = _fiber_rmse(target_muscle, fit, target_length[used],
                                 sample.normalized_fiber_length[used], activation)
    return MuscleResult(status=OPTIMIZED, reason=fit.reason, fit=fit, warnings=tuple(warnings),
                        fiber_rmse=fiber_rmse, **base)


def _outside_operating_range(target_muscle, fit: LinearFit, target_length: np.ndarray,
                             sample: ReferenceSample, activation: float) -> list[str]:
    """A warning when the target's own normalized fiber length at the new
    values leaves the bounds its type checks (MuJoCo: lmin, lmax) anywhere on
    the reference's design, naming the poses (how many, the extremes and the
    pose of the worst)."""
    registered = muscle_type(target_muscle.type)
    if registered is None or registered.operating_bounds is None:
        return []
    low, high = registered.operating_bounds(target_muscle)
    finite = np.isfinite(target_length)
    fiber = np.full(target_length.size, np.nan)
    mechanics = mechanics_of(target_muscle, optimal_fiber_length=fit.optimal_fiber_length,
                             tendon_slack_length=fit.tendon_slack_length)
    if mechanics.rigid_tendon and mechanics.fiber_width == 0:
        # As the simulator computes it ((l - LT) / L0 for MuJoCo), not floored at 0.
        fiber[finite] = (target_length[finite] - fit.tendon_slack_length) / fit.optimal_fiber_length
    else:
        fiber[finite] = equilibrate(target_muscle, target_length[finite], activation,
                                    optimal_fiber_length=fit.optimal_fiber_length,
                                    tendon_slack_length=fit.tendon_slack_length
                                    ).normalized_fiber_length
    outside = finite & ((fiber < low) | (fiber > high))
    count = int(np.count_nonzero(outside))
    if not count:
        return []
    excess = np.where(fiber < low, low - fiber, fiber - high)
    worst = int(np.nanargmax(np.where(outside, excess, np.nan)))
    pose = sample.design.poses(worst, worst + 1)[0]
    where = ", ".join(f"{c}={v:.4g}" for c, v in zip(sample.design.coordinates, pose))
    return [f"normalized length outside [{low:g}, {high:g}] (lmin, lmax) at {count} of "
            f"{target_length.size} poses, from {np.nanmin(fiber[outside]):.4g} to "
            f"{np.nanmax(fiber[outside]):.4g}; the worst {fiber[worst]:.4g} at {where}"]


def _fiber_rmse(target_muscle, fit: LinearFit, target_length: np.ndarray,
                reference_fiber: np.ndarray, activation: float) -> float:
    """RMSE of the target's own normalized fiber length at the new values
    (its equilibrium at its lengths) against the reference's, over the poses
    where the target has an equilibrium: what assess computes."""
    fiber, converged = equilibrium_fiber_length(target_muscle, target_length, activation,
                                                optimal_fiber_length=fit.optimal_fiber_length,
                                                tendon_slack_length=fit.tendon_slack_length)
    fiber = np.asarray(fiber, dtype=float)
    ok = np.asarray(converged, dtype=bool) & np.isfinite(fiber)
    if not ok.any():
        return math.nan
    return float(np.sqrt(np.mean((reference_fiber[ok] - fiber[ok]) ** 2)))


def require_optimized(result: ScaleResult, shown: int = 5) -> None:
    """Refuse a run that optimized no muscle (it would write an unchanged copy):
    say why, with the names."""
    if result.optimized:
        return

    def names(items) -> str:
        items = list(items)
        more = f", … ({len(items) - shown} more)" if len(items) > shown else ""
        return ", ".join(items[:shown]) + more

    reference, target = result.reference, result.target
    if not result.muscles:
        raise UserError(f"{reference.file}: the reference has no muscles to map"
                        if not reference.muscles else f"{reference.file}: no muscle chosen")
    if not target.muscles:
        raise UserError(f"{target.file}: the target has no muscles")
    missing = [m.muscle for m in result.muscles if m.reason == "not in the target model"]
    if len(missing) == len(result.muscles):
        raise UserError(f"no muscle of the reference is in the target: the reference has "
                        f"{names(missing)}; the target {target.file} has {names(target.muscles)} "
                        "(a muscle map, --muscle-map FILE.csv with columns reference,target, "
                        "pairs muscles named differently)")
    raise UserError("no muscle could be optimized: " + "; ".join(
        f"{m.muscle}: {m.reason}" for m in result.muscles[:shown])
        + (f"; … ({len(result.muscles) - shown} more)" if len(result.muscles) > shown else ""))
