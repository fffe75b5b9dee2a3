"""``python -m muscleopt`` and the ``muscleopt`` command (the console script
``muscleopt.__main__:console``).

Nothing is imported before the ``try``: Ctrl-C at any moment, even while the
command line's modules are still importing (numpy, Pinocchio, lxml: the first
half second), ends in one line and exit code 130, never a traceback.
"""


def console() -> None:
    import sys

    try:
        from muscleopt.cli import entry

        code = entry()
    except KeyboardInterrupt:  # before entry() could catch it
        sys.stderr.write("muscleopt: interrupted\n")
        code = 130
    sys.exit(code)


if __name__ == "__main__":
    console()
