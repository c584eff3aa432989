"""``python -m hydroqft.cli``: the same command line as ``hydroqft``."""

import sys

from hydroqft.cli import main

if __name__ == "__main__":
    sys.exit(main())
