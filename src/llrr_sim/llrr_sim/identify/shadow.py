"""The shadow twin: the model run in lockstep beside the robot, and its residual monitor.

:class:`ShadowTwin` holds the robot's voltage commands and, at every measured sample
(``joint_states`` stamp, positions, and motor currents when measured), advances the model
from its previous sample with the voltage held meanwhile (the twin alignment rule of
:mod:`llrr_sim.analysis.twin`) and returns the prediction and the residuals (measured minus
predicted). Every ``resync_period`` it is put back on the measured positions and currents;
it keeps its own velocity (smoother than a differenced encoder), except at the first sample,
where the measured velocity is all there is.

:class:`ResidualMonitor` keeps the rms of the residuals over the last ``window`` seconds per
joint and compares it with thresholds derived from the fit (:func:`thresholds`): the
largest windowed rms the same shadow showed on the fit's own recordings, times
:data:`WARN_FACTOR` (WARN) or :data:`ERROR_FACTOR` (ERROR). ``llrr identify`` writes them
into the ``llrr_shadow`` section of its output; nothing is hand-set.

:class:`LiveShadow` runs both on a stream that may start in the middle (a shadow started
beside a running robot) or lose messages (a loaded machine). It raises nothing until it
knows the voltage of every joint, has synced on a measured state (and run through its first
periodic resyncs), and has filled one full window of valid predictions. A stamp gap beyond
``max_gap`` (states lost, and possibly the commands sent meanwhile), a stamp going back (a
reset) or a joint whose command was unknown until now resyncs it and starts the window
again, counted in :class:`ShadowReport`. Within the bound, a sample whose state was lost is
never compared: when its other half came it is a mark (the commands after it apply from
it), and when nothing marks it while a command changed a voltage, the twin syncs again.

:class:`SampleStream` turns a robot's messages, in the order they came, into those samples,
marks and voltages. The voltage is the one the robot reports it applied (the ``voltage``
row of ``telemetry``, one message right after each joint state) when it sends that: then
the commands' order does not matter. Without it, a command goes by its order among the
samples, never by when it came. What was lost or reordered is never a residual, so a WARN
or ERROR is about the robot.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Final

import numpy as np
from numpy.typing import NDArray

from llrr_sim.identify.options import DEFAULT_RESYNC_PERIOD, DEFAULT_WINDOW
from llrr_sim.identify.recording import Recording
from llrr_sim.identify.stepping import StateStepper
from llrr_sim.model.params import PlantParams

FloatArray = NDArray[np.float64]

#: Thresholds as multiples of the largest windowed residual rms of the fit's recordings.
WARN_FACTOR: Final = 2.0
ERROR_FACTOR: Final = 4.0


class Level(IntEnum):
    """Diagnostic levels, numbered as ``diagnostic_msgs/DiagnosticStatus``."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclass(frozen=True)
class ShadowStep:
    """One sample: the prediction (9,) and residuals (3,), measured minus predicted."""

    time: float
    predicted: FloatArray
    position_residual: FloatArray
    current_residual: FloatArray | None
    resynced: bool


class ShadowTwin:
    """The model advanced between measured samples, resynchronised periodically."""

    def __init__(self, params: PlantParams, integration_step: float,
                 resync_period: float = DEFAULT_RESYNC_PERIOD) -> None:
        if not resync_period > 0.0:
            raise ValueError(f'resync_period must be > 0, got {resync_period}')
        self._stepper = StateStepper(params, integration_step)
        self._step = self._stepper.integration_step
        self._resync_period = resync_period
        self._voltage = np.zeros(3)
        self._time: float | None = None
        self._synced_at = -math.inf

    @property
    def voltage(self) -> FloatArray:
        """The voltages held now (a copy)."""
        return self._voltage.copy()

    def command(self, joint: int, volts: float) -> None:
        """Hold ``volts`` on joint index ``joint`` from now on (non-finite ones are ignored)."""
        if math.isfinite(volts):
            self._voltage[joint] = volts

    def update(self, time: float, position: FloatArray, velocity: FloatArray | None,
               current: FloatArray | None) -> ShadowStep:
        """Advance to the measured sample at ``time`` (s) and compare."""
        if self._time is None or time < self._time:  # first sample, or the robot was reset
            self._sync(time, position, velocity if velocity is not None else np.zeros(3),
                       current)
            return ShadowStep(time, self._stepper.state, np.zeros(3),
                              None if current is None else np.zeros(3), True)
        self.advance_to(time)
        predicted = self._stepper.state
        residual = position - predicted[0:3]
        current_residual = None if current is None else current - predicted[6:9]
        resync = time - self._synced_at >= self._resync_period - 0.5 * self._step
        if resync:
            self._sync(time, position, predicted[3:6], current)
        return ShadowStep(time, predicted, residual, current_residual, resync)

    def advance_to(self, time: float) -> None:
        """Advance the model to ``time`` (s, on its step grid) with the voltages held."""
        if self._time is None:
            return
        steps = round((time - self._time) / self._step)
        if steps > 0:
            self._stepper.advance(self._voltage, steps)
            self._time += steps * self._step

    def resync(self, time: float, position: FloatArray, velocity: FloatArray | None,
               current: FloatArray | None) -> ShadowStep:
        """Put the twin on the measured sample at ``time`` (its prediction is not compared)."""
        self._time = None
        return self.update(time, position, velocity, current)

    def _sync(self, time: float, position: FloatArray, velocity: FloatArray,
              current: FloatArray | None) -> None:
        held = self._stepper.state
        self._stepper.set_state(position, velocity, held[6:9] if current is None else current)
        self._time = time
        self._synced_at = time


