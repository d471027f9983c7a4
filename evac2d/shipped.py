"""Where the shipped policies live: ``evac2d/_policies`` in a wheel, ``policies/`` in a checkout."""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def policies_dir() -> Path:
    """The folder of shipped policies (recipe + weights + card)."""
    packaged = resources.files("evac2d") / "_policies"
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parent.parent / "policies"


def shipped_policy_path(name: str) -> Path | None:
    """The weights of shipped policy ``name``, or None if it is not there."""
    path = policies_dir() / f"{name}.zip"
    return path if path.is_file() else None
