"""Exceptions raised by tpgp.

Every error that comes from the tpgp core is a :class:`TpgpError` carrying the core's message.
Errors reading or writing files are also :class:`OSError` (and a missing file a
:class:`FileNotFoundError`), so ``except OSError`` works as it does for the standard library.
Argument errors found before the core is called (wrong dtype, wrong shape) are plain
:class:`TypeError` / :class:`ValueError` naming the argument and the expected shape.
"""

from __future__ import annotations

__all__ = ["TpgpError", "TpgpIOError", "TpgpFileNotFoundError"]


class TpgpError(ValueError):
    """An error reported by the tpgp core (invalid data, model or configuration)."""

    __module__ = "tpgp"


class TpgpIOError(TpgpError, OSError):
    """A file could not be read or written (also an :class:`OSError`)."""

    __module__ = "tpgp"


class TpgpFileNotFoundError(TpgpIOError, FileNotFoundError):
    """A file or directory does not exist (also a :class:`FileNotFoundError`)."""

    __module__ = "tpgp"