@dataclass(frozen=True)
class Thresholds:
    """Per joint windowed-rms thresholds: position (rad) and current (A, or ``None``)."""

    warn_position: FloatArray
    error_position: FloatArray
    warn_current: FloatArray | None
    error_current: FloatArray | None


class ResidualMonitor:
    """Windowed rms of the residuals per joint, and the level they reach."""

    def __init__(self, window_samples: int, thresholds: Thresholds | None) -> None:
        self.window = max(1, window_samples)
        self._thresholds = thresholds
        self._position: deque[FloatArray] = deque()
        self._current: deque[FloatArray] = deque()
        self._sum_position = np.zeros(3)
        self._sum_current = np.zeros(3)

    def add(self, step: ShadowStep) -> None:
        """Take one sample's residuals."""
        self._push(self._position, step.position_residual ** 2, self._sum_position)
        if step.current_residual is not None:
            self._push(self._current, step.current_residual ** 2, self._sum_current)

    def _push(self, queue: deque[FloatArray], value: FloatArray, total: FloatArray) -> None:
        queue.append(value)
        total += value
        if len(queue) > self.window:
            total -= queue.popleft()

    def rms(self) -> tuple[FloatArray, FloatArray | None]:
        """Windowed rms of position and current residuals (current ``None`` if unmeasured)."""
        position = np.sqrt(np.maximum(self._sum_position, 0.0) / max(len(self._position), 1))
        current = None if not self._current else np.sqrt(
            np.maximum(self._sum_current, 0.0) / len(self._current))
        return position, current

    def levels(self) -> NDArray[np.int64]:
        """Per joint :class:`Level` of the windowed rms (all OK without thresholds)."""
        levels = np.zeros(3, dtype=np.int64)
        t = self._thresholds
        if t is None:
            return levels
        position, current = self.rms()
        checks = [(position, t.warn_position, t.error_position)]
        if current is not None and t.warn_current is not None and t.error_current is not None:
            checks.append((current, t.warn_current, t.error_current))
        for value, warn, error in checks:
            levels = np.maximum(levels, np.where(value > error, Level.ERROR,
                                                 np.where(value > warn, Level.WARN, Level.OK)))
        return levels


def replay(recording: Recording, params: PlantParams, integration_step: float,
           resync_period: float, window: float, thresholds: Thresholds | None
           ) -> tuple[FloatArray, FloatArray, FloatArray | None, NDArray[np.int64]]:
    """Run the shadow over a recording (every sample and its voltages known).

    :return: times, windowed rms (N, 3) of positions and of currents (or ``None``), levels
        (N, 3).
    """
    shadow = LiveShadow(params, integration_step, resync_period=resync_period, window=window,
                        thresholds=thresholds)
    n = len(recording.time)
    rms_position = np.zeros((n, 3))
    rms_current = None if recording.current is None else np.zeros((n, 3))
    levels = np.zeros((n, 3), dtype=np.int64)
    for k in range(n):
        for j in range(3):  # held from sample k - 1 on (and known before the first one)
            shadow.command(j, float(recording.voltage[max(k - 1, 0), j]))
        shadow.sample(float(recording.time[k]), recording.position[k], recording.velocity[k],
                      None if recording.current is None else recording.current[k])
        rms_position[k], current = shadow.rms()
        if rms_current is not None and current is not None:
            rms_current[k] = current
        levels[k] = shadow.levels
    return recording.time, rms_position, rms_current, levels


