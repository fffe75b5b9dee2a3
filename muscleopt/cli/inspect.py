"""The `muscleopt inspect` command."""
from __future__ import annotations

import json
from pathlib import Path

import click

from muscleopt.cli.options import global_options, muscles_file_option


@click.command()
@global_options
@click.argument("model", type=click.Path(path_type=Path))
@click.option("--format", "output_format", type=click.Choice(["text", "json"]), default="text",
              help="Output format on stdout.")
@muscles_file_option("Muscles of a URDF model in a separate file.")
@click.pass_obj
def inspect(obj, model, output_format, muscles_file):
    """Print a model's muscles and coordinates.

    \b
    Example:
      muscleopt inspect sample_models/leg_reference.osim --format json
    """
    from muscleopt.mapping.inspection import describe, describe_text
    from muscleopt.io.models import read_model

    description = describe(read_model(model, muscles_file))
    if output_format == "json":
        click.echo(json.dumps(description, indent=2))
    else:
        click.echo(describe_text(description))
