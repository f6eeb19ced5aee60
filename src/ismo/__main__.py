"""Run the ``ismo`` command line as ``python -m ismo``."""

import sys

from ismo.cli import main

if __name__ == "__main__":
    sys.exit(main())
