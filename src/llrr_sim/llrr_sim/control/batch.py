"""Many closed-loop exercises at once, each reduced to the metrics a study keeps.

:func:`run_batch` takes :class:`ExerciseCase` s (a plant, a control configuration, an
integration step, an optional disturbance) and returns one :class:`Outcome` per case: what
``llrr-exercise`` reports for that case run alone (:func:`outcome` of its
:func:`~llrr_sim.control.closed_loop.run_exercise`), or why it was refused. Each case is
started in Python as a single run is (:func:`~llrr_sim.control.closed_loop.
prepare_exercise`: the checks before the start, which may refuse it), then all run together
in one compiled kernel (:func:`llrr_sim.control.law.closed_loops`) that calls, per case, the
compiled loop of a single run without its log: a run's outcome is the single run's, bit for
bit, whatever the batch, its order or the thread count.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from llrr_sim.control import law
from llrr_sim.control.closed_loop import (
    FAULT_TAIL,
    Disturbance,
    ExerciseRun,
    ExerciseStart,
    prepare_exercise,
    repetitions,
    rms_error,
)
from llrr_sim.control.config import ControlConfig
from llrr_sim.control.safety import MotionRefused
from llrr_sim.faults.spec import Fault
from llrr_sim.model.params import PlantParams

FloatArray = NDArray[np.float64]
Triple = tuple[float, float, float]


@dataclass(frozen=True)
class ExerciseCase:
    """The inputs of one closed-loop exercise."""

    plant: PlantParams
    control: ControlConfig
    integration_step: float
    disturbance: Disturbance | None = None
    faults: tuple[Fault, ...] = ()


@dataclass(frozen=True)
class Outcome:
    """What one exercise did; per joint triples in hip, knee, ankle order.

    ``refused`` is the reason the exercise was refused before it started ('' if it ran);
    then nothing was simulated, the metrics are NaN and ``completed`` is false.
    ``event_kinds`` are the safety event kinds in the order they happened.
    ``final_position`` is the posture at the end of the run (rad).
    """

    rms_error: Triple
    max_error: Triple
    peak_current: Triple
    completed: bool
    refused: str
    event_kinds: tuple[str, ...]
    supply_energy: float
    repetitions: int
    duration: float
    final_position: Triple = (float('nan'),) * 3


def _triple(values: FloatArray) -> Triple:
    return (float(values[0]), float(values[1]), float(values[2]))


def _outcome(metrics: FloatArray, state: FloatArray, events: FloatArray, start: ExerciseStart,
             final_position: FloatArray) -> Outcome:
    duration = float(metrics[law.LAST_TIME])
    end = float(state[law.FAULT_TIME]) if state[law.MODE] == law.FAULT else duration
    count = int(state[law.N_EVENTS])
    return Outcome(
        rms_error=_triple(rms_error(metrics)),
        max_error=_triple(metrics[law.MAX_ABS_ERROR:law.MAX_ABS_ERROR + 3]),
        peak_current=_triple(metrics[law.PEAK_CURRENT:law.PEAK_CURRENT + 3]),
        completed=bool(state[law.COMPLETED]), refused='',
        event_kinds=tuple(law.KIND_NAMES[int(kind)] for kind in events[:count, law.EVENT_KIND]),
        supply_energy=float(metrics[law.SUPPLY_ENERGY]),
        repetitions=repetitions(start.motion, end), duration=duration,
        final_position=_triple(final_position))


def outcome(run: ExerciseRun) -> Outcome:
    """Return the metrics of ``run`` (the same numbers as ``llrr-exercise --report``)."""
    return Outcome(rms_error=_triple(run.rms_error), max_error=_triple(run.max_error),
                   peak_current=_triple(run.peak_current), completed=run.completed,
                   refused='', event_kinds=tuple(event.kind for event in run.events),
                   supply_energy=run.supply_energy, repetitions=run.repetitions,
                   duration=float(run.time[-1]), final_position=_triple(run.position[-1]))


def refused(reason: str) -> Outcome:
    """Return the outcome of an exercise refused before it started, for ``reason``."""
    nan = (float('nan'),) * 3
    return Outcome(rms_error=nan, max_error=nan, peak_current=nan, completed=False,
                   refused=reason, event_kinds=(), supply_energy=float('nan'), repetitions=0,
                   duration=0.0)


def _offsets(lengths: Sequence[int]) -> NDArray[np.int64]:
    return np.concatenate(([0], np.cumsum(lengths, dtype=np.int64))).astype(np.int64)


@contextmanager
def _numba_threads(threads: int) -> Iterator[None]:
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        yield
    finally:
        numba.set_num_threads(before)


def _run_started(starts: Sequence[ExerciseStart], threads: int) -> list[Outcome]:
    controllers = [s.controller for s in starts]
    x = np.array([s.x for s in starts])
    modes = np.array([s.modes for s in starts], dtype=np.int64)
    state = np.array([c.state for c in controllers])
    events = np.array([c.events_table for c in controllers])
    metrics = np.zeros((len(starts), law.N_METRICS))
    args = (x, modes, np.array([s.integration_step for s in starts]),
            np.array([s.steps for s in starts], dtype=np.int64),
            np.array([s.n_periods for s in starts], dtype=np.int64),
            np.array([s.joints for s in starts]), np.array([s.plant for s in starts]),
            _offsets([len(s.disturbance_time) for s in starts]),
            np.concatenate([s.disturbance_time for s in starts]),
            np.concatenate([s.disturbance_torque for s in starts]),
            _offsets([len(s.faults) for s in starts]), np.concatenate([s.faults for s in starts]),
            state, events,
            _offsets([len(c.segments) for c in controllers]),
            np.concatenate([c.segments for c in controllers]),
            np.array([c.gains for c in controllers]), np.array([c.settings for c in controllers]),
            np.array([c.soft for c in controllers]), np.array([c.joints for c in controllers]),
            np.array([c.plant_table for c in controllers]), FAULT_TAIL, metrics)
    if threads == 1:
        law.closed_loops_serial(*args)
    else:
        every = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]  # set from env
        with _numba_threads(min(threads, every) if threads else every):
            law.closed_loops(*args)
    return [_outcome(metrics[b], state[b], events[b], start, x[b, 0:3])
            for b, start in enumerate(starts)]


def run_batch(cases: Sequence[ExerciseCase], *, threads: int = 1) -> list[Outcome]:
    """Run every case from its plant's initial state; return their outcomes in order.

    :param threads: numba threads to spread the runs over; 0 for all of them. The default,
        1, runs in the calling thread only, which is safe from any thread (a worker's);
        the outcomes are the same either way.
    :raises ParameterError: if a case's control period is not a whole number of its steps.
    """
    if threads < 0:
        raise ValueError(f'threads must be >= 0, got {threads}')
    results: list[Outcome | None] = []
    starts: list[ExerciseStart] = []
    for case in cases:
        try:
            starts.append(prepare_exercise(case.plant, case.control, case.integration_step,
                                           case.disturbance, faults=case.faults))
        except MotionRefused as refusal:
            results.append(refused(str(refusal)))
            continue
        results.append(None)
    ran = iter(_run_started(starts, threads) if starts else [])
    return [result if result is not None else next(ran) for result in results]