def thresholds(recordings: Sequence[Recording], params: PlantParams, integration_step: float,
               resync_period: float = DEFAULT_RESYNC_PERIOD,
               window: float = DEFAULT_WINDOW) -> Thresholds:
    """Return thresholds from the fitted twin's own residuals (module docstring)."""
    peaks_position, peaks_current = [], []
    for recording in recordings:
        _, position, current, _ = replay(recording, params, integration_step, resync_period,
                                         window, None)
        skip = round(window / recording.period)  # the first window is not full yet
        peaks_position.append(position[skip:].max(axis=0))
        if current is not None:
            peaks_current.append(current[skip:].max(axis=0))
    peak = np.max(peaks_position, axis=0)
    peak_current = np.max(peaks_current, axis=0) if len(peaks_current) == len(recordings) \
        else None
    return Thresholds(WARN_FACTOR * peak, ERROR_FACTOR * peak,
                      None if peak_current is None else WARN_FACTOR * peak_current,
                      None if peak_current is None else ERROR_FACTOR * peak_current)


#: Periodic resyncs after a (re)sync before the shadow's predictions count (LiveShadow).
SYNC_RESYNCS: Final = 3
#: Default largest stamp gap (s) the shadow bridges without a resync (at least 3 periods).
DEFAULT_MAX_GAP: Final = 0.05
#: A bridged gap is at least this many sample periods.
GAP_PERIODS: Final = 3.0


@dataclass(frozen=True)
class ShadowReport:
    """What :class:`LiveShadow` knows now, for diagnostics."""

    phase: str
    levels: NDArray[np.int64]
    rms_position: FloatArray
    rms_current: FloatArray | None
    #: Stamp (s) of the sample since which a level >= WARN has held (``None`` while OK).
    alarm_since: float | None
    #: The latest sample's stamp (s), ``None`` before the first.
    time: float | None
    #: Stamp gaps beyond the bound, stamps that went back, and joints whose command was not
    #: known when their predictions started (each one a resync and a new window).
    gaps: int
    resets: int
    unknown_commands: int
    #: Samples lost within the bound (marked or not), never compared; and lost stretches
    #: no mark placed while a command changed a voltage (each one a resync and a new window).
    lost: int
    unplaced: int


