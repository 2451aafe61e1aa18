"""``python -m lurempc``: the same as the ``lurempc`` command."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
