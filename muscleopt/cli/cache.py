"""The `muscleopt cache` command."""
from __future__ import annotations

import json
from pathlib import Path

import click

from muscleopt.cli.options import cache_folder, global_options


@click.group()
@global_options
def cache():
    """Inspect or empty the cache of reference plans.

    \b
    Examples:
      muscleopt cache info
      muscleopt cache clear --cache /scratch/muscleopt-cache
    """


@cache.command()
@global_options
@click.option("--cache", "cache_dir", type=click.Path(path_type=Path), default=None,
              help="The cache folder (default: the user's cache directory).")
@click.option("--format", "output_format", type=click.Choice(["text", "json"]), default="text")
def info(cache_dir, output_format):
    """The cache's folder, entries and size."""
    from muscleopt.cohort.cache import cache_info

    described = cache_info(cache_folder(cache_dir, False))
    if output_format == "json":
        click.echo(json.dumps(described, indent=2))
        return
    count = len(described["entries"])
    click.echo(f"{described['directory']}: {count} {'entry' if count == 1 else 'entries'}, "
               f"{described['bytes'] / 1e6:.1f} MB")
    for entry in described["entries"]:
        if "corrupt" in entry:
            click.echo(f"  {entry['file']}: corrupt ({entry['corrupt']})")
            continue
        settings = ", ".join(f"{k}={v}" for k, v in (entry.get("settings") or {}).items()
                             if v is not None)
        click.echo(f"  {entry['reference']} ({entry['muscles']} muscles; {settings}) "
                   f"{entry['bytes'] / 1e6:.1f} MB, {entry['created']}")


@cache.command()
@global_options
@click.option("--cache", "cache_dir", type=click.Path(path_type=Path), default=None,
              help="The cache folder (default: the user's cache directory).")
@click.pass_obj
def clear(obj, cache_dir):
    """Remove every cached reference plan."""
    from muscleopt.cohort.cache import clear_cache

    folder = cache_folder(cache_dir, False)
    obj.info(f"removed {clear_cache(folder)} entries from {folder}")
