"""A study's results folder: the study, a manifest, one Parquet file per finished chunk.

Layout: ``study.yaml`` (the study, its params files as absolute paths), ``manifest.json``
(its fingerprint and size), ``chunks/chunk-NNNNNN.parquet``. A chunk file appears whole or
not at all (written under a temporary name, then renamed), so a study that stopped resumes
by running the chunks that have no file. One row per run, columns in :func:`schema` order:
``run``, ``seed``, the varied inputs by flat name, per joint ``rms_error``, ``max_error``,
``peak_current``, then ``completed``, ``refused``, ``safety_events``, ``supply_energy``,
``repetitions``, ``duration``.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shlex
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Protocol

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import yaml
from numpy.typing import NDArray

from llrr_msgs_py.names import JOINT_NAMES
from llrr_sim.control.batch import Outcome
from llrr_sim.trials.report_section import JOINT_METRICS, METRIC_COLUMNS
from llrr_sim.trials.sampling import Choice
from llrr_sim.trials.spec import Study, load_study, to_yaml

if TYPE_CHECKING:
    import pandas

STUDY_FILE: Final = 'study.yaml'
MANIFEST_FILE: Final = 'manifest.json'
LOCK_FILE: Final = '.lock'
CHUNKS: Final = 'chunks'


class StoreError(ValueError):
    """A results folder cannot be used for this study (one line)."""


class Stored(Protocol):
    """What a results folder needs of its study (a :class:`Study` or a fault campaign).

    The engine's :class:`~.engine.Design` is one too, with its rows besides.
    """

    @property
    def source(self) -> Path: ...  # noqa: D102

    @property
    def total_runs(self) -> int: ...  # noqa: D102

    @property
    def chunk_size(self) -> int: ...  # noqa: D102

    @property
    def chunks(self) -> int: ...  # noqa: D102

    def fingerprint(self) -> str: ...  # noqa: D102


def schema(study: Study) -> pa.Schema:
    """Return the Parquet schema of the study's rows."""
    inputs = [(v.name, pa.string() if isinstance(v, Choice) and v.is_text else pa.float64())
              for v in study.variables]
    return pa.schema([('run', pa.int64()), ('seed', pa.int64()), *inputs,
                      *[(name, pa.float64()) for name in METRIC_COLUMNS],
                      ('completed', pa.bool_()), ('refused', pa.string()),
                      ('safety_events', pa.string()), ('supply_energy', pa.float64()),
                      ('repetitions', pa.int64()), ('duration', pa.float64())])


def chunk_table(study: Study, runs: NDArray[np.int64], seeds: NDArray[np.int64],
                inputs: Mapping[str, NDArray[Any]], outcomes: Sequence[Outcome]) -> pa.Table:
    """Return the rows of one chunk: its runs, their seeds, inputs and outcomes."""
    columns: dict[str, Any] = {'run': runs, 'seed': seeds,
                               **{name: list(inputs[name]) for name in study.names}}
    for index, joint in enumerate(JOINT_NAMES):
        for metric in JOINT_METRICS:
            columns[f'{joint}.{metric}'] = [getattr(o, metric)[index] for o in outcomes]
    columns.update(completed=[o.completed for o in outcomes],
                   refused=[o.refused for o in outcomes],
                   safety_events=[','.join(o.event_kinds) for o in outcomes],
                   supply_energy=[o.supply_energy for o in outcomes],
                   repetitions=[o.repetitions for o in outcomes],
                   duration=[o.duration for o in outcomes])
    return pa.table(columns, schema=schema(study))


