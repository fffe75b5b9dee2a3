"""What a calibration reports: the report table (CSV) and the figures.

Report rows (long format, columns ``what,name,quantity,before,after,change``):
``muscle`` rows, one per fitted muscle and parameter (``name`` the muscle,
``quantity`` the parameter, ``group`` added as a last column), and ``rmse``
rows per moment coordinate and over all (``name``), for the fitted and the
held-out samples (``quantity`` ``fit`` or ``holdout``), in N m.

Figures (matplotlib Figure objects, Agg canvas, no pyplot state): per moment
coordinate the passive moment against its angle, one curve per fixed angle of
the other coordinates, the data as points, the model before (dashed) and
after (solid), as Uhlrich et al. 2022's supplementary figure.
"""
from __future__ import annotations

import math

import numpy as np

from muscleopt.calibrate.fit import CalibrationResult

REPORT_COLUMNS = ("what", "name", "quantity", "before", "after", "change", "group")


def rmse_rows(result: CalibrationResult) -> list[tuple]:
    """(set, coordinate or 'all', before, after) for the fit and held-out samples."""
    rows = []
    for label, samples in (("fit", result.fit_rows), ("holdout", result.holdout_rows)):
        if samples.size == 0:
            continue
        for coordinate in result.data.moment_coordinates + (None,):
            rows.append((label, coordinate or "all", result.rmse(result.before, samples, coordinate),
                         result.rmse(result.after, samples, coordinate)))
    return rows


def report_rows(result: CalibrationResult) -> list[tuple]:
    rows = []
    for muscle in result.muscles:
        for tag, after in result.final[muscle].items():
            before = result.start[muscle][tag]
            rows.append(("muscle", muscle, tag, before, after, after - before,
                         result.groups.get(muscle, "")))
    for label, name, before, after in rmse_rows(result):
        rows.append(("rmse", name, label, before, after, after - before, ""))
    return rows


def _cell(value) -> str:
    if isinstance(value, (float, np.floating)):
        return "" if math.isnan(value) else repr(float(value))
    text = str(value)
    return '"' + text.replace('"', '""') + '"' if any(c in text for c in ',"\r\n') else text


def report_csv(result: CalibrationResult) -> bytes:
    lines = [",".join(REPORT_COLUMNS)]
    lines += [",".join(map(_cell, row)) for row in report_rows(result)]
    return ("\n".join(lines) + "\n").encode()


def _fixed_angles(result: CalibrationResult, coordinate: str, rows: np.ndarray):
    """The samples of ``rows`` grouped by the (rounded) values of the other pose coordinates."""
    others = [n for n in result.data.poses if n != coordinate]
    keys = np.round(np.column_stack([np.rad2deg(result.data.poses[n][rows]) for n in others])
                    if others else np.zeros((rows.size, 0)), 0)
    groups: dict[tuple, list[int]] = {}
    for row, key in zip(rows, map(tuple, keys)):
        groups.setdefault(key, []).append(row)
    return others, groups


def moment_figures(result: CalibrationResult):
    """{coordinate: Figure} of the passive moment against that coordinate's angle."""
    from muscleopt.assess.plots import _figure, _styled, colour

    @_styled
    def build(coordinate: str):
        c = result.data.moment_coordinates.index(coordinate)
        rows = np.flatnonzero(np.isfinite(result.data.moments[:, c]))
        figure = _figure(6.0, 4.0)
        axes = figure.add_subplot()
        angle_of = (lambda r: np.rad2deg(result.data.poses[coordinate][r])) \
            if coordinate in result.data.poses else (lambda r: np.arange(len(r)))
        others, groups = _fixed_angles(result, coordinate, rows)
        held = set(result.holdout_rows.tolist())
        for g, (key, members) in enumerate(sorted(groups.items())):
            members = np.array(members)
            order = np.argsort(angle_of(members), kind="stable")
            members = members[order]
            x = angle_of(members)
            label = ", ".join(f"{n} {v:g}°" for n, v in zip(others, key)) or "data"
            tint = colour(g)
            axes.plot(x, result.before[members, c], "--", color=tint, linewidth=1.0)
            axes.plot(x, result.after[members, c], "-", color=tint, linewidth=1.5, label=label)
            fitted = np.array([m not in held for m in members])
            axes.plot(x[fitted], result.data.moments[members[fitted], c], "o", color=tint,
                      markersize=3)
            axes.plot(x[~fitted], result.data.moments[members[~fitted], c], "o", color=tint,
                      markersize=4, markerfacecolor="none")
        axes.set_xlabel(f"{coordinate} [deg]")
        axes.set_ylabel(f"passive moment about {coordinate} [N m]")
        axes.set_title(f"{result.model.name}: before (dashed), after (solid); data: fitted "
                       "(filled), held out (open)", fontsize=8)
        if groups:
            axes.legend(loc="best")
        return figure

    return {coordinate: build(coordinate) for coordinate in result.data.moment_coordinates}
