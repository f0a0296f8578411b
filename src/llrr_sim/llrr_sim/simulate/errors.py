"""Exceptions of the offline simulator."""

from __future__ import annotations


class InputError(ValueError):
    """Something the user gave (an argument, a file, a value) is wrong; one-line message."""
