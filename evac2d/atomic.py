"""Writing files so that an interrupted write leaves nothing under the final name."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_output(path: str | Path, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it onto ``path`` only on success.

    On any exception (``KeyboardInterrupt`` included) the temporary file is
    removed and the exception propagates. The final file gets the usual
    permissions (``0o666`` less the umask), not ``mkstemp``'s ``0o600``.

    Args:
        path: The final file.
        suffix: Suffix of the temporary file (writers that pick a format by
            suffix need the real one, e.g. ``".partial.mp4"``).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=suffix or f".partial{path.suffix}",
                                    dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
