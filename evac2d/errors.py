"""Error types for bad input: what a user gave (a file, an argument, a key, a value) cannot work.

Every error here is a :class:`ValueError` (so existing ``except ValueError``
code keeps working) and carries a one-line message naming what is wrong,
where (file, line, key or argument) and what would be valid. The ``evac2d``
command prints these as one line; anything else that escapes a command is a
bug and keeps its traceback (see :func:`evac2d.cli.main`); :func:`user_error_message`
tells the two apart.

* :class:`InputError`: the base class. :class:`evac2d.config.ConfigError`
  (scenarios, recipes) and :class:`evac2d.maps.MapError` derive from it.
* :class:`PolicyError`: a policy file that evac2d cannot use.
* :class:`OutputPathError`: an output file that cannot be written where asked.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input; the message is one line naming what is wrong, where, and what is valid."""


class PolicyError(InputError):
    """A policy file that is not a usable evac2d policy (not SB3, another algorithm, other spaces)."""


class OutputPathError(InputError):
    """An output path that cannot be written: its folder is a file, it is a folder, or the folder refuses files."""


def first_line(error: BaseException, with_type: bool = False) -> str:
    """The first line of a library's error message, for a one-line error of ours.

    Args:
        error: The library's exception.
        with_type: Prefix the exception's class name (``"KeyError: 'x'"``).

    Returns:
        The first non-empty line (the class name when the message is empty).
    """
    lines = str(error).strip().splitlines()
    text = lines[0] if lines else ""
    if with_type:
        return f"{type(error).__name__}: {text}".rstrip(": ")
    return text or type(error).__name__


def user_error_message(error: BaseException) -> str | None:
    """The one-line message of an error that is about the user's input, or None for a bug.

    Bad input: :class:`InputError` (ConfigError, PolicyError,
    OutputPathError), :class:`~evac2d.maps.MapError`, an ``OSError`` naming
    its file (``filename``), or one raised by evac2d with a message and no
    errno (``FileNotFoundError("policy file not found: ...")``, a run folder
    that exists).

    Args:
        error: What a command raised.
    """
    if isinstance(error, InputError):  # ConfigError, MapError, PolicyError, OutputPathError, recipe errors
        return _one_line(str(error))
    if isinstance(error, OSError):
        if error.filename is not None:
            names = f"{error.filename}" + (f" -> {error.filename2}" if error.filename2 is not None else "")
            return _one_line(f"{names}: {error.strerror or error}")
        if error.errno is None and str(error):
            return _one_line(str(error))
        return None
    return None


def _one_line(text: str) -> str:
    return "; ".join(line.strip() for line in text.strip().splitlines() if line.strip())
