"""Print the physics mode's pedestrian-validation figures (RiMEA 1, RiMEA 6, bottleneck).

Usage: ``python scripts/validate_physics.py``; the scenarios are in :mod:`evac2d.validation`.
"""

from evac2d.validation import main

if __name__ == "__main__":
    main()
