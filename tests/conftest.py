"""Shared fixtures: small hand-built maps and the reference folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from evac2d.maps import GridMap, parse_map

REFERENCE_DIR = Path(__file__).resolve().parents[2] / "shared" / "reference"


def make_map(rows: list[str], name: str = "test", cell_size: float = 0.5) -> GridMap:
    """A map from grid rows, with a minimal header."""
    text = f"name: {name}\ncell_size: {cell_size}\n\n" + "\n".join(rows) + "\n"
    return parse_map(text, source=f"<{name}>")


@pytest.fixture
def reference_dir() -> Path:
    if not REFERENCE_DIR.is_dir():
        pytest.skip(f"the paper's reference policies are not at {REFERENCE_DIR}")
    return REFERENCE_DIR
