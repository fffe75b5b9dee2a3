"""The paper's metrics of how closely a model tracks the reference's
normalized fiber length (Modenese et al. 2016, Fig. 4; the toolbox's
``assessMuscleMapping.m`` and ``assessMuscleParamVar.m``).

For every muscle: the reference's equilibrium at the grid of ``n_error``
points per spanned coordinate (the same spans, grids, equilibria and
fiber-length rule as ``scale``: a ``ReferencePlan`` with ``n_eval = n_error``),
the model's musculotendon lengths at the same joint configurations and its
own muscle's equilibrium there. Poses where the reference's normalized fiber
length is not above max(0.5, sin alpha_o / sin(acos 0.1)), or where either
model has no equilibrium, are dropped. Then, with d = reference - model over
the remaining poses:

- RMSE = sqrt(mean(d^2)) of the normalized fiber length (dimensionless);
- |d| / reference x 100: its mean, standard deviation (n - 1), max and min (%);
- Pearson's r and its two-sided p value;
- the model's l_o and l_s change from the reference's (%).

Results are data (frozen dataclasses, a pandas report); nothing is printed.
Units: metres, radians; errors in percent where a name says so.
"""
from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sized
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from muscleopt.errors import UserError
from muscleopt.kinematics.skeleton import build_skeleton
from muscleopt.mapping.names import MirrorPattern, MuscleMap
from muscleopt.mapping.sampling import design_lengths, kept_poses_rule
from muscleopt.mapping.scale import (ReferencePlan, immovable_coordinates, plan_reference,
                                     progress_half)
from muscleopt.mapping.settings import ScaleSettings, resolve_settings
from muscleopt.model.description import Model

ASSESSED, SKIPPED = "assessed", "skipped"
SCALETOOL = "scaletool"

REPORT_COLUMNS = [
    "model", "muscle", "model_muscle", "status", "reason", "coordinates", "poses_sampled", "poses_used",
    "rmse", "mean_error_percent", "sd_error_percent", "max_error_percent", "min_error_percent",
    "pearson_r", "p_value",
    "reference_optimal_fiber_length", "reference_tendon_slack_length",
    "optimal_fiber_length", "tendon_slack_length",
    "optimal_fiber_length_change_percent", "tendon_slack_length_change_percent",
    "mirror", "optimal_fiber_length_asymmetry_percent", "tendon_slack_length_asymmetry_percent",
]

# Metrics the range summary gives (the toolbox's results summary, plus SD and min).
SUMMARY_METRICS = [
    "rmse", "mean_error_percent", "sd_error_percent", "max_error_percent", "min_error_percent",
    "pearson_r", "p_value", "optimal_fiber_length_change_percent",
    "tendon_slack_length_change_percent",
]


@dataclass(frozen=True)
class MappingMetrics:
    """Tracking of the reference's normalized fiber length over the used poses."""

    poses_used: int
    rmse: float
    mean_error_percent: float
    sd_error_percent: float
    max_error_percent: float
    min_error_percent: float
    pearson_r: float
    p_value: float


