"""Exceptions raised by cardiotone.

Every user-facing error is a :class:`CardiotoneError` whose one-line message names the bad
file, record, parameter or value and says what to do. The command line prints that line and
exits with status 2.
"""

from __future__ import annotations

__all__ = [
    "BadInput",
    "BadRecord",
    "CardiotoneError",
    "ChecksumMismatch",
    "DownloadError",
    "OutputExists",
    "RecordNotFound",
    "TooFewIntervals",
]


class CardiotoneError(Exception):
    """Base class of every error cardiotone raises on purpose."""


class BadInput(CardiotoneError, ValueError):
    """An argument or data value cannot be used (wrong units, NaN, impossible parameter)."""


class RecordNotFound(CardiotoneError, LookupError):
    """A record or database name is unknown, or its files are missing."""


class BadRecord(CardiotoneError, ValueError):
    """A record's files exist but cannot be read (truncated or corrupt)."""


class ChecksumMismatch(BadRecord):
    """A file's sha256 differs from the registry's."""


class DownloadError(CardiotoneError, OSError):
    """A download from PhysioNet failed."""


class TooFewIntervals(BadInput):
    """Too few RR intervals remain for the requested operation."""


class OutputExists(CardiotoneError, FileExistsError):
    """An output folder or file exists and would be overwritten."""
