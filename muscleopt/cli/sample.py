"""The `muscleopt sample` command."""
from __future__ import annotations

from pathlib import Path

import click

from muscleopt.cli.options import global_options, muscles_file_option, setting
from muscleopt.io.files import check_outputs, write_all_atomically
from muscleopt.mapping.settings import pattern_list


@click.command()
@global_options
@click.argument("model", type=click.Path(path_type=Path))
@click.option("--poses", "poses_file", type=click.Path(path_type=Path), required=True,
              help="CSV: coordinate names as header, one pose a row (radians, metres).")
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              help="Output CSV, one row per pose and muscle.")
@click.option("--activation", type=float, default=1.0, show_default=True,
              help="Activation for the fiber-tendon equilibrium.")
@click.option("--muscles", "muscle_patterns", multiple=True,
              help="Muscles (names or glob patterns, comma separated); default all.")
@muscles_file_option("Muscles of a URDF model in a separate file.")
@click.option("--moment-arms", is_flag=True,
              help="Add moment_arm_<coordinate> columns (m, or m/m for a translational "
                   "coordinate; 0 where the muscle does not span it).")
@click.option("--force", is_flag=True, help="Overwrite an existing output file.")
@click.pass_obj
def sample(obj, model, poses_file, output, activation, muscle_patterns, muscles_file,
           moment_arms, force):
    """Musculotendon length and muscle equilibrium of every muscle in given poses.

    Coordinates not named in POSES.csv stay at their default; dependent
    coordinates follow their couplers.

    \b
    Example:
      muscleopt sample sample_models/leg_reference.osim --poses poses.csv -o lengths.csv
    """
    from muscleopt.io.models import read_model
    from muscleopt.io.tables import read_poses
    from muscleopt.mapping.settings import activation_value
    from muscleopt.mapping.sample import write_sample_csv

    activation = setting(activation_value, activation)
    check_outputs([("-o", output)], [model, poses_file, muscles_file], force)
    description = read_model(model, muscles_file)
    poses = read_poses(poses_file, description)
    for warning in poses.warnings:
        obj.info(f"warning: {warning}")
    rows = []

    def write(stream):
        rows.append(write_sample_csv(stream, description, poses, activation,
                                     pattern_list(muscle_patterns), moment_arms=moment_arms))

    write_all_atomically([(output, write)], force=force)
    obj.info(f"wrote {rows[0]} rows ({len(poses)} poses) to {output}")
