"""``python -m cem``: the ``cem`` command line, for when the console script is not on PATH."""

from cem_core.cli import main

if __name__ == "__main__":
    main()
