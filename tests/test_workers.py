"""Process pools whose workers end with their parent (evac2d.workers)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PARENT = textwrap.dedent("""
    import os, time
    from evac2d.workers import process_pool

    if __name__ == "__main__":
        pool = process_pool(2)
        pids = sorted({pool.submit(os.getpid).result() for _ in range(4)})  # the workers started so far
        pool.submit(time.sleep, 120)          # a worker busy for two minutes when the parent dies
        print(" ".join(map(str, pids)), flush=True)
        os.kill(os.getpid(), 9)               # SIGKILL: no cleanup of any kind
""")


def _alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie waiting to be reaped counts as ended)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def _workers_after_parent_killed(tmp_path: Path, wait_s: float) -> tuple[list[int], list[int]]:
    """Worker pids of a parent killed with SIGKILL, and those still alive within ``wait_s`` seconds."""
    script = tmp_path / "parent.py"
    script.write_text(PARENT, encoding="utf-8")
    out = tmp_path / "pids.txt"
    with out.open("w") as stdout:  # a file, not a pipe: workers left behind would hold a pipe open
        result = subprocess.run([sys.executable, str(script)], stdout=stdout, stderr=subprocess.DEVNULL,
                                cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=120)
    assert result.returncode == -9
    pids = [int(p) for p in out.read_text().split()]
    assert pids
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.2)
    return pids, [p for p in pids if _alive(p)]


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads process states from /proc")
def test_workers_of_a_killed_parent_exit(tmp_path: Path) -> None:
    # (without the watchdog, a plain ProcessPoolExecutor's busy worker lives on for the two minutes of its job)
    pids, left = _workers_after_parent_killed(tmp_path, wait_s=30.0)  # its watchdog looks every 0.5 s
    for pid in left:
        os.kill(pid, 9)
    assert left == [], f"workers {left} of {pids} outlived their parent"
