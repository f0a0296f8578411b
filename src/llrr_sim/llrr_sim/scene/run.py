"""A recorded run as the pictures need it, from a bag, a CSV or an exercise in memory.

:class:`Run` holds the joint angles over time and whatever else the run recorded: the
controller's reference (the ghost leg), the external torque (the disturbance arrows),
voltages, currents, the safety events and the faults injected. ``llrr animate`` and
``llrr view`` (bag and CSV sources) both read runs through :func:`read_run`.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import NDArray

from llrr_sim.control.closed_loop import Disturbance, ExerciseRun
from llrr_sim.control.safety import SafetyEvent
from llrr_sim.faults.spec import Fault
from llrr_sim.model.params import JOINT_NAMES
from llrr_sim.parameters import InputError
from llrr_sim.scene.leg import Leg, Posture, SafetyState

FloatArray = NDArray[np.float64]

#: Suffixes read as CSV (``llrr-simulate`` or ``llrr-exercise`` output); anything else is a bag.
CSV_SUFFIX: Final = '.csv'


class RunError(InputError):
    """A run cannot be read: the message names the file and what is wrong."""


@dataclass(frozen=True)
class Run:
    """Joint angles ``position`` (N, 3) at ``time`` (N,), s; the rest (N, 3) when recorded.

    ``torque`` is the external joint torque (N m); ``events`` the safety events in time
    order; ``faults`` the faults injected (their windows are what went wrong). Between
    samples the last one holds.
    """

    leg: Leg
    time: FloatArray
    position: FloatArray
    reference: FloatArray | None = None
    torque: FloatArray | None = None
    voltage: FloatArray | None = None
    current: FloatArray | None = None
    events: tuple[SafetyEvent, ...] = ()
    title: str = ''
    faults: tuple[Fault, ...] = ()

    def __post_init__(self) -> None:
        if len(self.time) == 0:
            raise RunError(f'{self.title or "run"}: no samples')
        for name in ('position', 'reference', 'torque', 'voltage', 'current'):
            values = getattr(self, name)
            if values is not None and values.shape != (len(self.time), 3):
                raise RunError(f'{self.title or "run"}: {name} needs shape ({len(self.time)}, '
                               f'3), got {values.shape}')

    @property
    def start(self) -> float:
        """Time of the first sample, s."""
        return float(self.time[0])

    @property
    def duration(self) -> float:
        """Time from the first to the last sample, s."""
        return float(self.time[-1] - self.time[0])

    def index(self, t: float) -> int:
        """Return the sample that holds at time ``t`` (the last one at or before it)."""
        return max(int(np.searchsorted(self.time, t, side='right')) - 1, 0)

    @property
    def monitored(self) -> bool:
        """Whether a safety monitor watched the run (a controller: a reference or events)."""
        return self.reference is not None or bool(self.events)

    def safety(self, t: float) -> SafetyState | None:
        """Return the safety state at ``t`` (the last event at or before it), if monitored."""
        if not self.monitored:
            return None
        past = [event for event in self.events if event.time <= t]
        return SafetyState(past[-1].kind, past[-1].joint) if past else SafetyState()

    def posture(self, t: float) -> Posture:
        """Return what to draw at time ``t``."""
        k = self.index(t)
        return Posture(self.position[k],
                       None if self.reference is None else self.reference[k],
                       None if self.torque is None else self.torque[k],
                       self.safety(t))


def held(disturbance: Disturbance | None, time: FloatArray) -> FloatArray | None:
    """Return the disturbance's torque (N, 3) at ``time`` (zero-order hold, 0 before)."""
    if disturbance is None:
        return None
    rows = np.searchsorted(disturbance.time, time, side='right') - 1
    torque = np.where((rows >= 0)[:, None], disturbance.torque[np.maximum(rows, 0)], 0.0)
    return np.asarray(torque, dtype=np.float64)