def pearson(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Pearson's r and its two-sided p value (as scipy.stats.pearsonr and
    MATLAB's corr): p = I_{1-r^2}((n-2)/2, 1/2), the regularized incomplete
    beta function. NaN for a constant series or fewer than 3 poses' p."""
    from scipy.special import betainc  # scipy.stats alone costs 2 s to import

    x, y = x - np.mean(x), y - np.mean(y)
    norm_x, norm_y = np.linalg.norm(x), np.linalg.norm(y)
    if norm_x == 0 or norm_y == 0:
        return math.nan, math.nan
    r = float(np.clip(np.dot(x / norm_x, y / norm_y), -1.0, 1.0))
    freedom = x.size - 2
    if freedom < 1:
        return r, 1.0  # two points always lie on a line
    return r, float(betainc(freedom / 2, 0.5, max(0.0, 1.0 - r * r)))


def mapping_metrics(reference: np.ndarray, model: np.ndarray) -> MappingMetrics:
    """The metrics for the normalized fiber lengths of the used poses (n,)
    of the reference (all positive) and of the model."""
    reference, model = np.asarray(reference, dtype=float), np.asarray(model, dtype=float)
    difference = reference - model
    error = 100.0 * np.abs(difference) / reference
    count = reference.size
    r, p = pearson(reference, model) if count >= 2 else (math.nan, math.nan)
    if math.isnan(r) and count >= 2 and np.array_equal(reference, model):
        r, p = 1.0, 0.0  # identical and constant: the model tracks it exactly
    return MappingMetrics(
        poses_used=int(count),
        rmse=float(np.sqrt(np.mean(difference ** 2))) if count else math.nan,
        mean_error_percent=float(np.mean(error)) if count else math.nan,
        sd_error_percent=float(np.std(error, ddof=1)) if count >= 2 else math.nan,
        max_error_percent=float(np.max(error)) if count else math.nan,
        min_error_percent=float(np.min(error)) if count else math.nan,
        pearson_r=r, p_value=p)


def _percent(value: float, reference: float) -> float:
    return 100.0 * (value - reference) / reference if reference else math.nan


@dataclass(frozen=True, eq=False)
class MuscleAssessment:
    """One muscle of one model: its metrics and, for figures, the poses and
    both normalized fiber lengths over the whole grid (``used`` marks the
    poses that enter the metrics)."""

    muscle: str  # the reference's name
    status: str  # assessed | skipped
    reason: str
    coordinates: tuple[str, ...]
    reference_optimal_fiber_length: float
    reference_tendon_slack_length: float
    optimal_fiber_length: float
    tendon_slack_length: float
    metrics: MappingMetrics | None = None
    model_muscle: str = ""  # the model's name of it (another with a muscle map)
    poses: np.ndarray | None = None  # (n, len(coordinates)) joint coordinate values
    reference_fiber_length: np.ndarray | None = None  # (n,) normalized
    model_fiber_length: np.ndarray | None = None  # (n,) normalized
    used: np.ndarray | None = None  # (n,) bool
    musculotendon_length: np.ndarray | None = None  # (n,) the model's, metres

    @property
    def poses_sampled(self) -> int:
        return 0 if self.poses is None else int(self.poses.shape[0])

    @property
    def optimal_fiber_length_change_percent(self) -> float:
        return _percent(self.optimal_fiber_length, self.reference_optimal_fiber_length)

    @property
    def tendon_slack_length_change_percent(self) -> float:
        return _percent(self.tendon_slack_length, self.reference_tendon_slack_length)


@dataclass(frozen=True, eq=False)
class ModelAssessment:
    name: str  # the model's file name, or scaletool:<target file name>
    model: Model
    muscles: tuple[MuscleAssessment, ...]

    @property
    def assessed(self) -> tuple[MuscleAssessment, ...]:
        return tuple(m for m in self.muscles if m.status == ASSESSED)

    def muscle(self, name: str) -> MuscleAssessment:
        for muscle in self.muscles:
            if muscle.muscle == name:
                return muscle
        raise KeyError(name)


@dataclass(frozen=True, eq=False)
class Assessment:
    reference: Model
    settings: ScaleSettings  # n_eval is the assessment's n_error
    models: tuple[ModelAssessment, ...]
    seconds: float
    # Left/right pairs for the asymmetry columns (muscleopt.mapping.names).
    mirror: MirrorPattern = MirrorPattern()

    @property
    def n_error(self) -> int:
        return self.settings.n_eval

    def report(self) -> pd.DataFrame:
        """One row per muscle and model (REPORT_COLUMNS)."""
        return report_frame(self)

    def summary(self) -> pd.DataFrame:
        """Each metric's range across the assessed muscles, per model."""
        return range_summary(self.report())


@dataclass(frozen=True)
class GateFailure:
    """A muscle whose metric is above the limit a gate allows."""

    model: str
    muscle: str
    metric: str  # rmse | mean_error_percent
    value: float
    limit: float

    def __str__(self) -> str:
        return f"{self.model}: {self.muscle}: {self.metric} {self.value:.6g} > {self.limit:.6g}"


def assessment_plan(reference, settings: ScaleSettings | None = None, *, n_error: int = 10,
                    progress: Callable[[int, int], None] | None = None, targets: int = 0,
                    **options) -> ReferencePlan:
    """The reference's spans, grids and equilibria at ``n_error`` points per
    spanned coordinate: a ``ReferencePlan`` as ``scale`` makes it (``progress``
    and ``targets``, the models it will assess, as plan_reference's). (The one
    place where assess builds its plan.)"""
    settings = resolve_settings(settings, options)
    return plan_reference(reference, replace(settings, n_eval=n_error), progress=progress,
                          targets=targets)


def _load(model) -> Model:
    if isinstance(model, Model):
        return model
    from muscleopt.io.models import read_model
    return read_model(model)


def _model_fiber_lengths(plan: ReferencePlan, model: Model,
                         lengths: Mapping[str, np.ndarray] | None = None,
                         names: Mapping[str, str] | None = None):
    """For each muscle of the plan that the model can be compared on:
    (reference sample, the model's musculotendon lengths at the same joint
    configurations, its equilibrium there); for the others, the reason.
    ``lengths`` {muscle: (n,)} are reused when given (a model with the same
    geometry); ``names`` {reference muscle: the model's} where they differ.
    The one place where assess reads the plan's grids and samples."""
    from muscleopt.mechanics import equilibrate

    names = names or {}
    own = lambda name: names.get(name, name)
    out: dict[str, object] = {}
    for name in plan.muscles:
        span = plan.spans[name]
        if own(name) not in model.muscles:
            out[name] = "not in the model"
        elif not span.coordinates:
            out[name] = "spans no unlocked coordinate"
        elif missing := [c for c in span.coordinates if c not in model.coordinates]:
            out[name] = f"spans {', '.join(missing)}, which the model lacks"
        elif fixed := immovable_coordinates(model, span.coordinates, "the model"):
            out[name] = f"spans {fixed}"
    skeleton = None
    for coordinates, group in plan.groups.items():
        group = [n for n in group if n not in out]
        if not group:
            continue
        if lengths is None or any(n not in lengths for n in group):
            skeleton = skeleton or build_skeleton(model)
            measured = design_lengths(skeleton, plan.designs[coordinates], [own(n) for n in group])
            group_lengths = {n: measured[own(n)] for n in group}
        else:
            group_lengths = {n: lengths[n] for n in group}
        for name in group:
            equilibrium = equilibrate(model.muscles[own(name)], group_lengths[name],
                                      plan.settings.activation)
            out[name] = (plan.samples[name], group_lengths[name], equilibrium)
    return {name: out[name] for name in plan.muscles}


def assess_model(plan: ReferencePlan, model, name: str | None = None, *,
                 lengths: Mapping[str, np.ndarray] | None = None,
                 muscle_map: MuscleMap | None = None) -> ModelAssessment:
    """The metrics of every muscle of the plan in ``model`` (a path or Model);
    ``lengths`` as for ``_model_fiber_lengths``; ``muscle_map``
    (muscleopt.mapping.names.read_muscle_map) names the model's muscle of a
    reference muscle where the names differ (checked against both models)."""
    model = _load(model)
    name = name or Path(model.file).name
    reference = plan.model
    pairs = {}
    if muscle_map is not None:
        muscle_map.check(reference.muscles, model.muscles)
        pairs = muscle_map.pairs()
    muscles = []
    for muscle_name, found in _model_fiber_lengths(plan, model, lengths, pairs).items():
        described = reference.muscles[muscle_name]
        model_muscle = pairs.get(muscle_name, muscle_name)
        own = model.muscles.get(model_muscle)
        base = dict(muscle=muscle_name, model_muscle=model_muscle,
                    coordinates=plan.spans[muscle_name].coordinates,
                    reference_optimal_fiber_length=described.optimal_fiber_length,
                    reference_tendon_slack_length=described.tendon_slack_length,
                    optimal_fiber_length=own.optimal_fiber_length if own else math.nan,
                    tendon_slack_length=own.tendon_slack_length if own else math.nan)
        if isinstance(found, str):
            muscles.append(MuscleAssessment(status=SKIPPED, reason=found, **base))
            continue
        sample, musculotendon_length, equilibrium = found
        reference_fiber = sample.normalized_fiber_length
        model_fiber = np.asarray(equilibrium.normalized_fiber_length, dtype=float)
        # The reference's rule and equilibria (sample.used), and the model's equilibria.
        used = (sample.used & np.asarray(equilibrium.converged, dtype=bool)
                & np.isfinite(musculotendon_length) & np.isfinite(model_fiber))
        arrays = dict(poses=sample.design.poses(), reference_fiber_length=reference_fiber,
                      model_fiber_length=model_fiber, used=used,
                      musculotendon_length=musculotendon_length)
        count = int(np.count_nonzero(used))
        if count < 2:
            kept = int(np.count_nonzero(sample.used))
            rule = kept_poses_rule(sample, plan.settings.fiber_range, "the reference's ")
            reason = (f"the model has an equilibrium in only {count} of the {kept} poses the "
                      "reference keeps" if kept >= 2 else f"only {kept} poses with {rule}")
            muscles.append(MuscleAssessment(status=SKIPPED, reason=reason, **arrays, **base))
            continue
        dropped = int(np.count_nonzero(sample.used & ~used))
        reason = f"{dropped} poses without an equilibrium in the model dropped" if dropped else ""
        muscles.append(MuscleAssessment(status=ASSESSED, reason=reason,
                                        metrics=mapping_metrics(reference_fiber[used],
                                                                model_fiber[used]),
                                        **arrays, **base))
    return ModelAssessment(name, model, tuple(muscles))


def model_names(files: Sequence) -> list[str]:
    """File names; the paths as given where two file names coincide."""
    names = [Path(f).name for f in files]
    return [str(f) if names.count(n) > 1 else n for f, n in zip(files, names)]


def assess_models(reference, models: Iterable, settings: ScaleSettings | None = None, *,
                  n_error: int = 10, baseline: str | None = None,
                  names: Sequence[str] | None = None, mirror: MirrorPattern | None = None,
                  progress: Callable[[int, int], None] | None = None,
                  muscle_map: MuscleMap | None = None, **options) -> Assessment:
    """Assess each model (paths or Models; versions of one target) against
    the reference. ``reference`` is a path, a Model, or a ReferencePlan from
    ``assessment_plan`` (then ``settings``/``n_error`` are the plan's);
    ``baseline="scaletool"`` adds OpenSim's Scale-tool rule applied to the
    first model's geometry, named ``scaletool:<its file name>``. ``names``:
    the models' names in the report (default their file names). ``mirror``:
    how left and right muscles are named, for the asymmetry columns (default
    *_r,*_l). ``progress(done, total)``: the reference's plan is the first
    half (as scale's), the models (and the baseline) the second.
    ``muscle_map``: the models' names of reference muscles named differently
    (as scale's; not with the baseline, whose rule pairs muscles by name)."""
    started = time.perf_counter()
    report = progress if progress is not None else (lambda done, total: None)
    if isinstance(reference, ReferencePlan):
        plan = reference
    else:
        counted = len(models) if isinstance(models, Sized) else 0
        plan = assessment_plan(reference, settings, n_error=n_error,
                               progress=progress_half(report, 0), targets=counted, **options)
    loaded = [_load(m) for m in models]
    if not loaded:
        raise UserError("assess needs at least one model")
    if baseline not in (None, SCALETOOL):
        raise UserError(f"baseline must be {SCALETOOL!r}, got {baseline!r}")
    if baseline is not None and muscle_map is not None:
        raise UserError("the scaletool baseline pairs muscles by name: it does not take a "
                        "muscle map")
    if names is not None and len(names) != len(loaded):
        raise UserError(f"{len(names)} names for {len(loaded)} models")
    names = list(names) if names is not None else model_names([m.file for m in loaded])
    assessing = progress_half(report, 1)
    total = len(loaded) + (baseline == SCALETOOL)
    assessing(0, total)
    assessed = []
    for model, name in zip(loaded, names):
        assessed.append(assess_model(plan, model, name, muscle_map=muscle_map))
        assessing(len(assessed), total)
    if baseline == SCALETOOL:
        from muscleopt.assess.baseline import scaletool_model
        target = loaded[0]
        # The target's geometry: its lengths are the first model's.
        lengths = {m.muscle: m.musculotendon_length for m in assessed[0].muscles
                   if m.musculotendon_length is not None}
        assessed.append(assess_model(plan, scaletool_model(plan.model, target),
                                     f"{SCALETOOL}:{Path(target.file).name}", lengths=lengths))
        assessing(total, total)
    return Assessment(plan.model, plan.settings, tuple(assessed),
                      time.perf_counter() - started, mirror or MirrorPattern())


def report_frame(assessment: Assessment) -> pd.DataFrame:
    rows = []
    for model in assessment.models:
        for m in model.muscles:
            metrics = m.metrics
            row = {"model": model.name, "muscle": m.muscle,
                   "model_muscle": m.model_muscle or m.muscle, "status": m.status,
                   "reason": m.reason,
                   "coordinates": " ".join(m.coordinates), "poses_sampled": m.poses_sampled,
                   "poses_used": metrics.poses_used if metrics else 0}
            for field in ("rmse", "mean_error_percent", "sd_error_percent", "max_error_percent",
                          "min_error_percent", "pearson_r", "p_value"):
                row[field] = getattr(metrics, field) if metrics else math.nan
            for field in ("reference_optimal_fiber_length", "reference_tendon_slack_length",
                          "optimal_fiber_length", "tendon_slack_length",
                          "optimal_fiber_length_change_percent",
                          "tendon_slack_length_change_percent"):
                row[field] = getattr(m, field)
            row.update(_asymmetry(model.model, m.model_muscle or m.muscle, assessment.mirror))
            rows.append(row)
    return pd.DataFrame(rows, columns=REPORT_COLUMNS)


def _asymmetry(model: Model, name: str, mirror: MirrorPattern) -> dict:
    """The muscle's mirror in ``model`` and the left/right difference of its
    l_o and l_s, 100 (this - mirror) / mean of the two (%; NaN without a mirror)."""
    other = mirror.mirror(name)
    if other is None or name not in model.muscles or other not in model.muscles:
        return {"mirror": "", "optimal_fiber_length_asymmetry_percent": math.nan,
                "tendon_slack_length_asymmetry_percent": math.nan}
    here, there = model.muscles[name], model.muscles[other]

    def difference(a: float, b: float) -> float:
        mean = 0.5 * (a + b)
        return 100.0 * (a - b) / mean if mean else math.nan
    return {"mirror": other,
            "optimal_fiber_length_asymmetry_percent":
                difference(here.optimal_fiber_length, there.optimal_fiber_length),
            "tendon_slack_length_asymmetry_percent":
                difference(here.tendon_slack_length, there.tendon_slack_length)}


def range_summary(report: pd.DataFrame) -> pd.DataFrame:
    """For each model and metric: its minimum and maximum across the
    assessed muscles and the muscle at each end (the first one on ties, as
    the toolbox's summary)."""
    rows = []
    for model, frame in report.groupby("model", sort=False):
        frame = frame[frame.status == ASSESSED]
        for metric in SUMMARY_METRICS:
            values = frame[metric].dropna()
            if values.empty:
                continue
            low, high = values.idxmin(), values.idxmax()
            rows.append({"model": model, "metric": metric, "muscles": int(values.size),
                         "minimum": values[low], "minimum_muscle": frame.muscle[low],
                         "maximum": values[high], "maximum_muscle": frame.muscle[high]})
    return pd.DataFrame(rows, columns=["model", "metric", "muscles", "minimum", "minimum_muscle",
                                       "maximum", "maximum_muscle"])


def gate_failures(report: pd.DataFrame, *, max_rmse: float | None = None,
                  max_mean_error_percent: float | None = None) -> tuple[GateFailure, ...]:
    """The assessed muscles whose RMSE or mean error is above the given
    limits (a batch gate). Skipped muscles are not gated: the report says why."""
    failures = []
    assessed = report[report.status == ASSESSED]
    for metric, limit in (("rmse", max_rmse), ("mean_error_percent", max_mean_error_percent)):
        if limit is None:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            over = assessed[~(assessed[metric] <= limit)]  # NaN fails too
        failures.extend(GateFailure(row.model, row.muscle, metric, float(getattr(row, metric)),
                                    float(limit)) for row in over.itertuples())
    return tuple(failures)
