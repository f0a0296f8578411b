"""Run a study on a Dask cluster, one task per chunk of runs, into its results folder.

The client sends each chunk's inputs to a worker (:func:`run_chunk`: the settings of each
run, then one :func:`~llrr_sim.control.batch.run_batch`) and writes the rows of every
finished chunk itself, once. Chunks that already have their file are skipped, so a stopped
study resumes; a worker that dies has its task run again elsewhere by Dask, and the task's
rows still reach the client once. At most a few chunks per worker thread are in flight, so
the scheduler holds little and a stop loses little.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
import os
import signal
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TextIO

import numpy as np
import pyarrow as pa
from distributed import Client, Future, LocalCluster, as_completed
from numpy.typing import NDArray

from llrr_sim.control.batch import ExerciseCase, Outcome, refused, run_batch
from llrr_sim.loader import LOAD_ERRORS
from llrr_sim.trials.sampling import run_seeds
from llrr_sim.trials.spec import Study
from llrr_sim.trials.store import ResultStore, Stored, chunk_table

#: The loggers that report what a Ctrl-C cut short while the cluster stops.
_NOISY_LOGGERS = ('distributed', 'tornado', 'asyncio')
# Tasks in flight per worker thread: one running, one queued so no worker waits for the next.
_IN_FLIGHT_PER_THREAD = 2


class Design(Stored, Protocol):
    """What the engine needs of a study (or of a fault campaign, :mod:`.campaign`).

    What its results folder needs (:class:`~.store.Stored`), and the design's rows.
    """

    @property
    def seed(self) -> int: ...  # noqa: D102

    def unit_design(self) -> NDArray[np.float64]: ...  # noqa: D102

    def inputs(self, unit: NDArray[np.float64]) -> dict[str, NDArray[Any]]: ...  # noqa: D102


@dataclass(frozen=True)
class Job:
    """What each chunk of a design runs, how its rows become a table, where they go.

    :data:`STUDY_JOB` runs a study's exercises (:func:`run_chunk`); a fault campaign brings
    its own (:data:`llrr_sim.trials.campaign.CAMPAIGN_JOB`), on the same engine and store.
    """

    run: Callable[[Any, Mapping[str, NDArray[Any]]], Sequence[Any]]
    table: Callable[[Any, NDArray[np.int64], NDArray[np.int64], Mapping[str, NDArray[Any]],
                     Sequence[Any]], pa.Table]
    store: Callable[[Path, Any], ResultStore]


@dataclass(frozen=True)
class Summary:
    """What one :func:`run_study` call did."""

    runs: int
    chunks: int
    skipped: int
    ran: int
    wall_time: float


def run_chunk(study: Study, inputs: Mapping[str, NDArray[Any]]) -> list[Outcome]:
    """Run one chunk: the runs whose varied values are ``inputs`` (columns by flat name).

    A run whose values the parameters refuse (a combination the study's checks could not
    foresee) is refused with the reason, the others run.
    """
    count = len(next(iter(inputs.values())))
    cases: list[ExerciseCase] = []
    invalid: dict[int, Outcome] = {}
    for index in range(count):
        try:
            settings = study.settings({name: column[index] for name, column in inputs.items()})
        except LOAD_ERRORS as error:
            invalid[index] = refused(f'invalid parameters: {error}')
            continue
        cases.append(ExerciseCase(settings.plant.params, settings.control,
                                  settings.plant.integration_step, faults=study.faults))
    ran = iter(run_batch(cases))
    return [invalid[index] if index in invalid else next(ran) for index in range(count)]


#: A study's job: its exercises, its rows, its results folder.
STUDY_JOB = Job(run=run_chunk, table=chunk_table, store=ResultStore)


def local_cluster(workers: int | None = None) -> LocalCluster:
    """Return a cluster of ``workers`` processes (default: one per core) on 127.0.0.1.

    One thread per worker (and :func:`run_batch` runs its kernel in that thread), so the
    cores are shared by processes only; each loads the kernels from numba's cache beside the
    sources. The scheduler's HTTP server (health, dashboard if bokeh is installed) takes a
    free port on 127.0.0.1, so studies side by side do not collide on 8787; the workers'
    HTTP servers bind their host, 127.0.0.1 (``test_trials_engine.py`` lists the sockets).
    The workers log nothing below CRITICAL: a failed chunk reaches us through its future
    (and a lost worker as KilledWorker), while a worker whose scheduler closed first while a
    Ctrl-C stopped the cluster printed a 30-line heartbeat traceback below our one line.
    """
    with sigint_ignored_by_children():
        return LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                            processes=True, host='127.0.0.1', dashboard_address='127.0.0.1:0',
                            silence_logs=logging.CRITICAL)


@contextlib.contextmanager
def interrupted_once() -> Iterator[None]:
    """Take one Ctrl-C (KeyboardInterrupt); from then on the process is stopping.

    The cluster closes in order while the KeyboardInterrupt unwinds the block. A second
    Ctrl-C then broke the close into pages of tracebacks, and one while the interpreter
    exited killed it (status -2 instead of 130): after the first, SIGINT stays ignored, and
    Dask's and Tornado's loggers, which complain about the calls the interrupt cut short,
    are silenced. Without an interrupt the previous handler is back after the block.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(_number: int, _frame: object) -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        for name in _NOISY_LOGGERS:
            logging.getLogger(name).setLevel(logging.CRITICAL + 1)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, interrupt)
    yield
    if signal.getsignal(signal.SIGINT) is interrupt:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def sigint_ignored_by_children() -> Iterator[None]:
    """Ignore SIGINT while the cluster's processes start, so that they ignore it for good.

    A terminal's Ctrl-C goes to every process of its group: the workers printed a
    KeyboardInterrupt traceback each (127 lines around our own line). An ignored SIGINT
    stays ignored across exec, Python leaves it so, and the nannies pass it on to the
    workers they start later: only this process sees a Ctrl-C, and it stops the cluster
    in order. The price: a Ctrl-C while the workers start (seconds) is not seen; the next
    one is. (A blocked SIGINT is not inherited: multiprocessing's spawn clears the mask.)
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def connect(scheduler: str | None, workers: int | None) -> Iterator[Client]:
    """Yield a client of the cluster at ``scheduler``, or of a new local cluster."""
    with contextlib.ExitStack() as stack:
        if scheduler:
            client = stack.enter_context(Client(scheduler))
        else:
            cluster = stack.enter_context(local_cluster(workers))
            client = stack.enter_context(Client(cluster))
        yield client


def run_study(study: Design, folder: str | Path, *, scheduler: str | None = None,
              workers: int | None = None, progress: TextIO | None = None,
              job: Job = STUDY_JOB) -> Summary:
    """Run every chunk of ``study`` that ``folder`` does not hold yet; return a summary.

    :param scheduler: ``tcp://HOST:PORT`` of an existing cluster (default: a local one of
        ``workers`` processes).
    :param progress: where to show a progress line (if it is a terminal).
    :param job: what a chunk runs (default: a study's exercises; a campaign's faults).
    :raises llrr_sim.trials.store.StoreError: if ``folder`` holds another study, or another
        process is writing it.
    """
    started = time.monotonic()
    store = job.store(Path(folder), study)
    with interrupted_once(), store.writing():
        finished = store.finished()
        todo = [chunk for chunk in range(study.chunks) if chunk not in finished]
        if todo:
            inputs = study.inputs(study.unit_design())
            done_before = study.total_runs - sum(len(_runs(study, c)) for c in todo)
            with connect(scheduler, workers) as client:
                line = _Progress(progress, study.total_runs, done_before)
                _run_chunks(client, study, store, inputs, todo, line, job)
                line.finish()
    return Summary(runs=study.total_runs, chunks=study.chunks, skipped=len(finished),
                   ran=len(todo), wall_time=time.monotonic() - started)


def _runs(study: Design, chunk: int) -> NDArray[np.int64]:
    start = chunk * study.chunk_size
    return np.arange(start, min(start + study.chunk_size, study.total_runs), dtype=np.int64)


def _run_chunks(client: Client, study: Design, store: ResultStore,
                inputs: Mapping[str, NDArray[Any]], todo: list[int], line: _Progress,
                job: Job) -> None:
    queue = iter(todo)
    chunk_of: dict[Future[Sequence[Any]], int] = {}
    pending = as_completed()
    tag = uuid.uuid4().hex[:8]

    def fill() -> None:
        """Submit chunks until every worker thread (the cluster may grow) has its share."""
        capacity = _IN_FLIGHT_PER_THREAD * max(1, sum(client.nthreads().values()))
        for chunk in itertools.islice(queue, max(0, capacity - len(chunk_of))):
            runs = _runs(study, chunk)
            future: Future[Sequence[Any]] = client.submit(
                job.run, study, {name: column[runs] for name, column in inputs.items()},
                key=f'llrr-trial-{tag}-{chunk}')
            chunk_of[future] = chunk
            pending.add(future)

    fill()
    for future in pending:
        chunk = chunk_of.pop(future)
        outcomes = future.result()
        runs = _runs(study, chunk)
        store.write(chunk, job.table(study, runs, run_seeds(study.seed, runs),
                                       {name: column[runs] for name, column in inputs.items()},
                                       outcomes))
        line.advance(len(runs))
        fill()


class _Progress:
    """Runs done of the total, rate and time left, as one line rewritten on a terminal."""

    def __init__(self, stream: TextIO | None, total: int, done: int) -> None:
        self._stream = stream if stream is not None and stream.isatty() else None
        self._total = total
        self._done = done
        self._session = 0
        self._started = time.monotonic()

    def advance(self, runs: int) -> None:
        self._done += runs
        self._session += runs
        if self._stream is None:
            return
        elapsed = time.monotonic() - self._started
        rate = self._session / elapsed if elapsed > 0 else math.inf
        left = (self._total - self._done) / rate if rate > 0 else math.inf
        self._stream.write(f'\rllrr trial: {self._done}/{self._total} runs '
                           f'({100 * self._done / self._total:.0f}%), {rate:.2f} runs/s, '
                           f'ETA {_duration(left)}   ')
        self._stream.flush()

    def finish(self) -> None:
        if self._stream is not None and self._session:
            self._stream.write('\n')
            self._stream.flush()


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return '?'
    minutes, secs = divmod(int(seconds + 0.5), 60)
    hours, minutes = divmod(minutes, 60)
    return f'{hours}:{minutes:02d}:{secs:02d}' if hours else f'{minutes}:{secs:02d}'
