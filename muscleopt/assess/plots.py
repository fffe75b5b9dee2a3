"""Figures of an assessment (matplotlib, headless: Figure objects with the
Agg canvas, no pyplot state): per muscle the normalized fiber length of the
reference and of each model, a summary like Modenese et al. (2016) Fig. 4,
the change of l_o and l_s, and the convergence profile (their Fig. 3).

Every function returns a ``matplotlib.figure.Figure``; ``png_bytes`` renders
one. Nothing is written here. Units: as labelled on each axis.
"""
from __future__ import annotations

import io
import math
import re
import textwrap

import numpy as np

REFERENCE_COLOUR = "black"
# One colour per model, the same in every figure (matplotlib's tab10, colour-blind safer order).
MODEL_COLOURS = ["#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442"]
STYLE = {"font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 8,
         "axes.spines.top": False, "axes.spines.right": False, "axes.grid": True,
         "grid.alpha": 0.3, "figure.dpi": 100, "savefig.dpi": 120}


def _figure(width: float, height: float):
    import matplotlib
    from matplotlib.figure import Figure

    with matplotlib.rc_context(STYLE):
        figure = Figure(figsize=(width, height), layout="constrained")
    return figure


def _styled(function):
    """Run a figure builder under the shared style (rc parameters are read
    when artists are made)."""
    def wrapper(*args, **kwargs):
        import matplotlib
        with matplotlib.rc_context(STYLE):
            return function(*args, **kwargs)
    wrapper.__name__, wrapper.__doc__ = function.__name__, function.__doc__
    return wrapper


def colour(index: int) -> str:
    return MODEL_COLOURS[index % len(MODEL_COLOURS)]


# Distinct colours for many lines (a convergence profile's muscles): tab20's hues.
MUSCLE_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
                  "#7f7f7f", "#bcbd22", "#17becf", "#aec7e8", "#ffbb78", "#98df8a", "#ff9896",
                  "#c5b0d5", "#c49c94", "#f7b6d2", "#c7c7c7", "#dbdb8d", "#9edae5"]
# Up to this many muscles are named in a convergence figure's legend.
MAX_LEGEND_MUSCLES = 20
BASELINE_PREFIX = "scaletool:"


def display_name(model_name: str) -> str:
    """A model's name as a legend shows it: the Scale-tool baseline said in words."""
    if model_name.startswith(BASELINE_PREFIX):
        return f"Scale tool baseline ({model_name[len(BASELINE_PREFIX):]})"
    return model_name


def _coordinate_label(reference, name: str) -> tuple[str, float]:
    """Axis label and the factor from model units (rad, m) to shown units."""
    coordinate = reference.coordinates.get(name)
    if coordinate is not None and coordinate.motion_type == "translational":
        return f"{name} [m]", 1.0
    return f"{name} [deg]", 180.0 / math.pi


@_styled
def fiber_length_figure(assessment, muscle: str):
    """The normalized fiber length of the reference and of each model over the
    used poses: against the coordinate when the muscle spans one, otherwise
    over the poses ordered by the reference's value, each model's difference
    from the reference shaded."""
    figure = _figure(6.4, 3.8)
    axes = figure.add_subplot()
    entries = [(i, m, m.muscle(muscle)) for i, m in enumerate(assessment.models)]
    entries = [(i, m, a) for i, m, a in entries if a.used is not None]
    if not entries:
        axes.set_title(f"{muscle}: not assessed")
        return figure
    first = entries[0][2]
    used = first.used
    for _, _, a in entries[1:]:
        used = used & a.used
    single = len(first.coordinates) == 1
    if single:
        label, factor = _coordinate_label(assessment.reference, first.coordinates[0])
        x_all = first.poses[:, 0] * factor
        order = np.argsort(x_all[used], kind="stable")
        x = x_all[used][order]
        axes.set_xlabel(label)
    else:
        order = np.argsort(first.reference_fiber_length[used], kind="stable")
        x = np.arange(1, order.size + 1)
        # Wrapped: a muscle over many coordinates would push the label off the figure.
        axes.set_xlabel(textwrap.fill(f"pose, ordered by the reference's value "
                                      f"({' × '.join(first.coordinates)})", 90))
    reference = first.reference_fiber_length[used][order]
    titles = [muscle]
    for i, model, a in entries:
        values = a.model_fiber_length[used][order]
        if single:
            axes.plot(x, values, color=colour(i), linewidth=1.1, label=display_name(model.name))
        else:
            # Many poses: the model's values as dots, their spread along the
            # ordering (10th to 90th percentile of a moving window) as a band.
            axes.plot(x, values, ".", color=colour(i), markersize=2.5, alpha=0.45,
                      label=display_name(model.name))
            low, high = _moving_band(values)
            axes.fill_between(x, low, high, color=colour(i), alpha=0.25, linewidth=0)
        if a.metrics is not None:
            titles.append(f"RMSE {a.metrics.rmse:.4f}  {display_name(model.name)}")
    axes.plot(x, reference, color=REFERENCE_COLOUR, linewidth=1.6, label="reference", zorder=5)
    axes.set_ylabel("normalized fiber length [-]")
    axes.set_title("\n".join(titles), loc="left")
    axes.legend(loc="best", frameon=False, markerscale=3)
    return figure