class LiveShadow:
    """The shadow twin and its monitor on a live stream: a join, gaps, lost commands.

    Synced means put on a measured state and then run through :data:`SYNC_RESYNCS`
    periodic resyncs: put on a state in motion, the twin starts from the measured velocity (a
    differenced encoder) and its own friction modes, and its prediction needs that long to
    become as good as on the fit's recordings (measured: 25 joins into a nominal run at
    random instants, windowed rms over the WARN threshold up to 64x in the first period,
    7.6x in the second, 1.1x in the third, 0.66x from the fourth on). Commands are held from the
    latest sample or mark on (the twin alignment rule). A joint's voltage
    is unknown until its first command, or until ``command_timeout`` of samples without one
    (the robot's watchdog holds 0 V then); after a gap beyond the bound it is unknown again
    (a command sent meanwhile may be lost). Predictions made while a voltage was unknown are
    no residuals: once all are known the twin resyncs and the window starts again.
    ``command_timeout`` (the robot's, s; 0: none) also zeroes a command that many seconds
    after it came, as the robot's watchdog does.
    """

    def __init__(self, params: PlantParams, integration_step: float, *,
                 resync_period: float = DEFAULT_RESYNC_PERIOD, window: float = DEFAULT_WINDOW,
                 thresholds: Thresholds | None = None, command_timeout: float = 0.0,
                 max_gap: float = DEFAULT_MAX_GAP) -> None:
        if not window > 0.0:
            raise ValueError(f'window must be > 0, got {window}')
        self._twin = ShadowTwin(params, integration_step, resync_period)
        self._window = window
        self._thresholds = thresholds
        self._command_timeout = command_timeout
        self._max_gap = max_gap
        self._known = np.zeros(3, dtype=bool)
        self._commanded_at = np.full(3, math.nan)  # stamp of the sample a command came after
        self._time: float | None = None
        self._joined = math.nan  # the first sample since the start or a gap
        self._blind = True  # the twin ran with an unknown voltage since it synced
        self._resyncs = 0  # periodic resyncs since the twin was put on a measured state
        self._period = math.inf
        self._monitor: ResidualMonitor | None = None
        self._recent: deque[float] = deque(maxlen=50)  # intervals, for the period till a fill
        self._filling: list[ShadowStep] = []
        self._intervals: list[float] = []
        self._levels = np.zeros(3, dtype=np.int64)
        self._alarm_since: float | None = None
        self._gaps = self._resets = self._unknown_commands = self._lost = self._unplaced = 0
        self._changed = False  # a command changed a voltage since the latest sample

    @property
    def max_gap(self) -> float:
        """The largest stamp gap (s) bridged without a resync."""
        return self._max_gap

    @property
    def levels(self) -> NDArray[np.int64]:
        """Per joint :class:`Level` now (all OK until a full window of valid predictions)."""
        return self._levels

    def command(self, joint: int, volts: float) -> None:
        """Hold ``volts`` on joint index ``joint`` from the latest sample (or mark) on.

        Where a command goes is its order among the samples, never when it came: a loaded
        listener takes its messages in bursts, so a wall-clock time says nothing about
        which sample the robot answered.
        """
        if not math.isfinite(volts):
            return
        self._changed |= bool(volts != self._twin.voltage[joint])
        self._twin.command(joint, volts)
        self._commanded_at[joint] = math.nan if self._time is None else self._time
        if not self._known[joint] and self._time is not None:
            self._unknown_commands += 1
        self._known[joint] = True

    def mark(self, time: float) -> None:
        """Take a sample at ``time`` (s) whose state was lost (its stamp came, not all of it).

        Nothing is compared; the twin advances to it, so the commands that follow apply
        from it, as the robot applied them.
        """
        self._lost += 1
        if self._step_in(time):
            self._twin.advance_to(time)
        else:  # after a gap or a reset: the next whole sample syncs the twin
            self._blind = True

    def sample(self, time: float, position: FloatArray, velocity: FloatArray | None,
               current: FloatArray | None) -> ShadowStep:
        """Advance to the measured sample at ``time`` (s), compare, and update the levels."""
        if not self._step_in(time):
            return self._resync(time, position, velocity, current)
        if not self._known.all():
            self._blind = True
            return self._twin.update(time, position, velocity, current)
        if self._blind:
            return self._resync(time, position, velocity, current)
        step = self._twin.update(time, position, velocity, current)
        if self._resyncs < SYNC_RESYNCS:
            self._resyncs += step.resynced
            return step
        if self._monitor is None:
            self._fill(step, self._recent[-1])
            return step
        self._monitor.add(step)
        self._levels = self._monitor.levels()
        if self._levels.max() == Level.OK:
            self._alarm_since = None
        elif self._alarm_since is None:
            self._alarm_since = time
        return step

    def _step_in(self, time: float) -> bool:
        """Take the stamp of a sample or mark; return whether the twin may run on to it.

        Not after a gap beyond the bound or a reset (both counted), and not after lost
        samples nobody marked while a command changed a voltage: which of them the robot
        applied it from is unknown, and one sample off is enough to move the twin's own
        velocity for seconds, so the twin syncs again.
        """
        last, changed = self._time, self._changed
        self._time, self._changed = time, False
        if last is None or time < last or self._is_gap(time - last):
            if last is not None and time < last:
                self._resets += 1
            elif last is not None:
                self._gaps += 1
                self._known[:] = False
            self._joined = time
            return False
        lost = self._lost_samples(time - last)
        self._recent.append(time - last)
        self._watchdog(time)
        if lost:
            self._lost += lost
            if changed:
                self._unplaced += 1
                self._blind = True
        return True

    def _lost_samples(self, interval: float) -> int:
        """Return the samples missing in a stamp interval (0 while the period is unknown)."""
        period = self._period if math.isfinite(self._period) else (
            float(np.median(self._recent)) if self._recent else math.inf)
        return max(round(interval / period) - 1, 0) if math.isfinite(period) else 0

    def _fill(self, step: ShadowStep, interval: float) -> None:
        """Collect a valid prediction; start monitoring once they span a whole window.

        The period is the median interval of the window (robust to stamp jitter and to a
        lost sample); the monitor's window is that many periods, and its first window is
        what was collected.
        """
        self._filling.append(step)
        self._intervals.append(interval)
        period = float(np.median(self._intervals))
        spanned = round((step.time - self._filling[0].time) / period) + 1
        samples = max(1, round(self._window / period))
        if spanned >= samples:
            self._period = period
            self._monitor = ResidualMonitor(samples, self._thresholds)
            for collected in self._filling:
                self._monitor.add(collected)
            self._filling, self._intervals = [], []
            self._levels = self._monitor.levels()
            self._alarm_since = None if self._levels.max() == Level.OK else step.time

    def _is_gap(self, gap: float) -> bool:
        return gap > max(self._max_gap, GAP_PERIODS * self._period)

    def _resync(self, time: float, position: FloatArray, velocity: FloatArray | None,
                current: FloatArray | None) -> ShadowStep:
        self._watchdog(time)
        self._blind = not self._known.all()
        self._resyncs = 0
        self._monitor = None
        self._filling, self._intervals = [], []
        self._levels = np.zeros(3, dtype=np.int64)
        self._alarm_since = None
        return self._twin.resync(time, position, velocity, current)

    def _watchdog(self, time: float) -> None:
        if not self._command_timeout > 0.0:
            return
        for joint in range(3):
            if self._known[joint] and time - self._commanded_at[joint] > self._command_timeout:
                self._twin.command(joint, 0.0)  # the robot's watchdog has zeroed it
                self._commanded_at[joint] = math.nan
            elif not self._known[joint] and time - self._joined > self._command_timeout:
                self._twin.command(joint, 0.0)  # nothing came for that long: 0 V held
                self._known[joint] = True

    def rms(self) -> tuple[FloatArray, FloatArray | None]:
        """Windowed rms of the valid residuals since the window started (zeros before)."""
        return (np.zeros(3), None) if self._monitor is None else self._monitor.rms()

    def report(self) -> ShadowReport:
        """Return the state of the shadow for diagnostics."""
        if self._time is None:
            phase = 'waiting for joint_states'
        elif not self._known.all():
            phase = 'waiting for commands'
        elif self._resyncs < SYNC_RESYNCS:
            phase = 'syncing'
        elif self._monitor is None:
            phase = 'filling the window'
        else:
            phase = 'monitoring'
        position, current = self.rms()
        return ShadowReport(phase, self._levels.copy(), position, current, self._alarm_since,
                            self._time, self._gaps, self._resets, self._unknown_commands,
                            self._lost, self._unplaced)


