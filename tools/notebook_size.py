"""Refuse notebooks over the course's size budget (1 MB each; pre-commit and ``make notebooks``).

Lecture notebooks are committed with their outputs, and every byte is downloaded by
each student and re-read by nbval on every test run; a figure saved at too high a
resolution or an explorer's state stored many times over shows up here first.

    python tools/notebook_size.py [--max-bytes N] NOTEBOOK...
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

BUDGET = 1_000_000  # bytes; the brief's "under 1 MB each"


def too_big(paths, max_bytes=BUDGET):
    """(path, size) of each notebook in ``paths`` larger than ``max_bytes``."""
    sizes = ((Path(p), Path(p).stat().st_size) for p in paths)
    return [(p, n) for p, n in sizes if n > max_bytes]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("paths", nargs="+", help="notebooks to check")
    parser.add_argument("--max-bytes", type=int, default=BUDGET, help=f"budget per notebook (default {BUDGET})")
    args = parser.parse_args(argv)
    if args.max_bytes <= 0:
        parser.error(f"--max-bytes must be > 0, got {args.max_bytes}")
    over = too_big(args.paths, args.max_bytes)
    for path, size in over:
        print(
            f"{path}: {size / 1e6:.2f} MB, over the {args.max_bytes / 1e6:.2f} MB budget "
            "(smaller figures, fewer stored explorer states; see CONTRIBUTING.md)",
            file=sys.stderr,
        )
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main())
