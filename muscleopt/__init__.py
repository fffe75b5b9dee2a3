"""muscleopt: optimal fiber length and tendon slack length for scaled and
subject-specific musculoskeletal models (Modenese et al. 2016), without OpenSim."""

__version__ = "0.1.0"


def console() -> None:
    """The ``muscleopt`` command. Ctrl-C at any moment, even while the
    command line's modules are still importing (numpy, Pinocchio: the first
    half second), ends in one line and exit code 130, never a traceback."""
    import sys

    try:
        from muscleopt.cli import entry

        code = entry()
    except KeyboardInterrupt:  # before entry() could catch it
        sys.stderr.write("muscleopt: interrupted\n")
        code = 130
    sys.exit(code)