class ResultStore:
    """The results folder of one study; :meth:`writing` keeps it to one writer at a time."""

    def __init__(self, folder: str | Path, study: Stored, *,
                 columns: pa.Schema | None = None,
                 description: Mapping[str, Any] | None = None) -> None:
        """Open ``folder`` for ``study``, creating it, or check it holds the same study.

        A fault campaign (:mod:`llrr_sim.trials.campaign`) is stored so too, with its own
        ``columns`` and ``description`` (what :data:`STUDY_FILE` holds) instead of a study's.

        :raises StoreError: if the folder holds another study or something else.
        :raises OSError: if it cannot be created or written.
        """
        self.folder = Path(folder)
        self.study = study
        if columns is None or description is None:  # a study's own
            if not isinstance(study, Study):
                raise TypeError('a results folder of a campaign needs its columns and '
                                'description')
            columns, description = schema(study), to_yaml(study)
        manifest = {'fingerprint': study.fingerprint(), 'runs': study.total_runs,
                    'chunk_size': study.chunk_size, 'chunks': study.chunks,
                    'columns': columns.names}
        path = self.folder / MANIFEST_FILE
        if path.exists():
            found = json.loads(path.read_text(encoding='utf-8'))
            if found.get('fingerprint') != manifest['fingerprint']:
                raise StoreError(f'{self.folder} holds the results of another study '
                                 f'({study.source.name} or its params files differ); give '
                                 'another -o folder')
        elif self.folder.exists() and any(not _is_killed_manifest(item)
                                          for item in self.folder.iterdir()):
            raise StoreError(f'{self.folder} is not empty and holds no study; give a new or '
                             'empty -o folder')
        # The manifest before anything else of ours: a Ctrl-C at any point leaves the folder
        # empty (but for a temporary file a kill left) or holding the manifest, and resumable.
        self.folder.mkdir(parents=True, exist_ok=True)
        if not path.exists():
            _write_atomic(path, (json.dumps(manifest, indent=2) + '\n').encode())
        (self.folder / CHUNKS).mkdir(exist_ok=True)
        _write_atomic(self.folder / STUDY_FILE,
                      yaml.safe_dump(dict(description), sort_keys=False).encode())

    @contextlib.contextmanager
    def writing(self) -> Iterator[None]:
        """Hold the folder for this process, after clearing what a killed writer left.

        :raises StoreError: if another process holds it.
        """
        with open(self.folder / LOCK_FILE, 'a') as lock:
            try:  # the kernel drops the lock when its holder dies, even killed
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise StoreError(f'{self.folder}: another llrr trial is writing this folder; '
                                 'wait for it or stop it') from None
            for stale in (self.folder / CHUNKS).glob('.*.tmp'):  # a writer killed mid-file
                stale.unlink()
            yield

    def chunk_path(self, chunk: int) -> Path:
        """Return the file of chunk number ``chunk``."""
        return chunk_path(self.folder, chunk)

    def finished(self) -> set[int]:
        """Return the chunks that have their file."""
        return finished_chunks(self.folder, self.study)

    def write(self, chunk: int, table: pa.Table) -> None:
        """Write chunk ``chunk`` whole (temporary file, then an atomic rename)."""
        target = self.chunk_path(chunk)
        temporary = target.with_name(f'.{target.name}.{os.getpid()}.tmp')
        pq.write_table(table, temporary)
        os.replace(temporary, target)


def chunk_path(folder: str | Path, chunk: int) -> Path:
    """Return the file of chunk number ``chunk`` in the results ``folder``."""
    return Path(folder) / CHUNKS / f'chunk-{chunk:06d}.parquet'


def finished_chunks(folder: str | Path, study: Stored) -> set[int]:
    """Return the chunks of ``study`` that have their file in ``folder``."""
    return {c for c in range(study.chunks) if chunk_path(folder, c).exists()}


def _write_atomic(target: Path, data: bytes) -> None:
    """Write ``target`` whole or not at all, and leave no temporary file unless killed."""
    temporary = target.with_name(f'.{target.name}.{os.getpid()}.tmp')
    try:
        temporary.write_bytes(data)
        os.replace(temporary, target)
    except BaseException:  # KeyboardInterrupt too
        temporary.unlink(missing_ok=True)
        raise


def _is_killed_manifest(path: Path) -> bool:
    """Whether ``path`` is the temporary manifest of a writer killed before its rename."""
    return path.name.startswith(f'.{MANIFEST_FILE}.') and path.name.endswith('.tmp')


def read_study(folder: str | Path) -> Study:
    """Return the study whose results ``folder`` holds."""
    return load_study(Path(folder) / STUDY_FILE)


def read_results(folder: str | Path) -> pandas.DataFrame:
    """Return every finished row of the results ``folder``, sorted by run.

    :raises StoreError: if the folder holds no study.
    """
    folder = Path(folder)
    if not (folder / MANIFEST_FILE).exists():
        raise StoreError(f'{folder}: not a study results folder (no {MANIFEST_FILE})')
    files = sorted((folder / CHUNKS).glob('chunk-*.parquet'))
    if not files:
        return schema(read_study(folder)).empty_table().to_pandas()
    table = pa.concat_tables([pq.read_table(path) for path in files])
    return table.to_pandas().sort_values('run', ignore_index=True)


def replay_command(study: Study, row: Mapping[str, Any]) -> str:
    """Return the ``llrr-exercise`` command that runs the study's run ``row`` alone."""
    words = ['llrr-exercise']
    if study.fixed:
        words += ['--params', *[str(path) for path in study.fixed]]
    for name, value in study.assignments({name: row[name] for name in study.names}):
        words += ['--set', f'{name}={_yaml_text(value)}']
    for fault in study.faults:
        words += ['--fault', json.dumps(fault.describe())]
    return shlex.join(words)


def _yaml_text(value: Any) -> str:
    """Return ``value`` as YAML that reads back to it (``1.75``, ``female``, ``[0, 0, 0]``)."""
    if isinstance(value, str) and yaml.safe_load(value) == value:
        return value
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return json.dumps(value)
