"""Figures of a static optimization (matplotlib, headless: Figure objects
with the Agg canvas, no pyplot state): activations and forces over time.

Up to ``MAX_LINES_PER_PANEL`` muscles share one panel; more are split into
one panel per coordinate group (each muscle under the coordinate it produces
most moment about, ordered as the model's coordinates), so that every legend
stays legible. Frames the muscles could not balance are shaded, and a last
panel shows their missing moment per coordinate.

Every figure function returns a ``matplotlib.figure.Figure``; ``figures``
lists them under the file names ``muscleopt forces --plots`` writes, and
``muscleopt.assess.plots.png_bytes`` renders one. Nothing is written here.
Units: seconds, newtons, N m (N for a translational coordinate).
"""
from __future__ import annotations

import numpy as np

from muscleopt.assess.plots import STYLE

MAX_LINES_PER_PANEL = 10
# Colour-blind safer qualitative colours, ordered so that neighbours in a small
# panel (arm26's TRIlong, TRIlat, TRImed) are far apart: blue, orange, reddish
# purple, black, then bluish green; past ten lines the line style changes too.
LINE_COLOURS = ["#0072B2", "#E69F00", "#CC79A7", "#000000", "#009E73", "#882255", "#56B4E9",
                "#D55E00", "#999999", "#F0E442"]
LINE_STYLES = ["-", "--", ":", "-."]
INFEASIBLE_COLOUR = "#D55E00"
OTHER_GROUP = "other"
ACTUATOR_GROUP = "actuators"
FILE_NAMES = ("activations.png", "forces.png")


def muscle_groups(sharing, limit: int = MAX_LINES_PER_PANEL) -> dict[str, tuple[str, ...]]:
    """{panel title: muscles}. All muscles in one panel when there are at
    most ``limit``; otherwise grouped by the coordinate each muscle produces
    the largest mean |moment| about over the motion (|moment arm x force|;
    |moment arm| where the force is 0 throughout), in the order of
    ``sharing.coordinates``; muscles with no moment arm go to "other".
    Actuators (``sharing.actuators``: controls, not activations, of any
    sign and size) get a last panel of their own."""
    actuators = tuple(getattr(sharing, "actuators", ()))
    names = tuple(n for n in sharing.muscles if n not in actuators)
    own = {ACTUATOR_GROUP: actuators} if actuators else {}
    if len(names) <= limit:
        return {"all muscles": names, **own}
    arms = getattr(sharing, "moment_arms", None)
    with_arms = 0 if arms is None else arms.shape[1]
    home: dict[str, str] = {}
    if with_arms:
        forces = np.abs(sharing.forces[:, :with_arms, None])
        moment = np.mean(np.abs(arms) * forces, axis=0)  # (M, C)
        lever = np.mean(np.abs(arms), axis=0)
        weight = np.where(moment.max(axis=1, keepdims=True) > 0, moment, lever)
        for m, name in enumerate(sharing.muscles[:with_arms]):
            if name not in actuators and weight[m].max() > 0:
                home[name] = sharing.coordinates[int(np.argmax(weight[m]))]
    groups = {c: tuple(n for n in names if home.get(n) == c) for c in sharing.coordinates}
    groups[OTHER_GROUP] = tuple(n for n in names if n not in home)
    groups.update(own)
    return {title: members for title, members in groups.items() if members}