#: Samples :class:`SampleStream` keeps open (waiting for their other half) at most.
OPEN_SAMPLES: Final = 200


@dataclass
class _OpenSample:
    position: FloatArray | None = None
    velocity: FloatArray | None = None
    current: FloatArray | None = None
    voltage: FloatArray | None = None  # applied over the period that ends at it
    commands: list[tuple[int, float]] = field(default_factory=list)  # came after it


class SampleStream:
    """A robot's messages, in the order they came, as samples, marks and voltages.

    A sample is its ``joint_states`` (positions) and, once the robot has sent any, its
    ``motor_states`` (currents) of the same stamp, taken in either order, and its applied
    voltages (:meth:`applied`) once the robot has reported any. Applied voltages have no
    stamp: the robot sends them right after the joint state, so they go with the newest
    sample any part of which came before them. If that sample has its voltages already (or
    was taken), they came ahead of their own sample's states (DDS orders each topic alone:
    measured, a node's telemetry overtook its motor state), and wait, in order, for the next
    samples to open; unless the next sample opens more than 1.5 periods after the newest (a
    sample was lost between, and whose voltages they are is unknown): then they are dropped,
    and the sample they belong to is lost.

    Commands count only while the robot reports no applied voltage (a driver without
    telemetry). A command belongs after the newest sample any part of which came before it
    (the robot sent the state, then answered it), and waits for that sample to be taken;
    a command that overtook its own sample's states is then placed a sample early.

    A sample that stays incomplete when a later one completes was lost: it goes to the
    shadow as a mark (which still places the commands after it) when its stamp and, with
    applied voltages, its voltages came; without its voltages the shadow is not told (it
    counts the missing stamp and syncs again if the voltages changed). A part of a sample
    already taken or marked, or of one older than the latest taken (by less than the
    shadow's ``max_gap``: a reset goes back further) is ignored: it came late.
    """

    def __init__(self, shadow: LiveShadow) -> None:
        self._shadow = shadow
        self._open: dict[float, _OpenSample] = {}  # by stamp, in the order they came
        self._newest: float | None = None
        self._taken: deque[float] = deque(maxlen=OPEN_SAMPLES)
        self._currents_seen = False
        self._voltages_seen = False
        self._ahead: deque[FloatArray] = deque(maxlen=OPEN_SAMPLES)  # voltages ahead
        self._intervals: deque[float] = deque(maxlen=50)  # between samples opened

    def command(self, joint: int, volts: float) -> None:
        """Take a command on joint index ``joint`` (ignored once voltages were reported)."""
        if self._voltages_seen:
            return
        if self._newest in self._open:
            self._open[self._newest].commands.append((joint, volts))
        else:
            self._shadow.command(joint, volts)

    def applied(self, voltage: FloatArray) -> list[ShadowStep]:
        """Take the voltages (3,) the robot applied over the period up to its newest sample.

        :return: the samples they completed (none or one).
        """
        self._voltages_seen = True
        newest = self._newest
        part = None if newest is None else self._open.get(newest)
        if newest is None or part is None or part.voltage is not None or self._ahead:
            self._ahead.append(voltage)
            return []
        part.voltage = voltage
        return self._take_if_whole(newest)

    def joint_state(self, time: float, position: FloatArray, velocity: FloatArray | None
                    ) -> list[ShadowStep]:
        """Take a joint state; return the samples it completed (none or one)."""
        if self._late(time):
            return []
        part = self._part(time)
        part.position, part.velocity = position, velocity
        return self._take_if_whole(time)

    def motor_state(self, time: float, current: FloatArray) -> list[ShadowStep]:
        """Take a motor state (its currents); return the samples it completed."""
        self._currents_seen = True
        if self._late(time):
            return []
        self._part(time).current = current
        return self._take_if_whole(time)

    def _late(self, time: float) -> bool:
        """Return whether a part came late: its sample was taken or given up.

        Given up: older than the latest taken by less than a gap (a reset goes back further).
        """
        if not self._taken or time in self._taken:
            return bool(self._taken)
        latest = max(self._taken)
        return latest - self._shadow.max_gap <= time < latest

    def _part(self, time: float) -> _OpenSample:
        part = self._open.get(time)
        if part is None:
            part = self._open[time] = self._opened(time)
        self._newest = time
        while len(self._open) > OPEN_SAMPLES:  # never completed: lost
            self._close(next(iter(self._open)), whole=False)
        return part

    def _opened(self, time: float) -> _OpenSample:
        """Open the sample at ``time``, with the voltages that came ahead of it if they are its."""
        interval = math.nan if self._newest is None else time - self._newest
        if self._ahead:  # the median only then: this runs for every sample
            period = float(np.median(self._intervals)) if self._intervals else math.nan
            if not 0.0 < interval <= 1.5 * period:
                self._ahead.clear()
        if interval > 0.0:
            self._intervals.append(interval)
        return _OpenSample(voltage=self._ahead.popleft() if self._ahead else None)

    def _take_if_whole(self, time: float) -> list[ShadowStep]:
        part = self._open[time]
        whole = (part.position is not None
                 and (part.current is not None or not self._currents_seen)
                 and (part.voltage is not None or not self._voltages_seen))
        return self._complete(time) if whole else []

    def _complete(self, time: float) -> list[ShadowStep]:
        for earlier in list(self._open):
            if earlier == time:
                break
            self._close(earlier, whole=False)
        step = self._close(time, whole=True)
        return [] if step is None else [step]

    def _close(self, time: float, whole: bool) -> ShadowStep | None:
        part = self._open.pop(time)
        self._taken.append(time)
        if self._voltages_seen:
            if part.voltage is None:
                return None  # the period's voltage is unknown: the shadow sees a lost stamp
            for joint, volts in enumerate(part.voltage.tolist()):
                self._shadow.command(joint, volts)  # held over the period up to ``time``
        step = None
        if whole and part.position is not None:
            step = self._shadow.sample(time, part.position, part.velocity, part.current)
        else:
            self._shadow.mark(time)
        for joint, volts in part.commands:  # only from before the first applied voltages
            self._shadow.command(joint, volts)
        return step
