"""Motor voltage inputs: constant steps (``hip=10 knee=0``) and CSV voltage profiles.

A profile file has the header ``time,hip,knee,ankle`` (seconds, volts) and one row per
change. Times start at 0 and increase strictly. Between rows the voltage is held (zero-order
hold): a row applies from its time until the next row's time, and the last row applies to
the end of the run, so a profile shorter than the run holds its last voltages. Rows past the
end of the run are never reached.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Final, TextIO

import numpy as np
import numpy.typing as npt

from llrr_sim.model.params import JOINT_NAMES
from llrr_sim.parameters import InputError

PROFILE_COLUMNS: Final = ('time', *JOINT_NAMES)

# A row applies from the first integration step starting at its time; step start times are
# step * integration_step in floating point, so a row at 0.1 s must not miss the step that
# starts at 0.09999999999999999 s. One nanosecond is far below any usable step.
TIME_TOLERANCE: Final = 1e-9


class VoltageProfile:
    """Per-joint voltages held piecewise constant between the rows of a table."""

    def __init__(self, times: npt.ArrayLike, volts: npt.ArrayLike) -> None:
        """Take rows ``times`` (N,) in seconds and ``volts`` (N, 3) in hip, knee, ankle order.

        :raises InputError: if the table is empty, not finite, or its times do not start
            at 0 and increase strictly.
        """
        self._times = np.array(times, dtype=float)
        self._volts = np.array(volts, dtype=float).reshape(-1, len(JOINT_NAMES))
        if self._times.ndim != 1 or len(self._times) != len(self._volts):
            raise InputError('voltage profile: one time per row of voltages expected')
        if len(self._times) == 0:
            raise InputError('voltage profile: no rows')
        if not (np.all(np.isfinite(self._times)) and np.all(np.isfinite(self._volts))):
            raise InputError('voltage profile: every time and voltage must be finite')
        if self._times[0] != 0.0 or np.any(np.diff(self._times) <= 0.0):
            raise InputError('voltage profile: times must start at 0 and increase strictly')
        self._times.setflags(write=False)
        self._volts.setflags(write=False)

    @classmethod
    def constant(cls, volts: npt.ArrayLike) -> VoltageProfile:
        """Return the profile holding ``volts`` (3,) from time 0 on."""
        return cls([0.0], np.reshape(volts, (1, len(JOINT_NAMES))))

    @property
    def times(self) -> np.ndarray:
        """Row start times, s (read-only)."""
        return self._times

    @property
    def volts(self) -> np.ndarray:
        """Row voltages, V, shape (N, 3) (read-only)."""
        return self._volts

    def __call__(self, time: float) -> np.ndarray:
        """Return the voltages (3,) applying at ``time`` >= 0."""
        volts: np.ndarray = self.at(np.array([time]))[0]
        return volts

    def at(self, times: npt.ArrayLike) -> np.ndarray:
        """Return the voltages (N, 3) applying at each of ``times`` (N,), all >= 0."""
        rows = np.searchsorted(self._times, np.asarray(times) + TIME_TOLERANCE,
                               side='right') - 1
        volts: np.ndarray = self._volts[np.maximum(rows, 0)]
        return volts


def parse_voltage_steps(items: Iterable[str]) -> VoltageProfile:
    """Parse ``['hip=10', 'knee=0']`` into a constant profile; joints not named get 0 V.

    :raises InputError: for an unknown joint, a joint given twice, or a bad number.
    """
    volts = dict.fromkeys(JOINT_NAMES, 0.0)
    seen: set[str] = set()
    for item in items:
        joint, sep, raw = item.partition('=')
        joint = joint.strip()
        if not sep:
            raise InputError(f'--voltage expects JOINT=VOLTS, got {item!r}')
        if joint not in volts:
            raise InputError(
                f'--voltage {item!r}: unknown joint {joint!r} (joints: {", ".join(JOINT_NAMES)})')
        if joint in seen:
            raise InputError(f'--voltage: joint {joint!r} given twice')
        seen.add(joint)
        volts[joint] = _finite_number(raw, f'--voltage {joint}')
    return VoltageProfile.constant([volts[joint] for joint in JOINT_NAMES])


def read_profile(path: str | Path, kind: str = 'voltage profile') -> VoltageProfile:
    """Read a voltage profile CSV (header ``time,hip,knee,ankle``, columns in any order).

    ``kind`` names the file in messages (the same format serves other per-joint inputs).

    :raises InputError: naming the file and line, for a missing file, a wrong header, a
        row of the wrong length, a non-numeric or non-finite cell, or times that do not
        start at 0 and increase strictly.
    """
    path = Path(path)
    try:
        # utf-8-sig: spreadsheets often start a CSV with a byte-order mark.
        with path.open(newline='', encoding='utf-8-sig') as stream:
            return _parse_rows(path, _numbered_rows(stream))
    except OSError as error:
        raise InputError(f'cannot read {kind} {path}: {error.strerror}') from None
    except (UnicodeDecodeError, csv.Error) as error:
        raise InputError(f'{kind} {path} is not a CSV text file: {error}') from None


def _numbered_rows(stream: TextIO) -> Iterator[tuple[int, list[str]]]:
    # Blank lines are skipped; line_num counts the file's lines, quoted newlines included.
    reader = csv.reader(stream)
    for row in reader:
        if any(cell.strip() for cell in row):
            yield reader.line_num, row


def _parse_rows(path: Path, lines: Iterator[tuple[int, list[str]]]) -> VoltageProfile:
    header_line = next(lines, None)
    if header_line is None:
        raise InputError(f'{path}: empty file, expected the header {",".join(PROFILE_COLUMNS)}')
    order = _column_order(path, header_line[0], header_line[1])
    times: list[float] = []
    volts: list[list[float]] = []
    for line, row in lines:
        where = f'{path} line {line}'
        if len(row) != len(PROFILE_COLUMNS):
            raise InputError(f'{where}: expected {len(PROFILE_COLUMNS)} cells, got {len(row)}')
        cells = [_finite_number(row[index], f'{where} column {name!r}')
                 for name, index in order.items()]
        if not times and cells[0] != 0.0:
            raise InputError(f'{where}: the first time must be 0, got {cells[0]!r}')
        if times and cells[0] <= times[-1]:
            raise InputError(f'{where}: time {cells[0]!r} does not increase '
                             f'(previous row: {times[-1]!r}); times must increase strictly')
        times.append(cells[0])
        volts.append(cells[1:])
    if not times:
        raise InputError(f'{path}: no data rows after the header')
    return VoltageProfile(times, volts)


def _column_order(path: Path, line: int, header: list[str]) -> dict[str, int]:
    names = [cell.strip() for cell in header]
    missing = [name for name in PROFILE_COLUMNS if name not in names]
    extra = [name for name in names if name not in PROFILE_COLUMNS]
    repeated = sorted({name for name in names if names.count(name) > 1})
    if missing or extra or repeated:
        problems = [f'{label}: {", ".join(found)}' for label, found in
                    (('missing', missing), ('unexpected', extra), ('repeated', repeated))
                    if found]
        raise InputError(f'{path} line {line}: header must be {",".join(PROFILE_COLUMNS)} '
                         f'({"; ".join(problems)})')
    return {name: names.index(name) for name in PROFILE_COLUMNS}


def _finite_number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputError(f'{where}: {text.strip()!r} is not a number') from None
    if not math.isfinite(value):
        raise InputError(f'{where}: {text.strip()!r} is not finite')
    return value