def from_exercise(run: ExerciseRun, leg: Leg, disturbance: Disturbance | None = None,
                  title: str = '', faults: Sequence[Fault] = ()) -> Run:
    """Return an ``llrr-exercise`` run held in memory, with the ``faults`` injected into it."""
    return Run(leg, run.time, run.position, run.reference, held(disturbance, run.time),
               run.voltage, run.current, tuple(run.events), title, tuple(faults))


def read_run(path: str | Path, leg: Leg, disturbance: Disturbance | None = None,
             events: Sequence[SafetyEvent] = ()) -> Run:
    """Read a bag or a CSV (``llrr-simulate``/``llrr-exercise`` columns) as a :class:`Run`.

    :raises RunError: if it cannot be read or has no joint angles.
    """
    path = Path(path)
    if path.suffix == CSV_SUFFIX:
        return _read_csv(path, leg, disturbance, events)
    return _read_bag(path, leg, disturbance, events)


def read_events(report: str | Path) -> tuple[SafetyEvent, ...]:
    """Return the safety events of an ``llrr-exercise --report`` JSON file.

    :raises RunError: if it is not such a report.
    """
    try:
        data = json.loads(Path(report).read_text(encoding='utf-8'))
        return tuple(SafetyEvent(float(e['time']), str(e['kind']), str(e['joint']),
                                 float('nan') if e['value'] is None else float(e['value']))
                     for e in data['safety_events'])
    except OSError as error:
        raise RunError(f'{report}: {error.strerror}') from None
    except (ValueError, KeyError, TypeError):
        raise RunError(f'{report}: not an llrr-exercise report (no safety_events list)'
                       ) from None


def _columns(rows: dict[str, list[float]], quantity: str) -> FloatArray | None:
    names = [f'{joint}_{quantity}' for joint in JOINT_NAMES]
    if not all(name in rows for name in names):
        return None
    return np.column_stack([rows[name] for name in names])


def _read_csv(path: Path, leg: Leg, disturbance: Disturbance | None,
              events: Sequence[SafetyEvent]) -> Run:
    try:
        with path.open(encoding='utf-8', newline='') as stream:
            reader = csv.reader(stream)
            header = next(reader, None)
            if header is None:
                raise RunError(f'{path}: empty file')
            values = np.array([[float(v) for v in row] for row in reader if row])
    except OSError as error:
        raise RunError(f'{path}: {error.strerror}') from None
    except ValueError:
        raise RunError(f'{path}: a value is not a number') from None
    if values.ndim != 2 or values.shape[1] != len(header):
        raise RunError(f'{path}: every row needs {len(header)} values')
    rows = {name: list(values[:, k]) for k, name in enumerate(header)}
    position = _columns(rows, 'position')
    if 'time' not in rows or position is None:
        raise RunError(f'{path}: needs the columns time and <joint>_position '
                       '(llrr-simulate or llrr-exercise output)')
    time = values[:, header.index('time')]
    return Run(leg, time, position, _columns(rows, 'reference'), held(disturbance, time),
               _columns(rows, 'voltage'), _columns(rows, 'current'), tuple(events), path.name)


def _read_bag(path: Path, leg: Leg, disturbance: Disturbance | None,
              events: Sequence[SafetyEvent]) -> Run:
    from llrr_sim.analysis.twin import twin_series
    from llrr_sim.bag.errors import BagError

    try:
        series = twin_series(path)
    except BagError as error:
        raise RunError(str(error)) from None
    states = series.joint_states
    if states is None or states.position is None:
        raise RunError(f'{path}: no joint_states with positions')
    time = states.time - series.start
    voltage = None
    if series.commands is not None:
        rows = np.searchsorted(series.commands.time - series.start, time, side='right') - 1
        voltage = np.where((rows >= 0)[:, None], series.commands.voltage[np.maximum(rows, 0)],
                           0.0)
    current = None
    motors = series.motor_states
    if motors is not None and motors.effort is not None:
        rows = np.clip(np.searchsorted(motors.time - series.start, time), 0, len(motors.time) - 1)
        current = motors.effort[rows]
    return Run(leg, time, states.position, None, held(disturbance, time), voltage, current,
               tuple(events), path.name)
