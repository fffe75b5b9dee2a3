"""How the results of ``scale`` settle as n_eval grows (Modenese et al.
2016, Fig. 3; the toolbox's ``c_Figure3_convergProfile.m``).

For each n_eval in a range, ``scale`` the target, then assess the optimized
model at a fixed ``n_error`` grid. Per muscle, the change of l_o, l_s and the
RMSE from the previous n_eval, in percent of the previous value:
100 |x(n) - x(n-1)| / x(n-1). A muscle has converged at the smallest n_eval
from which every later change of all three stays below the tolerance.

Units: metres; changes and the tolerance in percent.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable, Mapping, Sequence

import numpy as np
import pandas as pd

from muscleopt.assess.metrics import ASSESSED, _load, assess_model, assessment_plan
from muscleopt.errors import UserError
from muscleopt.io.limits import MAX_CONVERGENCE_STEPS
from muscleopt.mapping.result import OPTIMIZED
from muscleopt.mapping.scale import map_onto, plan_reference
from muscleopt.mapping.settings import ScaleSettings, resolve_settings

QUANTITIES = ("optimal_fiber_length", "tendon_slack_length", "rmse")
# An RMSE below this (round-off of a normalized length) has no meaningful
# relative change: a change between two such values counts as none.
RMSE_FLOOR = 1e-9


@dataclass(frozen=True, eq=False)
class Convergence:
    n_evals: tuple[int, ...]
    n_error: int
    tolerance: float  # percent
    muscles: tuple[str, ...]
    values: Mapping[str, np.ndarray]  # quantity -> (muscles, n_evals); NaN where not optimized
    changes: Mapping[str, np.ndarray]  # quantity -> (muscles, n_evals - 1), percent
    converged_at: Mapping[str, int | None]  # muscle -> n_eval, None if never

    @property
    def n_eval_converged(self) -> int | None:
        """The smallest n_eval from which every muscle has converged."""
        at = list(self.converged_at.values())
        if not at or any(n is None for n in at):
            return None
        return max(at)

    def report(self) -> pd.DataFrame:
        """One row per muscle and n_eval: the values and their change from
        the previous n_eval (NaN at the first)."""
        rows = []
        for i, muscle in enumerate(self.muscles):
            for j, n_eval in enumerate(self.n_evals):
                row = {"muscle": muscle, "n_eval": n_eval}
                for quantity in QUANTITIES:
                    row[quantity] = self.values[quantity][i, j]
                    row[f"{quantity}_change_percent"] = (self.changes[quantity][i, j - 1]
                                                         if j else math.nan)
                row["converged_at"] = self.converged_at[muscle]
                rows.append(row)
        return pd.DataFrame(rows)


def parse_range(text: str) -> tuple[int, ...]:
    """'5:15' -> (5, 6, ..., 15); 'A:B:STEP' with a step."""
    try:
        parts = [int(p) for p in text.split(":")]
    except ValueError:
        parts = []
    if len(parts) not in (2, 3) or parts[0] < 2 or parts[1] <= parts[0] or (
            len(parts) == 3 and parts[2] < 1):
        raise UserError(f"--convergence must be FIRST:LAST[:STEP] with 2 <= FIRST < LAST, "
                        f"got {text!r}")
    step = parts[2] if len(parts) == 3 else 1
    n_evals = range(parts[0], parts[1] + 1, step)
    if len(n_evals) > MAX_CONVERGENCE_STEPS:
        raise UserError(f"--convergence {text} asks for {len(n_evals):,} scalings, more than the "
                        f"{MAX_CONVERGENCE_STEPS} muscleopt runs in one assessment "
                        "(MAX_CONVERGENCE_STEPS); give a STEP or a shorter range")
    return tuple(n_evals)


def relative_changes(values: np.ndarray, floor: float = 0.0) -> np.ndarray:
    """100 |x[:, j+1] - x[:, j]| / |x[:, j]| for (muscles, n) values; zero
    where both values are below ``floor`` in magnitude."""
    before, after = values[:, :-1], values[:, 1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        change = 100.0 * np.abs(after - before) / np.abs(before)
    tiny = (np.abs(before) < floor) & (np.abs(after) < floor)
    return np.where(tiny, 0.0, change)


def converged_from(n_evals: Sequence[int], changes: np.ndarray, tolerance: float) -> int | None:
    """The smallest n_eval from which every later change (n_evals - 1,) is
    below the tolerance (NaN is not)."""
    below = changes < tolerance
    if below.size == 0 or not below[-1]:
        return None
    first = below.size  # index into changes of the first of the final run of True
    while first > 0 and below[first - 1]:
        first -= 1
    return int(n_evals[first])


def convergence(reference, target, n_evals: Sequence[int], settings: ScaleSettings | None = None,
                *, n_error: int = 10, tolerance: float = 0.1,
                progress: Callable[[int, int], None] | None = None, muscle_map=None,
                **options) -> Convergence:
    """Scale ``target`` from ``reference`` at each n_eval and assess each
    result at ``n_error``; ``settings``/``options`` as for ``scale``;
    ``muscle_map`` as map_onto's."""
    n_evals = tuple(int(n) for n in n_evals)
    if len(n_evals) < 2:
        raise UserError("a convergence profile needs at least two n_eval values")
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance) and tolerance > 0):
        raise UserError(f"tolerance must be a positive percentage, got {tolerance!r}")
    settings = resolve_settings(settings, options)
    reference, target = _load(reference), _load(target)
    # Each n_eval's optimized model is assessed on this plan's poses.
    assessing = assessment_plan(reference, settings, n_error=n_error, targets=len(n_evals))
    muscles = assessing.muscles
    values = {q: np.full((len(muscles), len(n_evals)), math.nan) for q in QUANTITIES}
    for j, n_eval in enumerate(n_evals):
        plan = plan_reference(reference, replace(settings, n_eval=n_eval), targets=1)
        result = map_onto(plan, target, muscle_map=muscle_map)
        assessed = assess_model(assessing, result.optimized_model(), muscle_map=muscle_map)
        optimized = {m.muscle for m in result.muscles if m.status == OPTIMIZED}
        for i, name in enumerate(muscles):
            muscle = assessed.muscle(name)
            if name not in optimized or muscle.status != ASSESSED:
                continue
            values["optimal_fiber_length"][i, j] = muscle.optimal_fiber_length
            values["tendon_slack_length"][i, j] = muscle.tendon_slack_length
            values["rmse"][i, j] = muscle.metrics.rmse
        if progress is not None:
            progress(j + 1, len(n_evals))
    # Muscles scale never optimizes (missing, or no spanned coordinate) have no profile.
    keep = ~np.all(np.isnan(values["optimal_fiber_length"]), axis=1)
    muscles = tuple(name for name, kept in zip(muscles, keep) if kept)
    values = {q: v[keep] for q, v in values.items()}
    changes = {q: relative_changes(values[q], RMSE_FLOOR if q == "rmse" else 0.0)
               for q in QUANTITIES}
    worst = np.maximum.reduce([np.where(np.isnan(changes[q]), np.inf, changes[q])
                               for q in QUANTITIES])
    converged_at = {name: converged_from(n_evals, worst[i], tolerance)
                    for i, name in enumerate(muscles)}
    return Convergence(n_evals, n_error, float(tolerance), tuple(muscles), values, changes,
                       converged_at)
