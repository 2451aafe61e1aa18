"""``python -m lurempc``: the same as the ``lurempc`` command."""

import sys

from .cli import main

sys.exit(main())
