"""``muscleopt calibrate``: passive force-length curves fitted to measured
passive joint moments (a thin layer over muscleopt.calibrate; numpy, scipy
and matplotlib are imported only when the command runs)."""
from __future__ import annotations

import csv
import io
from pathlib import Path

import click

from muscleopt.cli.options import global_options
from muscleopt.errors import UserError

PLOT_NAME = "passive_moment_{}.png"


def read_groups(path: Path) -> dict[str, str]:
    """muscle -> group from a CSV with a ``muscle,group`` header."""
    from muscleopt.io.files import read_regular

    try:
        text = read_regular(path, what="groups file").decode("utf-8-sig")
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a CSV file of muscle groups (not UTF-8 text)") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    header = [c.strip() for c in next(reader, [])]
    if header != ["muscle", "group"]:
        raise UserError(f"{path}:1: the header must be 'muscle,group', got {','.join(header)!r}")
    groups: dict[str, str] = {}
    for row in reader:
        if not row:
            continue
        if len(row) != 2 or not row[0].strip() or not row[1].strip():
            raise UserError(f"{path}:{reader.line_num}: expected a muscle and a group")
        muscle = row[0].strip()
        if muscle in groups:
            raise UserError(f"{path}:{reader.line_num}: muscle {muscle} is listed twice")
        groups[muscle] = row[1].strip()
    return groups


def summary_lines(result) -> list[str]:
    from muscleopt.calibrate.report import rmse_rows

    lines = [f"{result.model.name}: {len(result.muscles)} muscles, "
             f"{result.fit_rows.size} samples fitted, {result.holdout_rows.size} held out; "
             f"{result.evaluations} evaluations, {result.cpu_seconds:.1f} s CPU",
             f"{'samples':<9}{'moment about':<20}{'RMSE before':>12}{'after':>10}  [N m]"]
    for label, name, before, after in rmse_rows(result):
        lines.append(f"{label:<9}{name:<20}{before:>12.3f}{after:>10.3f}")
    for tag, change in result.changes().items():
        lines.append(f"mean |change| of {tag}: {change:.4g}")
    return lines


@click.command("calibrate")
@global_options
@click.argument("model", type=click.Path(path_type=Path))
@click.option("--passive-moments", "moments", required=True, metavar="silder2007|FILE.csv",
              help="Measured passive moments: a bundled data set (silder2007: Silder et al. "
                   "2007 within Uhlrich et al. 2022's ranges; silder2007-full: all samples) or "
                   "a CSV (coordinate columns, moment_<coordinate> columns in N m, one pose a "
                   "row, empty = not measured).")
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              help="The calibrated model (.osim): only the fitted values change.")
@click.option("--report", type=click.Path(path_type=Path), default=None,
              help="Report CSV: per-muscle values before and after, per-joint RMSE before "
                   "and after on the fitted and held-out samples.")
@click.option("--plots", "plots_folder", type=click.Path(path_type=Path), default=None,
              help="Also write passive_moment_<coordinate>.png into this folder (made if "
                   "missing; its parent must exist).")
@click.option("--degrees", is_flag=True,
              help="The CSV's coordinate columns are in degrees (default radians).")
@click.option("--rigid-tendon", is_flag=True,
              help="Every tendon rigid (fast); default: tendons as the model has them.")
@click.option("--fit", "fit_extra", type=click.Choice(["tendon-slack"]), multiple=True,
              help="Also fit tendon_slack_length (0.9 to 1.1 times its start).")
@click.option("--groups", "groups_file", type=click.Path(path_type=Path), default=None,
              help="CSV 'muscle,group': the muscles of a group share one change.")
@click.option("--regularization", type=float, default=1.0, show_default=True,
              help="Weight W of the mean squared parameter change (in units of 0.1 strain, "
                   "2 %% of l_s) against the mean squared moment error (N^2 m^2).")
@click.option("--holdout", type=int, default=4, show_default=True,
              help="Keep every K-th measured sample out of the fit and report its RMSE (0: none).")
@click.option("--strict", is_flag=True, help="Refuse poses outside a coordinate's range.")
@click.option("--force", is_flag=True, help="Overwrite existing outputs.")
def calibrate(model, moments, output, report, plots_folder, degrees, rigid_tendon, fit_extra,
              groups_file, regularization, holdout, strict, force):
    """Fit the passive force-length curves of the muscles that span the data's
    coordinates to measured passive joint moments.

    \b
    muscleopt calibrate LaiUhlrich2022.osim --passive-moments silder2007 \\
        -o LaiUhlrich2022_calibrated.osim --report calibration.csv --plots figures
    """
    from muscleopt.io.files import check_outputs, write_all_atomically

    from muscleopt.calibrate.data import DATA_SETS, check_against_model, passive_moments_data
    from muscleopt.calibrate.fit import CalibrationSettings
    from muscleopt.io.models import read_model

    if not model.is_file():
        raise UserError(f"{model}: no such model file")
    if moments not in DATA_SETS and not Path(moments).is_file():
        raise UserError(f"{moments}: no such file, nor a bundled data set "
                        f"({', '.join(DATA_SETS)})")
    if plots_folder is not None:
        if plots_folder.exists() and not plots_folder.is_dir():
            raise UserError(f"{plots_folder}: --plots must be a folder, and this is a file")
        if not (plots_folder.parent if str(plots_folder.parent) else Path(".")).is_dir():
            raise UserError(f"{plots_folder}: the folder {plots_folder.parent} does not exist")
    settings = CalibrationSettings(rigid_tendon=rigid_tendon,
                                   fit_tendon_slack="tendon-slack" in fit_extra,
                                   regularization=regularization, holdout=holdout,
                                   groups=read_groups(groups_file) if groups_file else {})
    data = passive_moments_data(moments, degrees)
    checked = [("-o", output), ("--report", report)]
    inputs = [model, groups_file] + ([] if moments in DATA_SETS else [Path(moments)])
    the_model = read_model(model)
    plot_paths = []
    if plots_folder is not None:
        plot_paths = [plots_folder / PLOT_NAME.format(c) for c in data.moment_coordinates]
        if plots_folder.is_dir():  # else made just before the write
            checked += [("--plots", p) for p in plot_paths]
    check_outputs(checked, inputs, force=force)
    for warning in check_against_model(data, the_model, strict):
        click.echo(f"warning: {warning}", err=True)
    from muscleopt.calibrate.fit import calibrate as fit
    from muscleopt.calibrate.report import moment_figures, report_csv
    from muscleopt.calibrate.write import calibrated_osim

    if not the_model.format.startswith("osim"):
        raise UserError(f"{model}: writing a calibrated model is built for OpenSim .osim files "
                        "only")
    result = fit(the_model, data, settings)
    contents = [(output, calibrated_osim(result))]
    if report is not None:
        contents.append((report, report_csv(result)))
    if plots_folder is not None:
        from muscleopt.assess.plots import png_bytes

        figures = moment_figures(result)
        contents += [(path, png_bytes(figures[c]))
                     for path, c in zip(plot_paths, data.moment_coordinates)]
        plots_folder.mkdir(exist_ok=True)  # only now: a refused run leaves no folder
    write_all_atomically(contents, force=force)
    for line in summary_lines(result):
        click.echo(line)
    written = ", ".join(str(path) for path, _ in contents[:2])
    extra = f" and {len(plot_paths)} figures in {plots_folder}" if plot_paths else ""
    click.echo(f"wrote {written}{extra}")