def _moving_band(values: np.ndarray, low: float = 10, high: float = 90):
    """Percentiles of a centred moving window (about 4 % of the poses, at
    least 5) over ``values`` (n,)."""
    from numpy.lib.stride_tricks import sliding_window_view

    window = max(5, values.size // 25) | 1
    if values.size < window:
        return values, values
    padded = np.pad(values, window // 2, mode="edge")
    windows = sliding_window_view(padded, window)
    return np.percentile(windows, low, axis=1), np.percentile(windows, high, axis=1)


def _muscle_order(assessment) -> list[str]:
    names: list[str] = []
    for model in assessment.models:
        names.extend(m.muscle for m in model.muscles if m.muscle not in names)
    return names


def _grouped_bars(axes, assessment, names, value, error=None):
    """One bar per muscle and model, side by side; a BarContainer per model."""
    count = len(assessment.models)
    width = 0.8 / count
    positions = np.arange(len(names))
    for i, model in enumerate(assessment.models):
        heights, errors = [], []
        for name in names:
            try:
                muscle = model.muscle(name)
            except KeyError:
                muscle = None
            heights.append(value(muscle) if muscle is not None else math.nan)
            errors.append(error(muscle) if (error and muscle is not None) else math.nan)
        offset = (i - (count - 1) / 2) * width
        axes.bar(positions + offset, heights, width, color=colour(i), label=display_name(model.name),
                 yerr=errors if error else None, capsize=1.5 if error else 0,
                 error_kw={"elinewidth": 0.7, "ecolor": "0.25"})
    axes.set_xticks(positions, names, rotation=60, ha="right", rotation_mode="anchor")
    axes.set_xlim(-0.6, len(names) - 0.4)
    axes.grid(axis="x", visible=False)


def _metric(field):
    return lambda m: getattr(m.metrics, field) if m.metrics is not None else math.nan


def _width(names) -> float:
    return max(6.4, 0.28 * len(names) + 1.5)


@_styled
def summary_figure(assessment):
    """RMSE, and mean error ± SD, per muscle, one bar colour per model
    (Modenese et al. 2016, Fig. 4)."""
    names = _muscle_order(assessment)
    figure = _figure(_width(names), 6.0)
    top, bottom = figure.subplots(2, 1, sharex=True)
    _grouped_bars(top, assessment, names, _metric("rmse"))
    top.set_ylabel("RMSE of normalized fiber length [-]")
    top.set_title(f"Tracking of the reference's normalized fiber length (N_error = "
                  f"{assessment.n_error})", loc="left")
    top.legend(loc="upper left", frameon=False)
    _grouped_bars(bottom, assessment, names, _metric("mean_error_percent"),
                  _metric("sd_error_percent"))
    bottom.set_ylabel("mean error ± SD [%]")
    bottom.set_ylim(bottom=0)
    top.set_ylim(bottom=0)
    return figure


@_styled
def parameter_change_figure(assessment):
    """The change of l_o and l_s from the reference's, per muscle and model."""
    names = _muscle_order(assessment)
    figure = _figure(_width(names), 6.0)
    top, bottom = figure.subplots(2, 1, sharex=True)
    _grouped_bars(top, assessment, names, lambda m: m.optimal_fiber_length_change_percent)
    top.set_ylabel("optimal fiber length change [%]")
    top.set_title("Parameters relative to the reference", loc="left")
    top.legend(loc="upper left", frameon=False)
    _grouped_bars(bottom, assessment, names, lambda m: m.tendon_slack_length_change_percent)
    bottom.set_ylabel("tendon slack length change [%]")
    for axes in (top, bottom):
        axes.axhline(0.0, color="0.3", linewidth=0.8)
    return figure


@_styled
def convergence_figure(result):
    """The change of l_o, l_s and RMSE from the previous n_eval, one line per
    muscle, with the tolerance (Modenese et al. 2016, Fig. 3)."""
    from muscleopt.assess.convergence import QUANTITIES

    figure = _figure(11.0, 3.8)
    panels = figure.subplots(1, 3)
    titles = {"optimal_fiber_length": "Optimal fiber length",
              "tendon_slack_length": "Tendon slack length", "rmse": "RMSE"}
    later = np.asarray(result.n_evals[1:])
    for axes, quantity in zip(panels, QUANTITIES):
        changes = result.changes[quantity]
        named = len(result.muscles) <= MAX_LEGEND_MUSCLES
        for i, name in enumerate(result.muscles):
            axes.plot(later, changes[i], color=MUSCLE_COLOURS[i % len(MUSCLE_COLOURS)],
                      linewidth=1.0, alpha=0.9, gid=name,
                      label=name if named and axes is panels[-1] else None)
        axes.axhline(result.tolerance, color="#D55E00", linestyle="--", linewidth=1.0,
                     label=f"tolerance {result.tolerance:g} %")
        if result.n_eval_converged is not None:
            axes.axvline(result.n_eval_converged, color="#009E73", linewidth=1.0,
                         label=f"converged from n_eval = {result.n_eval_converged}")
        if len(result.muscles) and np.isfinite(changes[:, -1]).any():
            worst = int(np.nanargmax(changes[:, -1]))  # name the muscle that moves most at the end
            axes.annotate(result.muscles[worst], (later[-1], changes[worst, -1]),
                          xytext=(-4, 4), textcoords="offset points", ha="right", fontsize=8)
        axes.set_title(titles[quantity], loc="left")
        axes.set_xlabel("evaluation points per coordinate (n_eval)")
        axes.set_xticks(later)
        axes.set_ylim(bottom=0)
    panels[0].set_ylabel("change from previous n_eval [%]")
    panels[0].legend(loc="upper right", frameon=False)
    if len(result.muscles) and len(result.muscles) <= MAX_LEGEND_MUSCLES:
        # One colour a muscle, named once, beside the last panel.
        panels[-1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False,
                          ncols=1 if len(result.muscles) <= 10 else 2, borderaxespad=0.0,
                          handles=[line for line in panels[-1].get_lines()
                                   if line.get_gid() in result.muscles])
    return figure


def _file_name(text: str) -> str:
    """Letters (any script), digits, '.', '_' and '-' kept; anything else a file
    name may not hold (on some system) becomes '_'."""
    return re.sub(r"[^\w.-]+", "_", text)


def _unique_file_names(names) -> list[str]:
    """One file name per muscle: names that map to the same file name (also
    when they differ only in case, one file on macOS and Windows) get -2, -3."""
    from muscleopt.io.files import unique_stems
    return unique_stems(_file_name(name) for name in names)


def figures(assessment, convergence=None):
    """Every figure, as (the file name it is saved under, a function making
    it): figures are made one at a time when asked for (a model may have
    hundreds of muscles)."""
    out = [("summary.png", lambda: summary_figure(assessment)),
           ("parameter_changes.png", lambda: parameter_change_figure(assessment))]
    names = _muscle_order(assessment)
    for name, file_name in zip(names, _unique_file_names(names)):
        out.append((f"fiber_length_{file_name}.png",
                    lambda name=name: fiber_length_figure(assessment, name)))
    if convergence is not None:
        out.append(("convergence.png", lambda: convergence_figure(convergence)))
    return out


def png_bytes(figure) -> bytes:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return buffer.getvalue()
