"""Print evac2d's speed figures (same as ``evac2d bench``).

Usage: ``python scripts/bench.py [--only grid,physics,render,training] [--quick]``
"""

import sys

from evac2d.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
