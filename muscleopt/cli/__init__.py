"""The muscleopt command line: a thin layer over the library, one module a
command (muscleopt.cli.scale, .batch, ...) on one group.

Messages go to stderr, results the user asked for to stdout or files. A
user's mistake ends in one line and exit code 2; an internal error in exit
code 1 (``--debug`` shows the traceback).
"""
from __future__ import annotations

import os
import sys

# The work is many small arrays: BLAS threads gain nothing and OpenBLAS
# starting them costs ~0.2 s of CPU per process. Set before numpy loads; a
# user's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import click  # noqa: E402  (after the thread setting, as everything below)

from muscleopt import __version__  # noqa: E402
from muscleopt.cli.options import (EXIT_INTERNAL_ERROR, EXIT_INTERRUPTED,  # noqa: E402
                                   EXIT_USER_ERROR, Context)
from muscleopt.errors import UserError  # noqa: E402


@click.group(context_settings={"help_option_names": ["-h", "--help"]},
             invoke_without_command=True, no_args_is_help=False)
@click.version_option(__version__, prog_name="muscleopt")
@click.option("-q", "--quiet", is_flag=True, help="Print no messages, only results.")
@click.option("-v", "--verbose", is_flag=True, help="Print more detail.")
@click.option("--debug", is_flag=True, help="Show the traceback of internal errors.")
@click.pass_context
def main(context, quiet, verbose, debug):
    """Physiologically valid optimal fiber lengths and tendon slack lengths for
    scaled and subject-specific musculoskeletal models (Modenese et al. 2016).

    \b
    Examples:
      muscleopt inspect sample_models/leg_reference.osim
      muscleopt scale sample_models/leg_reference.osim sample_models/leg_target.osim
      muscleopt sample MODEL.osim --poses POSES.csv -o LENGTHS.csv
    """
    context.obj = Context(quiet, verbose, debug)
    if context.invoked_subcommand is None:
        # A bare `muscleopt` asks what there is: the help, on stdout, exit 0.
        click.echo(context.get_help())


# One module a command, each registered here.
from muscleopt.cli.assess import assess  # noqa: E402
from muscleopt.cli.batch import batch  # noqa: E402
from muscleopt.cli.calibrate import calibrate  # noqa: E402
from muscleopt.cli.cache import cache  # noqa: E402
from muscleopt.cli.forces import forces  # noqa: E402
from muscleopt.cli.inspect import inspect  # noqa: E402
from muscleopt.cli.sample import sample  # noqa: E402
from muscleopt.cli.scale import run, scale_command  # noqa: E402

for command in (inspect, sample, scale_command, run, assess, forces, calibrate, batch, cache):
    main.add_command(command)


def entry(argv=None) -> int:
    """Run the CLI and map errors to exit codes."""
    debug = "--debug" in (argv if argv is not None else sys.argv[1:])
    try:
        code = main.main(args=argv, prog_name="muscleopt", standalone_mode=False)
    except click.exceptions.Abort as error:
        # click turns Ctrl-C into Abort: still an interruption, exit 130 as shells expect.
        if isinstance(error.__context__, KeyboardInterrupt):
            click.echo("muscleopt: interrupted", err=True)
            return EXIT_INTERRUPTED
        click.echo("muscleopt: aborted", err=True)
        return EXIT_USER_ERROR
    except click.exceptions.UsageError as error:
        command = error.ctx.command_path if error.ctx is not None else "muscleopt"
        click.echo(f"muscleopt: error: {error.format_message()} (see {command} --help)", err=True)
        return EXIT_USER_ERROR
    except click.exceptions.ClickException as error:
        click.echo(f"muscleopt: error: {error.format_message()}", err=True)
        return EXIT_USER_ERROR
    except UserError as error:
        click.echo(f"muscleopt: error: {error}", err=True)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        click.echo("muscleopt: interrupted", err=True)
        return EXIT_INTERRUPTED
    except Exception as error:  # an internal error: short message, traceback on --debug
        if debug:
            raise
        click.echo(f"muscleopt: internal error: {type(error).__name__}: {error} "
                   "(run with --debug for the traceback)", err=True)
        return EXIT_INTERNAL_ERROR
    # A command may return its exit status (batch: 1 when a target failed).
    return code if isinstance(code, int) and not isinstance(code, bool) else 0


def console() -> None:
    sys.exit(entry())
