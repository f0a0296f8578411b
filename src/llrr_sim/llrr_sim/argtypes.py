"""The front matter every console script shares: its parser, value types, output checks.

One wording for each rule, and one way to fail: :class:`Parser` raises :class:`UsageError`
instead of printing usage and exiting, so a ``main()`` reports one line and picks the exit
status.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import NoReturn

from llrr_sim.parameters import InputError


class UsageError(Exception):
    """Raised instead of argparse's print-usage-and-exit, so main() reports one line."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are :class:`UsageError`, not an exit."""

    def error(self, message: str) -> NoReturn:
        """Raise ``message`` as a :class:`UsageError`."""
        raise UsageError(message)


def check_writable(path: Path) -> None:
    """Refuse an output ``path`` that cannot be written, before a long run and not after.

    :raises InputError: if ``path`` is a directory, its folder is missing or not writable.
    """
    if path.is_dir():
        raise InputError(f'{path}: is a directory, not a file')
    folder = path.parent
    if not folder.is_dir():
        raise InputError(f'{path}: folder {folder} does not exist')
    if not os.access(folder, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise InputError(f'{path}: not writable')


def positive(text: str) -> float:
    """Return ``text`` as a positive finite number, or refuse it in one line."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not 0.0 < value < float('inf'):
        raise argparse.ArgumentTypeError(f'{text} must be a positive finite number')
    return value


def count(text: str) -> int:
    """Return ``text`` as a whole number >= 1, or refuse it in one line."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a whole number') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'{text} must be at least 1')
    return value
