"""The twin's loop without ROS: model, command hold, pacing and run state behind one tick.

:class:`TwinRuntime` is driven by a clock it is given (integer nanoseconds; the plant node
gives ``time.monotonic_ns``, tests a fake one). Each :meth:`TwinRuntime.tick` takes the
integration steps the clock owes (all of them at ``real_time_factor`` 0, up to a time
budget) and returns the samples due at the publish boundaries it crossed. Commands go in
through :meth:`~TwinRuntime.receive`; faults through :meth:`~TwinRuntime.inject_faults`
(:mod:`llrr_sim.faults`, the functions the offline closed loop applies); pause, resume, step
and reset change an explicit
:class:`RunState`; :meth:`~TwinRuntime.report` sums up what happened for diagnostics.

The driver's loop is: ``wait = runtime.wait_ns()``; tick when it is 0, else sleep up to
``wait`` while handling inputs (the plant node waits in its executor), and ask again after
every input (a request may make a tick due at once). So the driver wakes once per published
sample, not once per integration step, and never polls.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Final

import numpy as np
from numpy.typing import NDArray

from llrr_sim.faults.live import LiveFaults, warm_up
from llrr_sim.faults.spec import Fault
from llrr_sim.model import sampling, warmup
from llrr_sim.model.params import JOINT_NAMES, PlantParams
from llrr_sim.model.simulator import PlantSample, Simulator, clamp_to_supply, plant_sample
from llrr_sim.twin.commands import CommandHold, Verdict
from llrr_sim.twin.config import TwinConfig
from llrr_sim.twin.pacing import Pacer

#: Clock time one tick may spend integrating, so that the caller's other work still runs.
TICK_BUDGET_NS: Final = 10_000_000
#: Longest wait between two ticks, ns: keeps the watchdog and the paused re-publishing
#: responsive when samples are far apart (a tiny real-time factor or publish rate).
MAX_WAIT_NS: Final = 50_000_000
_NEVER: Final = -(2**62)

Clock = Callable[[], int]
BoolArray = NDArray[np.bool_]
FloatArray = NDArray[np.float64]


def ensure_compiled(note: warmup.Note | None = None) -> warmup.Warmup:
    """Load or compile every kernel the twin runs: the model's and the live faults'.

    :func:`llrr_sim.model.warmup.ensure_compiled` with the faults: what a plant loads before
    it starts, and what ``llrr demo`` compiles before it starts one.
    """
    return warmup.ensure_compiled(note, also=(warm_up,))


class RunState(Enum):
    """What a tick does."""

    RUNNING = 'running'    # steps as the clock owes them
    PAUSED = 'paused'      # no steps; the current sample again every publish period
    STEPPING = 'stepping'  # paused, taking the steps step() asked for
    FAULTED = 'faulted'    # the model state is not finite: nothing until reset()


@dataclass(frozen=True)
class Output:
    """One sample to publish and the voltages held for the next step (0 after a timeout).

    ``rows`` holds the sample's outputs, one row per name of
    :data:`~llrr_sim.model.sampling.ROWS` (booleans as 1.0 / 0.0): a publisher copies
    them from there; :attr:`sample` gives them as a :class:`PlantSample`.
    """

    time: float
    rows: FloatArray
    command: FloatArray

    @property
    def sample(self) -> PlantSample:
        """The sample, its arrays views of :attr:`rows`."""
        return plant_sample(self.time, self.rows)

    def telemetry_rows(self) -> dict[str, FloatArray]:
        """Return the rows of the contract's ``telemetry`` message, by field name."""
        rows = self.rows
        return {'friction_torque': rows[sampling.FRICTION], 'stuck': rows[sampling.STUCK],
                'at_limit': rows[sampling.AT_LIMIT], 'command': self.command,
                'voltage': rows[sampling.VOLTAGE], 'saturated': rows[sampling.SATURATED],
                'passive_torque': rows[sampling.PASSIVE_TORQUE],
                'external_torque': rows[sampling.EXTERNAL_TORQUE]}


@dataclass(frozen=True)
class Answer:
    """The reply to a request (pause, resume, step, reset), and any sample it produced."""

    accepted: bool
    message: str
    outputs: tuple[Output, ...] = ()


