"""``python -m camcourse``: the command line of :mod:`camcourse.cli` (course machinery, no part of the notes)."""

import sys

from .cli import main

sys.exit(main())