def _infeasible_spans(time: np.ndarray, feasible: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) of each run of infeasible frames, half-way to the
    neighbouring frames (a single frame gets a visible band)."""
    if time.size == 0 or feasible.all():
        return []
    if time.size == 1:
        return [(time[0] - 0.5, time[0] + 0.5)]
    edges = np.concatenate([[time[0] - (time[1] - time[0]) / 2], (time[1:] + time[:-1]) / 2,
                            [time[-1] + (time[-1] - time[-2]) / 2]])
    bad = np.concatenate([[False], ~feasible, [False]]).astype(int)
    starts = np.flatnonzero(np.diff(bad) == 1)
    ends = np.flatnonzero(np.diff(bad) == -1)
    return [(edges[s], edges[e]) for s, e in zip(starts, ends)]


def _shade(axes, spans, label: bool) -> None:
    for i, (start, end) in enumerate(spans):
        axes.axvspan(start, end, color=INFEASIBLE_COLOUR, alpha=0.15, linewidth=0,
                     label="infeasible frames" if label and i == 0 else None, gid="infeasible")


def _criterion_text(sharing) -> str:
    if sharing.criterion == "activation":
        return r"minimal total activation $\sum a$"
    return f"minimal $\\sum a^{{{sharing.exponent:g}}}$"


def _over_time(sharing, values: np.ndarray, quantity: str, unit: str, groups=None,
               y_floor: float | None = None, y_ceiling: float | None = None,
               actuator_label: str = "control [-]"):
    import matplotlib
    from matplotlib.figure import Figure

    groups = muscle_groups(sharing) if groups is None else groups
    spans = _infeasible_spans(np.asarray(sharing.time), np.asarray(sharing.feasible))
    index = {name: m for m, name in enumerate(sharing.muscles)}
    missing_panel = bool(spans)
    rows = len(groups) + missing_panel
    with matplotlib.rc_context(STYLE):
        figure = Figure(figsize=(8.5, 1.0 + 2.4 * rows), layout="constrained")
        panels = np.atleast_1d(figure.subplots(rows, 1, sharex=True, squeeze=False)[:, 0])
        for axes, (title, members) in zip(panels, groups.items()):
            for k, name in enumerate(members):
                axes.plot(sharing.time, values[:, index[name]], gid=name, label=name,
                          color=LINE_COLOURS[k % len(LINE_COLOURS)],
                          linestyle=LINE_STYLES[(k // len(LINE_COLOURS)) % len(LINE_STYLES)],
                          linewidth=1.2)
            _shade(axes, spans, label=True)
            actuator_panel = title == ACTUATOR_GROUP and members == tuple(
                getattr(sharing, "actuators", ()))
            axes.set_ylabel(actuator_label if actuator_panel else f"{quantity} [{unit}]")
            shown = values[:, [index[name] for name in members]]
            if not actuator_panel and y_floor is not None and \
                    np.nanmin(shown, initial=0.0) >= y_floor:
                # From 0 to the data's top (activations of 0.01-0.2 are not
                # squashed under an axis to 1; not when a control goes negative).
                low, high = axes.get_ylim()
                axes.set_ylim(y_floor, max(high, y_ceiling) if y_ceiling is not None else high)
            axes.set_title(title, loc="left")
            axes.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False,
                        ncols=1 if len(members) <= 12 else 2, borderaxespad=0.0)
        if missing_panel:
            _missing_moment_panel(panels[-1], sharing, spans)
        panels[-1].set_xlabel("time [s]")
        count = int(np.count_nonzero(~np.asarray(sharing.feasible)))
        figure.suptitle(f"Muscle {quantity}s ({_criterion_text(sharing)}), "
                        f"{len(sharing.time)} frames"
                        + (f", {count} infeasible (shaded)" if count else ""),
                        x=0.0, ha="left", fontsize=10)
    return figure


def _missing_moment_panel(axes, sharing, spans) -> None:
    """The moment the bounded muscles could not produce, per coordinate, at
    the infeasible frames (markers: only those frames have one)."""
    infeasible = ~np.asarray(sharing.feasible)
    missing = np.asarray(sharing.missing_moment)
    significant = sharing.missing_mask()
    shown = [c for c in range(missing.shape[1]) if significant[:, c].any()]
    for k, c in enumerate(shown):
        values = np.where(infeasible, missing[:, c], np.nan)
        axes.plot(sharing.time, values, marker="o", markersize=3, linewidth=0.8,
                  color=LINE_COLOURS[k % len(LINE_COLOURS)], label=sharing.coordinates[c],
                  gid=f"missing:{sharing.coordinates[c]}")
    _shade(axes, spans, label=False)
    axes.axhline(0.0, color="0.3", linewidth=0.8)
    axes.set_ylabel("missing moment [N m or N]")
    axes.set_title("moment the muscles could not produce", loc="left")
    if shown:
        axes.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False,
                    borderaxespad=0.0)


def activation_figure(sharing, groups=None):
    """Activations over time, one panel per group of ``groups`` (default
    ``muscle_groups(sharing)``), infeasible frames shaded."""
    return _over_time(sharing, np.asarray(sharing.activations), "activation", "-", groups,
                      y_floor=0.0)


def force_figure(sharing, groups=None):
    """Muscle forces (N) over time, as ``activation_figure``."""
    return _over_time(sharing, np.asarray(sharing.forces), "force", "N", groups, y_floor=0.0,
                      actuator_label="force [N] or torque [N m]")


def figures(sharing, groups=None):
    """[(file name, function making the figure)]: activations.png and
    forces.png (``FILE_NAMES``, fixed whatever the result, so that outputs
    can be checked before the work)."""
    return [(FILE_NAMES[0], lambda: activation_figure(sharing, groups)),
            (FILE_NAMES[1], lambda: force_figure(sharing, groups))]
