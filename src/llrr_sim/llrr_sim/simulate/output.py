"""The simulator's outputs: one row per sample, SI units, as CSV, NumPy ``.npz`` or Parquet.

The format follows the output file's suffix (:data:`FORMATS`); a name without a suffix
(``/dev/stdout``, a pipe) is CSV. Every format holds exactly the simulated floats: CSV in
the shortest text that reads back to the same float, ``.npz`` and ``.parquet`` as float64.
The binary formats also hold what was run (:class:`RunInfo`).
"""

from __future__ import annotations

import importlib.util
import json
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Final, TextIO

import numpy as np

from llrr_sim.model.params import JOINT_NAMES
from llrr_sim.model.simulator import Trajectory
from llrr_sim.parameters import InputError

# Per joint, in this order.
QUANTITIES: Final = ('position', 'velocity', 'current', 'effort')
QUANTITY_UNITS: Final = {'position': 'rad', 'velocity': 'rad/s', 'current': 'A',
                         'effort': 'N m'}
CSV_COLUMNS: Final = ('time', *(f'{joint}_{quantity}' for joint in JOINT_NAMES
                                for quantity in QUANTITIES))
UNITS: Final = {'time': 's', **{f'{joint}_{quantity}': QUANTITY_UNITS[quantity]
                                for joint in JOINT_NAMES for quantity in QUANTITIES}}
# Rows formatted per write: about 1 MB of text, so memory does not grow with the run.
CSV_BLOCK_ROWS: Final = 4096
PARQUET_HINT: Final = "pip install 'llrr_sim[trials]'"


@dataclass(frozen=True)
class RunInfo:
    """What was run, stored beside the samples in the binary formats.

    ``input`` says which voltages drove the run, ``params`` holds every plant parameter
    under its flat ROS name, ``command`` the command line.
    """

    integration_step: float
    rate: float
    duration: float
    input: str
    command: str
    params: dict[str, Any]

    def fields(self) -> dict[str, Any]:
        """Return the metadata by name: these fields and ``units`` (column -> unit)."""
        return {**asdict(self), 'units': UNITS}


def trajectory_columns(trajectory: Trajectory) -> dict[str, np.ndarray]:
    """Return the samples as 1-D arrays (views) by :data:`CSV_COLUMNS` name, in order."""
    columns = {'time': trajectory.time}
    for j, joint in enumerate(JOINT_NAMES):
        for quantity in QUANTITIES:
            columns[f'{joint}_{quantity}'] = getattr(trajectory, quantity)[:, j]
    return columns


def write_csv(trajectory: Trajectory, stream: TextIO) -> None:
    """Write ``trajectory`` as CSV with the :data:`CSV_COLUMNS` header."""
    write_csv_columns(trajectory_columns(trajectory), stream)


def write_csv_columns(columns: Mapping[str, np.ndarray], stream: TextIO) -> None:
    """Write equally long 1-D ``columns`` as CSV: a header of their names, one row per index.

    Numbers are written in the shortest form that reads back to the same float (``repr``),
    so a CSV holds exactly what was computed. ``repr`` is nearly all of the cost (about
    0.5 us a number); the rows are formatted a block at a time by one ``%`` of a line
    template repeated, the least Python work around it (docs/model.md, Performance), and
    written a block at a time, so memory does not grow with the text.
    """
    arrays = list(columns.values())
    stream.write(','.join(columns) + '\n')
    line = ','.join(['%r'] * len(arrays)) + '\n'
    for start in range(0, len(arrays[0]), CSV_BLOCK_ROWS):
        block = np.column_stack([array[start:start + CSV_BLOCK_ROWS] for array in arrays])
        stream.write(line * len(block) % tuple(block.ravel().tolist()))


def write_npz(trajectory: Trajectory, path: Path, info: RunInfo) -> None:
    """Write ``trajectory`` to ``path`` as an uncompressed ``.npz``.

    One float64 array per :data:`CSV_COLUMNS` name, then ``columns`` (their order), the
    scalars ``integration_step``, ``rate`` and ``duration``, and the texts ``input``,
    ``command``, ``params`` and ``units`` (JSON objects for the last two). ``np.load``
    reads it without ``allow_pickle``. Uncompressed: float noise barely compresses, and
    compressing would cost more than the run.
    """
    arrays: dict[str, Any] = {**trajectory_columns(trajectory), 'columns': np.array(CSV_COLUMNS)}
    for name, value in info.fields().items():
        arrays[name] = json.dumps(value) if isinstance(value, dict) else np.asarray(value)
    with open(path, 'wb') as stream:
        np.savez(stream, **arrays)


def write_parquet(trajectory: Trajectory, path: Path, info: RunInfo) -> None:
    """Write ``trajectory`` to ``path`` as Parquet (needs pyarrow, the ``trials`` extra).

    One float64 column per :data:`CSV_COLUMNS` name; the :class:`RunInfo` fields and
    ``units`` are JSON values in the schema metadata (``pyarrow.parquet.read_schema``).
    Without dictionary encoding: simulated floats barely repeat, and trying it cost four
    times the rest of the write.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    metadata = {name: json.dumps(value) for name, value in info.fields().items()}
    table = pa.table(trajectory_columns(trajectory)).replace_schema_metadata(metadata)
    pq.write_table(table, path, use_dictionary=False)


Writer = Callable[[Trajectory, Path, RunInfo], None]


def _write_csv_file(trajectory: Trajectory, path: Path, info: RunInfo) -> None:
    with open(path, 'w', encoding='utf-8', newline='') as stream:
        write_csv(trajectory, stream)


#: Output file suffix -> writer.
FORMATS: Final[dict[str, Writer]] = {'.csv': _write_csv_file, '.npz': write_npz,
                                     '.parquet': write_parquet}


def output_writer(path: Path) -> Writer:
    """Return the writer for ``path``'s suffix (none: CSV), before any work is done.

    :raises InputError: for an unknown suffix, or ``.parquet`` without pyarrow.
    """
    suffix = path.suffix.lower()
    if not suffix:
        return _write_csv_file
    if suffix not in FORMATS:
        raise InputError(f'{path}: unknown output format {path.suffix!r}; the suffix '
                         f'chooses it: {", ".join(FORMATS)}')
    if suffix == '.parquet' and importlib.util.find_spec('pyarrow') is None:
        raise InputError(f'{path}: .parquet needs pyarrow ({PARQUET_HINT}); or use .npz')
    return FORMATS[suffix]
