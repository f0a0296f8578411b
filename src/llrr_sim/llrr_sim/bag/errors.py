"""Exceptions of the bag package; each message says what is wrong and with which file."""

from __future__ import annotations


class BagError(RuntimeError):
    """A bag cannot be created, read or repaired."""


class BagFormatError(BagError, ValueError):
    """A bag file or its metadata is malformed, truncated or of an unsupported kind."""


class UnknownMessageTypeError(BagError, LookupError):
    """A message type is not installed (no definition, type support or type hash)."""