@dataclass(frozen=True)
class Report:
    """The twin since the previous report: the facts diagnostics are made of."""

    state: RunState
    fault: str
    simulated_time: float
    real_time_factor: float
    achieved_factor: float
    lag_ns: int
    command_timeout_ns: int
    timed_out: BoolArray
    #: Timed out with a nonzero voltage held: the watchdog cut it (a command stream stopped).
    cut: BoolArray
    newly_cut: BoolArray
    rejected: int
    saturated: BoolArray
    at_limit: BoolArray


#: The sample rows a report window keeps, in the order of :attr:`_Window.flags`.
_FLAG_ROWS: Final = np.array((sampling.AT_LIMIT, sampling.SATURATED))


@dataclass
class _Window:
    """What the samples since the last report showed, and where the window started."""

    start_ns: int
    start_steps: int
    #: The rows :data:`_FLAG_ROWS`: 1.0 where a sample had it.
    flags: FloatArray = field(default_factory=lambda: np.zeros((2, len(JOINT_NAMES))))

    def note(self, rows: FloatArray) -> None:
        np.maximum(self.flags, rows[_FLAG_ROWS], out=self.flags)


class TwinRuntime:
    """The digital twin's loop: one :class:`Simulator`, paced by an injected clock.

    :param config: a configuration from :func:`~llrr_sim.twin.config.build_config`.
    :param clock: returns the time in integer nanoseconds; only its differences matter.
    """

    def __init__(self, config: TwinConfig, clock: Clock) -> None:
        settings = config.settings
        self._config = config
        self._clock = clock
        self._sim = Simulator(config.packed, settings.integration_step)
        self._faults = LiveFaults(self._sim, config.packed.joints,
                                  settings.steps_per_publish * settings.integration_step)
        self._hold = CommandHold(settings.command_timeout_ns, config.plant.supply_voltage)
        self._state = RunState.PAUSED if settings.start_paused else RunState.RUNNING
        self._after_fault = self._state
        self._fault = ''
        self._pending_steps = 0
        self._per_publish = settings.steps_per_publish
        self._started = False
        now = clock()
        self._pacer = Pacer(settings.step_ns, settings.real_time_factor, now, 0)
        self._command = self._hold.held(now)
        self._external_torque = np.zeros(len(JOINT_NAMES))
        self._last_output_ns = _NEVER
        self._window = _Window(now, 0)
        self._rejected = 0
        self._reported_cut = np.zeros(len(JOINT_NAMES), dtype=bool)

    # -- what it is ---------------------------------------------------------------------
    @property
    def state(self) -> RunState:
        """The run state."""
        return self._state

    @property
    def fault(self) -> str:
        """Why the twin is faulted, ``''`` when it is not."""
        return self._fault

    @property
    def faults(self) -> tuple[Fault, ...]:
        """The faults injected since the last reset or clear (onsets in simulated s)."""
        return self._faults.faults

    @property
    def fault_acted(self) -> float:
        """Simulated s when the faults first changed anything (NaN: not yet, or none)."""
        return self._faults.acted

    @property
    def config(self) -> TwinConfig:
        """The configuration in force."""
        return self._config

    @property
    def params(self) -> PlantParams:
        """The plant parameters in force."""
        return self._sim.params

    @property
    def steps(self) -> int:
        """Integration steps since the last reset."""
        return self._sim.steps

    @property
    def time(self) -> float:
        """Simulated seconds since the last reset."""
        return self._sim.time

    # -- inputs -------------------------------------------------------------------------
    def receive(self, joint: int, volts: float) -> Verdict:
        """Hold ``volts`` for joint index ``joint`` from now on (or refuse a non-finite one)."""
        return self._counted(
            self._hold.receive(joint, volts, self._clock()))

    def receive_all(self, volts: Sequence[float]) -> Verdict:
        """Hold one voltage per joint (joint order) from now on, all in the same next step.

        Refused whole (and counted as one rejected command) unless ``volts`` is one finite
        number per joint.
        """
        return self._counted(
            self._hold.receive_all(volts, self._clock()))

    def _counted(self, verdict: Verdict) -> Verdict:
        if verdict is Verdict.REJECTED:
            self._rejected += 1
        return verdict

    def push(self, joint: int, torque: float) -> bool:
        """Apply ``torque`` (N m, joint side) to joint index ``joint`` from the next step on.

        A twin-only input (a spasm, a therapist's hand); it holds until changed.

        :return: False (and nothing changes) for a non-finite torque.
        """
        if not math.isfinite(torque):
            self._rejected += 1
            return False
        self._external_torque[joint] = torque
        return True

    def inject_faults(self, faults: Sequence[Fault]) -> Answer:
        """Inject ``faults``, their onsets and ends counted from now (simulated time)."""
        self._faults.inject(faults, self.time)
        kinds = ', '.join(fault.kind for fault in faults)
        return Answer(True, f'{len(faults)} faults injected at t = {self.time:.9g} s: {kinds}')

    def clear_faults(self) -> Answer:
        """Remove every fault; the plant is whole again from the next step."""
        count = len(self._faults.faults)
        self._faults.clear()
        return Answer(True, f'{count} faults cleared at t = {self.time:.9g} s')

    def configure(self, config: TwinConfig) -> None:
        """Use ``config`` from the next step on; the state is kept (see ``set_params``)."""
        old, new = self._config.settings, config.settings
        if config.plant != self._config.plant:
            self._sim.set_params(config.packed)
            self._faults.rebase(config.packed.joints)
        self._hold.timeout_ns = new.command_timeout_ns
        self._hold.supply_voltage = config.plant.supply_voltage
        self._per_publish = new.steps_per_publish
        if new.real_time_factor != old.real_time_factor:
            self._pacer.rebase(self._clock(), self._sim.steps, new.real_time_factor)
        self._config = config

    # -- requests -----------------------------------------------------------------------
    def pause(self) -> Answer:
        """Stop stepping with the clock (requested steps still run)."""
        if self._state is RunState.FAULTED:
            self._after_fault = RunState.PAUSED
        elif self._state is RunState.RUNNING:
            self._state = RunState.PAUSED
        return Answer(True, f'paused at t = {self.time:.9g} s')

    def resume(self) -> Answer:
        """Step with the clock again, from now on (no catching up on the pause)."""
        if self._state is RunState.FAULTED:
            return Answer(False, f'{self._fault}; call reset')
        self._state = RunState.RUNNING
        self._pending_steps = 0
        self._pacer.rebase(self._clock(), self._sim.steps)
        return Answer(True, f'resumed at t = {self.time:.9g} s')

    def step(self) -> Answer:
        """Take ``step_count`` more integration steps while paused."""
        if self._state is RunState.FAULTED:
            return Answer(False, f'{self._fault}; call reset')
        if self._state is RunState.RUNNING:
            return Answer(False, 'not paused: call pause first')
        count = self._config.settings.step_count
        self._pending_steps += count
        self._state = RunState.STEPPING
        return Answer(True, f'stepping {count} integration steps from t = {self.time:.9g} s')

    def reset(self) -> Answer:
        """Return to the initial state at t = 0 and clear a fault; running stays running."""
        self._sim.reset()
        self._faults.clear()
        self._faults.rebase(self._config.packed.joints)
        self._pending_steps = 0
        if self._state is RunState.FAULTED:
            self._state, self._fault = self._after_fault, ''
        elif self._state is RunState.STEPPING:
            self._state = RunState.PAUSED
        now = self._clock()
        self._pacer.rebase(now, 0)
        self._window = _Window(now, 0)
        outputs: list[Output] = []
        self._emit(outputs, now)
        return Answer(True, 'reset to the initial state, t = 0', tuple(outputs))

    # -- the loop -----------------------------------------------------------------------
    def wait_ns(self) -> int:
        """Return how long the next :meth:`tick` has nothing to do, ns (0: tick now).

        Running, the next tick is due when the clock owes the next publish boundary; paused,
        when the current sample is due again; stepping (and before the first tick), at once.
        Never more than :data:`MAX_WAIT_NS`.
        """
        state = self._state
        if not self._started or state is RunState.STEPPING:
            return 0
        now = self._clock()
        if state is RunState.RUNNING:
            per_publish = self._per_publish
            due = self._pacer.due_ns((self._sim.steps // per_publish + 1) * per_publish)
        elif state is RunState.PAUSED:
            due = self._last_output_ns + self._config.settings.publish_period_ns
        else:  # faulted: nothing until reset
            due = now + MAX_WAIT_NS
        return min(max(0, due - now), MAX_WAIT_NS)

    def tick(self) -> list[Output]:
        """Advance as the run state and the clock say; return the samples to publish."""
        now = self._clock()
        if not self._started:  # the clock starts with the first tick, not with construction
            self._started = True
            self._pacer.rebase(now, self._sim.steps)
            self._window = _Window(now, self._sim.steps)
        self._command = self._hold.held(now)
        outputs: list[Output] = []
        deadline = now + TICK_BUDGET_NS
        if self._state is RunState.RUNNING:
            self._advance(self._pacer.owed(now, self._sim.steps), now, deadline, outputs)
        elif self._state is RunState.STEPPING:
            self._pending_steps -= self._advance(self._pending_steps, now, deadline, outputs)
            if not self._pending_steps and self._state is RunState.STEPPING:
                self._state = RunState.PAUSED
                if self._sim.steps % self._per_publish:
                    self._emit(outputs, now)  # the last step's sample, off the grid
        elif self._state is RunState.PAUSED and \
                now - self._last_output_ns >= self._config.settings.publish_period_ns:
            self._emit(outputs, now)
        return outputs

    def _advance(self, owed: int, now: int, deadline: int, outputs: list[Output]) -> int:
        """Take up to ``owed`` steps, emitting at each publish boundary, until the deadline."""
        per_publish = self._per_publish
        sim = self._sim
        done = 0
        held = self._hold.applied  # the held commands, clamped once on receipt
        if owed > 0:
            sim.apply(*held)
        while done < owed and self._state is not RunState.FAULTED:
            chunk = min(owed - done, per_publish - sim.steps % per_publish)
            done += chunk
            torque = self._external_torque
            if self._faults:  # what a faulty driver makes of them: within its supply too
                voltage, torque = self._faults.before_chunk(sim.time, held[0], torque,
                                                            sim.params.supply_voltage)
                sim.apply(*clamp_to_supply(voltage, sim.params.supply_voltage))
            if (sim.steps + chunk) % per_publish:
                sim.step(chunk, torque)
            else:  # a publish boundary: integrate and sample in one call
                rows = sampling.new_block()
                finite = sim.step_sampled(chunk, torque, rows)
                self._output(outputs, now, rows, finite)
            if self._clock() > deadline:
                break
        return done

    def _emit(self, outputs: list[Output], now: int) -> None:
        rows = sampling.new_block()
        self._output(outputs, now, rows, self._sim.sample_into(rows))

    def _output(self, outputs: list[Output], now: int, rows: FloatArray, finite: bool) -> None:
        if not finite:
            self._after_fault = RunState.RUNNING if self._state is RunState.RUNNING \
                else RunState.PAUSED
            self._state = RunState.FAULTED
            self._fault = f'model state not finite at t = {self.time:.9g} s'
            return
        if self._faults and not self._faults.sense(self.time, rows):
            return  # states lost: nothing published
        self._last_output_ns = now
        self._window.note(rows)
        outputs.append(Output(self.time, rows, self._command))

    # -- diagnostics --------------------------------------------------------------------
    def report(self) -> Report:
        """Return what happened since the previous report, and start a new window."""
        now = self._clock()
        window = self._window
        cut = self._hold.cut(now)
        newly = cut & ~self._reported_cut
        self._reported_cut = cut
        elapsed = now - window.start_ns
        achieved = 0.0 if elapsed <= 0 else (
            (self._sim.steps - window.start_steps) * self._config.settings.step_ns / elapsed)
        running = self._state is RunState.RUNNING
        at_limit, saturated = window.flags != 0.0
        report = Report(
            state=self._state, fault=self._fault, simulated_time=self.time,
            real_time_factor=self._pacer.real_time_factor, achieved_factor=achieved,
            lag_ns=self._pacer.lag_ns(now, self._sim.steps) if running else 0,
            command_timeout_ns=self._hold.timeout_ns, timed_out=self._hold.timed_out(now),
            cut=cut, newly_cut=newly, rejected=self._rejected, saturated=saturated,
            at_limit=at_limit)
        self._window = _Window(now, self._sim.steps)
        return report
