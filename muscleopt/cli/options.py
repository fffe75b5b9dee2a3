"""What the commands share, defined once: the context and global options, the
exit codes, the settings built from options (their errors said in the
options' words), and the options themselves: what the reference is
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

from muscleopt.errors import UserError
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

# The fields of ScaleSettings, as options (scale_settings() below builds one).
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

# Muscles named differently, and mirrored muscles fitted as one (scale, batch).
transfer_options = _stack(
    click.option("--muscle-map", type=click.Path(path_type=Path), default=None,
                 help="CSV with columns reference,target pairing muscles named differently "
                      "(the others match by exact name)."),
    click.option("--symmetric", is_flag=True,
                 help="Give mirrored muscles identical values, fitted on both sides' poses."),
    click.option("--mirror", "mirror_pattern", default=None, metavar="RIGHT,LEFT",
                 help="How mirrored muscles are named, one * for the shared part (default "
                      "*_r,*_l); implies --symmetric."),
)


def mirror_pattern_of(symmetric: bool, mirror_pattern: str | None):
    """The MirrorPattern --symmetric/--mirror ask for, None for neither."""
    from muscleopt.mapping.names import MirrorPattern

    if not symmetric and mirror_pattern is None:
        return None
    return MirrorPattern.parse(mirror_pattern) if mirror_pattern else MirrorPattern()


EXIT_USER_ERROR = 2
EXIT_INTERNAL_ERROR = 1
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report it
# A breached gate is a result, not a mistake: exit 1 (2 stays a user's mistake).
EXIT_GATE = 1


def _non_negative_limit(context, parameter, value):
    """Refuse a negative, NaN or infinite limit as a user's mistake (one line, exit 2)."""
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


class Context:
    def __init__(self, quiet: bool, verbose: bool, debug: bool):
        self.quiet, self.verbose, self.debug = quiet, verbose, debug

    def info(self, message: str) -> None:
        if not self.quiet:
            click.echo(message, err=True)


def global_options(command):
    """--version, -q/-v/--debug accepted after the command too (``muscleopt scale A B -q``)."""
    from muscleopt import __version__

    def flag(attribute):
        def callback(context, parameter, value):
            if value:
                setattr(context.find_object(Context), attribute, True)
        return callback

    for names, attribute, text in ((("-q", "--quiet"), "quiet", "Print no messages, only results."),
                                   (("-v", "--verbose"), "verbose", "Print more detail."),
                                   (("--debug",), "debug", "Show the traceback of internal errors.")):
        command = click.option(*names, attribute + "_", is_flag=True, expose_value=False,
                               callback=flag(attribute), help=text)(command)
    return click.version_option(__version__, prog_name="muscleopt")(command)


def parse_range(text: str | None):
    if text is None:
        return None
    try:
        low, high = (float(v) for v in text.split(","))
    except ValueError:
        raise UserError(f"--fiber-range must be LO,HI (two numbers), got {text!r}") from None
    return low, high


# The CLI option of each ScaleSettings field, to say a library error in the CLI's words.
OPTIONS = {"n_eval": "--n-eval", "min_increment": "--min-increment", "activation": "--activation",
           "muscles": "--muscles", "coordinates": "--coordinates", "fiber_range": "--fiber-range",
           "sampling": "--sampling", "max_poses": "--max-poses"}


def setting(check, *args, shown=None, **values):
    """``check(*args, **values)`` (a ScaleSettings or one of its field checks)
    with its SettingError said in the CLI's words."""
    from muscleopt.mapping.settings import SettingError

    try:
        return check(*args, **values)
    except SettingError as error:
        shown = shown if error.field == "min_increment" else None
        raise UserError(error.say(OPTIONS.get(error.field, error.field), shown)) from None


def scale_settings(*, min_increment_degrees=None, **values):
    """One ScaleSettings from the CLI's values (``--min-increment`` in
    degrees); its errors said in the CLI's words."""
    from muscleopt.mapping.settings import ScaleSettings

    if min_increment_degrees is not None:
        values["min_increment"] = math.radians(min_increment_degrees)
    return setting(ScaleSettings, shown=min_increment_degrees, **values)


# The CLI option of each ForceSettings field.
FORCE_OPTIONS = {"method": "--force-scaling", "height": "--height", "mass": "--mass",
                 "reference_height": "--reference-height", "reference_mass": "--reference-mass",
                 "specific_tension": "--specific-tension"}


def force_settings(method="none", **values):
    """One ForceSettings from the CLI's values; its errors said in the
    CLI's words. Heights and masses given with no method that uses them
    are refused: they would silently change nothing."""
    from muscleopt.mapping.force import ForceSettings, MissingSettingError, used_by
    from muscleopt.mapping.settings import SettingError

    unused = [FORCE_OPTIONS[k] for k, v in values.items()
              if v is not None and k != "specific_tension" and k not in used_by(method)]
    if unused:
        raise UserError(f"{', '.join(unused)} {'has' if len(unused) == 1 else 'have'} no effect "
                        f"with --force-scaling {method} (volume uses the heights and masses, "
                        "mass only the masses)")
    try:
        return ForceSettings(method, **{k: v for k, v in values.items() if v is not None})
    except MissingSettingError as error:
        raise UserError(error.say(FORCE_OPTIONS[error.field], method_name="--force-scaling")) \
            from None
    except SettingError as error:
        raise UserError(error.say(FORCE_OPTIONS.get(error.field, error.field))) from None


def check_model_suffix(output: Path, edited: Path, option: str) -> None:
    """The optimized model is written in its input's format: refuse an output
    name that says another (``-o out.csv`` would hold XML)."""
    from muscleopt.io.formats import format_of_file

    allowed = set(format_of_file(edited).suffixes)
    if output.suffix.lower() not in allowed:
        raise UserError(f"{output}: {option} is the optimized model, written in the format of "
                        f"{edited.name}; give a name ending in {' or '.join(sorted(allowed))}")


def cache_options(function):
    """--cache DIR / --no-cache: where reference plans are kept."""
    function = click.option("--no-cache", is_flag=True,
                            help="Neither read nor store the reference plan in the cache.")(function)
    return click.option("--cache", "cache_dir", type=click.Path(path_type=Path), default=None,
                        help="Folder of cached reference plans (default: the user's cache "
                             "directory, e.g. ~/.cache/muscleopt).")(function)


def cache_folder(cache_dir, no_cache):
    """The cache folder the options ask for, None without a cache."""
    from muscleopt.cohort.cache import default_cache_dir

    if no_cache:
        return None
    return cache_dir if cache_dir is not None else default_cache_dir()
