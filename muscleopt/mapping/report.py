"""The per-muscle report of a scaling run, as a table (pandas DataFrame),
CSV, JSON, or a short text summary. Lengths in the report are metres except
where a column name says mm; forces newtons, volumes cm^3."""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from muscleopt.errors import UserError

FORMATS = (".csv", ".json")

COLUMNS = [
    "muscle", "target_muscle", "type", "status", "coordinates", "sampling", "poses_sampled", "poses_used", "method", "split", "reason",
    "reference_optimal_fiber_length", "reference_tendon_slack_length",
    "target_optimal_fiber_length_before", "target_tendon_slack_length_before",
    "optimal_fiber_length", "tendon_slack_length",
    "optimal_fiber_length_change_percent", "tendon_slack_length_change_percent",
    "force_scaling", "reference_max_isometric_force", "max_isometric_force_before",
    "max_isometric_force", "max_isometric_force_change_percent",
    "muscle_volume_before_cm3", "muscle_volume_cm3",
    "sum_of_squares", "rmse_mm", "rmse_normalized_fiber_length", "condition_number", "warnings",
]


def _percent(after: float, before: float) -> float:
    return 100.0 * (after - before) / before if before else math.nan


def check_report_path(path) -> str:
    """The report's format from its name: .csv or .json, anything else refused."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise UserError(f"{path}: a report is written as .csv or .json; give a name ending in one "
                        "of them")
    return suffix[1:]


def _forces(result):
    """The result's force scaling; without one, the forces as they are
    (method none) with the default specific tension for the volumes."""
    from muscleopt.mapping.force import ForceSettings, force_scaling
    return result.forces if result.forces is not None else force_scaling(result, ForceSettings())


def report_rows(result) -> list[dict]:
    """One dict a muscle, keys ``COLUMNS`` (NaN where a value does not apply)."""
    rows = []
    forces = _forces(result)
    for m, force in zip(result.muscles, forces.muscles):
        fit = m.fit
        warnings = m.warnings + ((force.reason,) if force.reason else ())
        rows.append({
            "muscle": m.muscle, "target_muscle": m.target_muscle, "type": m.type, "status": m.status,
            "coordinates": " ".join(m.coordinates), "sampling": m.sampling,
            "poses_sampled": m.poses_sampled,
            "poses_used": m.poses_used, "method": m.method, "split": m.split, "reason": m.reason,
            "reference_optimal_fiber_length": m.reference_optimal_fiber_length,
            "reference_tendon_slack_length": m.reference_tendon_slack_length,
            "target_optimal_fiber_length_before": m.target_optimal_fiber_length_before,
            "target_tendon_slack_length_before": m.target_tendon_slack_length_before,
            "optimal_fiber_length": m.optimal_fiber_length,
            "tendon_slack_length": m.tendon_slack_length,
            "optimal_fiber_length_change_percent": _percent(m.optimal_fiber_length,
                                                            m.target_optimal_fiber_length_before),
            "tendon_slack_length_change_percent": _percent(m.tendon_slack_length,
                                                           m.target_tendon_slack_length_before),
            "force_scaling": force.method,
            "reference_max_isometric_force": force.reference_max_isometric_force,
            "max_isometric_force_before": force.max_isometric_force_before,
            "max_isometric_force": force.max_isometric_force,
            "max_isometric_force_change_percent": _percent(force.max_isometric_force,
                                                           force.max_isometric_force_before),
            "muscle_volume_before_cm3": force.volume_before,
            "muscle_volume_cm3": force.volume,
            "sum_of_squares": fit.sum_of_squares if fit else math.nan,
            "rmse_mm": 1000.0 * fit.rmse if fit else math.nan,
            "rmse_normalized_fiber_length": m.fiber_rmse,
            "condition_number": fit.condition_number if fit else math.nan,
            "warnings": "; ".join(warnings),
        })
    return rows


def report_frame(result):
    """The report as a pandas DataFrame, one row a muscle."""
    import pandas as pd  # only here: pandas takes ~0.4 s to import

    return pd.DataFrame(report_rows(result), columns=COLUMNS)


def _plain(value):
    """A JSON value: NaN and infinities as null (JSON has no NaN), numpy scalars as Python's."""
    if hasattr(value, "item"):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def report_records(result) -> list[dict]:
    return [{k: _plain(v) for k, v in row.items()} for row in report_rows(result)]


def _csv_field(value) -> str:
    value = _plain(value)
    if value is None:
        return ""
    return repr(value) if isinstance(value, float) else str(value)


def report_bytes(result, path: str) -> bytes:
    if check_report_path(path) == "json":
        settings = {k: _plain(v) if not isinstance(v, tuple) else list(v)
                    for k, v in vars(result.settings).items()}
        document = {
            "reference": result.reference.file, "target": result.target.file,
            "settings": settings,
            "force_settings": {k: _plain(v) for k, v in vars(_forces(result).settings).items()},
            "seconds": result.seconds, "muscles": report_records(result),
        }
        return (json.dumps(document, indent=2, default=str, allow_nan=False) + "\n").encode()
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in report_rows(result):
        writer.writerow([_csv_field(row[c]) for c in COLUMNS])
    return text.getvalue().encode()


def summary_text(result) -> str:
    from types import SimpleNamespace

    frame = [SimpleNamespace(**row) for row in report_rows(result)]
    with_force = result.forces is not None and result.forces.settings.enabled
    lines = [f"{'muscle':<16} {'method':<15} {'poses used':>13} {'l_o [m]':>9} {'dl_o %':>7} "
             f"{'l_s [m]':>9} {'dl_s %':>7} {'rmse mm':>8}"
             + (f" {'F_iso [N]':>10} {'dF %':>7}" if with_force else "")]
    for row in frame:
        if row.status != "optimized":
            lines.append(f"{row.muscle:<16} skipped: {row.reason}")
            continue
        lines.append(f"{row.muscle:<16} {row.method:<15} {row.poses_used:>6}/{row.poses_sampled:<6} "
                     f"{row.optimal_fiber_length:>9.5f} {row.optimal_fiber_length_change_percent:>+7.2f} "
                     f"{row.tendon_slack_length:>9.5f} {row.tendon_slack_length_change_percent:>+7.2f} "
                     f"{row.rmse_mm:>8.3f}"
                     + (f" {row.max_isometric_force:>10.2f} "
                        f"{row.max_isometric_force_change_percent:>+7.2f}" if with_force else ""))
    optimized = sum(row.status == "optimized" for row in frame)
    lines.append(f"{optimized} of {len(frame)} muscles optimized in {result.seconds:.2f} s"
                 + (f"; maximum isometric force scaled by {result.forces.settings.method}"
                    if with_force else ""))
    return "\n".join(lines + notes_lines(result))


# Notes shown under the summary table; the rest are in the report's warnings column.
MAX_NOTES = 20


def notes_lines(result, limit: int = MAX_NOTES) -> list[str]:
    """The muscles' warnings (dropped poses and why, fallbacks, ill-conditioned
    systems, ranges that differ), one line each, muscle first."""
    notes = [f"  {m.muscle}: {warning}" for m in result.muscles for warning in m.warnings]
    if not notes:
        return []
    shown = notes[:limit]
    if len(notes) > limit:
        shown.append(f"  ... and {len(notes) - limit} more (the report's warnings column)")
    return ["notes:", *shown]
