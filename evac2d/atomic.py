"""Writing files so that an interrupted write leaves nothing under the final name, nor a partial file.

:func:`atomic_output` writes to a hidden temporary file beside the final one
and renames it onto the final name only on success. On any failure (an
exception, ``KeyboardInterrupt``, or ``SIGTERM`` while the temporary file
exists) the temporary file and the folders made for it are removed.
:func:`check_output_path` tells early (before minutes of work) whether a path
can be written at all. Errors about the path name the path as given, never
the temporary file.
"""

from __future__ import annotations

import errno
import os
import signal
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType

from evac2d.errors import OutputPathError

_WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EIO, errno.EACCES,
                           errno.EPERM})
"""Errors of writing the temporary file that are about the destination (full disk, read-only, refused)."""


class Terminated(SystemExit):
    """``SIGTERM`` arrived while an :func:`atomic_output` was open; the partial file is already removed.

    A :class:`SystemExit` with code ``128 + SIGTERM`` (143), so a script that
    does not catch it ends as a terminated process would, after the cleanup.
    """

    def __init__(self, signum: int = signal.SIGTERM) -> None:
        super().__init__(128 + signum)
        self.signum = signum


def check_output_path(path: str | Path) -> Path:
    """Check that a file can be written at ``path``, leaving nothing behind.

    Makes the missing folders, creates and deletes a hidden probe file in the
    destination folder, then removes the folders it made.

    Args:
        path: The output file as the user gave it.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OutputPathError: The path is empty or a folder, a folder on the way is
            a file, or the folder refuses new files (one line naming ``path``).
    """
    path = _checked_name(path)
    created = _make_parents(path)
    probe: str | None = None
    try:
        fd, probe = _temporary_file(path, ".probe")
        os.close(fd)
    finally:  # Ctrl-C between making and removing the probe must not leave it behind
        try:
            if probe is not None:
                Path(probe).unlink(missing_ok=True)
        finally:
            _remove_folders(created)
    return path


@contextmanager
def atomic_output(path: str | Path, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it onto ``path`` only on success.

    On any exception (``KeyboardInterrupt`` included) the temporary file, and
    the folders made for it, are removed and the exception propagates. While
    the temporary file exists, ``SIGTERM`` (when its handler is the default
    one and this runs in the main thread) raises :class:`Terminated` so that
    the cleanup runs too. The final file gets the usual permissions
    (``0o666`` less the umask), not ``mkstemp``'s ``0o600``.

    Args:
        path: The final file.
        suffix: Suffix of the temporary file (writers that pick a format by
            suffix need the real one, e.g. ``".partial.mp4"``).

    Raises:
        OutputPathError: ``path`` cannot be written (see :func:`check_output_path`),
            or writing or renaming failed for a reason of the destination
            (full disk, read-only, ``path`` became a folder); names ``path``.
    """
    path = _checked_name(path)
    created = _make_parents(path)
    try:
        fd, tmp_name = _temporary_file(path, suffix or f".partial{path.suffix}")
    except BaseException:
        _remove_folders(created)
        raise
    os.close(fd)
    tmp = Path(tmp_name)
    with _sigterm_raises():
        try:
            yield tmp
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
            os.replace(tmp, path)
        except BaseException as error:
            tmp.unlink(missing_ok=True)
            _remove_folders(created)
            if isinstance(error, OSError) and _about_destination(error, tmp):
                raise _cannot_write(path, error) from error
            raise


def _checked_name(path: str | Path) -> Path:
    if str(path).strip() == "":
        raise OutputPathError("output path is empty (an unset shell variable?); valid: a file path such as "
                              "out/result.json")
    path = Path(path)
    if path.is_dir():
        raise OutputPathError(f"cannot write {path}: it is a folder; valid: a file path (a file inside it, say)")
    return path


def _make_parents(path: Path) -> list[Path]:
    """Make the missing folders of ``path``, outermost first; return the ones made."""
    missing: list[Path] = []
    folder = path.parent
    while not folder.exists():
        if folder.is_symlink():  # a dangling link: mkdir would fail on it
            raise OutputPathError(f"cannot write {path}: {folder} is a broken symbolic link")
        missing.append(folder)
        if folder.parent == folder:
            break
        folder = folder.parent
    if folder.exists() and not folder.is_dir():
        raise OutputPathError(f"cannot write {path}: {folder} is a file, not a folder; valid: a path whose "
                              "folders are folders")
    created: list[Path] = []
    for folder in reversed(missing):
        try:
            folder.mkdir()
        except FileExistsError:
            continue  # made meanwhile by someone else: not ours to remove
        except OSError as error:
            _remove_folders(created)
            raise OutputPathError(f"cannot write {path}: cannot make folder {folder} "
                                  f"({error.strerror or error})") from None
        created.append(folder)
    return created


def _temporary_file(path: Path, suffix: str) -> tuple[int, str]:
    try:
        return tempfile.mkstemp(prefix=f".{path.stem}.", suffix=suffix, dir=path.parent)
    except OSError as error:
        raise OutputPathError(f"cannot write {path}: folder {path.parent} does not accept new files "
                              f"({error.strerror or error})") from None


def _remove_folders(created: list[Path]) -> None:
    """Remove the folders :func:`_make_parents` made, innermost first, if still empty."""
    for folder in reversed(created):
        try:
            folder.rmdir()
        except OSError:
            return


def _about_destination(error: OSError, tmp: Path) -> bool:
    if isinstance(error, OutputPathError):
        return False
    if error.filename is not None:
        return str(error.filename) == str(tmp)
    return error.errno in _WRITE_ERRNOS


def _cannot_write(path: Path, error: OSError) -> OutputPathError:
    if isinstance(error, IsADirectoryError) or path.is_dir():
        return OutputPathError(f"cannot write {path}: it is a folder; valid: a file path")
    return OutputPathError(f"cannot write {path}: {error.strerror or error}")


@contextmanager
def _sigterm_raises() -> Iterator[None]:
    """Within the block, ``SIGTERM`` raises :class:`Terminated` (main thread, default handler only)."""
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield
        return

    def raise_terminated(signum: int, _frame: FrameType | None) -> None:
        raise Terminated(signum)

    signal.signal(signal.SIGTERM, raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
