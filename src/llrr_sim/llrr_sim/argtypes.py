"""The front matter every console script shares: its parser, value types, output checks.

One wording for each rule, and one way to fail. Exit statuses, the same in every console
script (docs/interface.md, "Exit statuses"): :data:`EXIT_USAGE` when the invocation is wrong
(arguments, options, a params file or input file that is missing or invalid, an unknown
parameter or a value breaking its rule), before anything runs; :data:`EXIT_FAILED` when a
right invocation fails while running (no node answers, a node refuses, an output cannot be
written); :data:`EXIT_INTERRUPTED` at Ctrl-C.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Final, NoReturn

from llrr_sim.parameters import InputError

EXIT_FAILED: Final = 1
EXIT_USAGE: Final = 2
EXIT_INTERRUPTED: Final = 130


class UsageError(ValueError):
    """The invocation is wrong (exit :data:`EXIT_USAGE`); the message says how, in one line."""


def one_line(message: str) -> str:
    """Return ``message`` on one line (YAML and rcl errors span several)."""
    return ' '.join(line.strip() for line in message.splitlines() if line.strip())


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors are one line and exit :data:`EXIT_USAGE`.

    ``<prog>: error: <message> (see <prog> --help)`` instead of the usage block argparse
    prints first; sub-command parsers made by ``add_subparsers`` are of the same class, so
    ``llrr pub`` says ``llrr pub: error: ...``.
    """

    def error(self, message: str) -> NoReturn:
        """Print the one-line error and exit with :data:`EXIT_USAGE`."""
        print(f'{self.prog}: error: {one_line(message)} (see {self.prog} --help)',
              file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def add_set_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--set NAME=VALUE`` (repeatable, into ``overrides``), read by the loader."""
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        dest='overrides',
                        help='override one parameter (repeatable; NAME:=VALUE works too)')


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
    return _whole(text, 1)


def count_or_none(text: str) -> int:
    """Return ``text`` as a whole number >= 0 (0: none), or refuse it in one line."""
    return _whole(text, 0)


def _whole(text: str, minimum: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a whole number') from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f'{text} must be at least {minimum}')
    return value
