"""Options that several commands share, defined once: what the reference is
sampled with (``scale``, ``batch``; the pose design also ``assess``), the
muscles files of URDF models, the reference subject of force scaling, and
the gates on a mapping's quality (``assess``, ``batch``).
Only click and the settings' defaults are imported here, so the command
modules can import this at their top."""
from __future__ import annotations

import math
from functools import reduce
from pathlib import Path

import click

from muscleopt.mapping.settings import DEFAULT_MAX_POSES


def _stack(*options):
    """One decorator applying ``options`` in the order listed (top first in --help)."""
    return lambda function: reduce(lambda f, option: option(f), reversed(options), function)


# The pose design and its budget (``assess`` takes these two with its own --n-error grid).
design_options = _stack(
    click.option("--sampling", type=click.Choice(["auto", "grid", "sobol"]), default="auto",
                 show_default=True, help="Pose design: the full grid, a scrambled Sobol sequence, "
                 "or auto (the grid when it fits --max-poses, otherwise Sobol)."),
    click.option("--max-poses", type=int, default=DEFAULT_MAX_POSES, show_default=True,
                 help="Pose budget per muscle group (per set of spanned coordinates)."),
)

# The fields of ScaleSettings, as options (scale_settings() in muscleopt.cli builds one).
sampling_options = _stack(
    click.option("--n-eval", type=int, default=10, show_default=True,
                 help="Points per spanned coordinate (full-factorial grid)."),
    click.option("--min-increment", type=float, default=None,
                 help="Never sample a rotational coordinate closer than DEG degrees."),
    design_options,
    click.option("--fiber-range", default=None, help="Also drop poses with normalized fiber "
                 "length outside LO,HI (e.g. 0.5,1.5)."),
    click.option("--muscles", "muscle_patterns", multiple=True,
                 help="Muscles to optimize (names or glob patterns, comma separated); default all."),
    click.option("--coordinates", "coordinate_patterns", multiple=True,
                 help="Coordinates that may be sampled (names or glob patterns); default all."),
    click.option("--activation", type=float, default=1.0, show_default=True,
                 help="Activation of the reference equilibrium."),
)


def muscles_file_option(text: str, multiple: bool = False):
    """--muscles-file: the muscles of a URDF model kept in a file of their own
    (the target's, or with ``multiple`` each model's); ``text`` its help."""
    return click.option("--muscles-file", "muscles_file", type=click.Path(path_type=Path),
                        multiple=multiple, default=() if multiple else None, help=text)



reference_muscles_file_option = click.option(
    "--reference-muscles-file", type=click.Path(path_type=Path), default=None,
    help="Muscles of a URDF reference in a separate file.")

# The reference subject and the method of force scaling (the subject's own height and mass
# come from scale's --height/--mass or from batch's manifest).
reference_subject_options = _stack(
    click.option("--reference-height", type=float, default=None,
                 help="Height of the reference model's subject (m)."),
    click.option("--reference-mass", type=float, default=None,
                 help="Body mass of the reference model's subject (kg)."),
    click.option("--specific-tension", type=float, default=60.0, show_default=True,
                 help="N/cm^2, for the muscle volumes V = F l_o / sigma in the report."),
)

# A breached gate is a result, not a mistake: exit 1 (2 stays a user's mistake).
EXIT_GATE = 1


def _non_negative_limit(context, parameter, value):
    """Refuse a negative, NaN or infinite limit as a user's mistake (one line, exit 2)."""
    from muscleopt.errors import UserError

    if value is not None and not (math.isfinite(value) and value >= 0):
        raise UserError(f"{parameter.opts[0]} must be a non-negative finite number, got {value}")
    return value


# The gates on the mapping's quality (normalized fiber length of the model against the
# reference's, as `muscleopt assess` computes it), shared by ``assess`` and ``batch``.
mapping_gate_options = _stack(
    click.option("--max-rmse", type=float, default=None, callback=_non_negative_limit,
                 help="Gate: exit 1 when an assessed muscle's normalized fiber length RMSE is "
                      "above X."),
    click.option("--max-mean-error-percent", type=float, default=None,
                 callback=_non_negative_limit,
                 help="Gate: exit 1 when an assessed muscle's mean normalized fiber length "
                      "error is above P %."),
)
