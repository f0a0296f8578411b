"""The closed loop offline: the controller against the model, compiled end to end.

:func:`run_exercise` runs the configured exercise of a :class:`~llrr_sim.control.
controller.Controller` against the plant model with an optional external joint torque (a
patient's spasm, a therapist's hand) and returns what happened, one sample per control
period. The control law is the same compiled function the node calls; here it is called
from a compiled loop (:func:`llrr_sim.control.law.closed_loop`), so no Python runs between
two periods. :func:`prepare_exercise` is what happens before that loop, for one run and for
a batch (:mod:`llrr_sim.control.batch`) alike.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from llrr_sim.control import law
from llrr_sim.control.config import ControlConfig
from llrr_sim.control.controller import Controller, steps_per_period
from llrr_sim.control.safety import SafetyEvent
from llrr_sim.control.trajectory import Motion
from llrr_sim.faults.spec import Fault, fault_table
from llrr_sim.model import hybrid
from llrr_sim.model.packing import pack
from llrr_sim.model.params import PlantParams

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Seconds simulated after the exercise's planned end (to see it settle).
TAIL: Final = 0.5
#: Seconds simulated after a fault (to see the leg held), unless the run ends earlier.
FAULT_TAIL: Final = 3.0


@dataclass(frozen=True)
class Disturbance:
    """External joint torque (N m, joint side), zero-order hold.

    Row ``k`` of ``torque`` (3,) applies from ``time[k]`` (s, increasing) to the next time;
    zero before the first.
    """

    time: FloatArray
    torque: FloatArray

    def __post_init__(self) -> None:
        if self.time.ndim != 1 or self.torque.shape != (len(self.time), 3):
            raise ValueError('a disturbance needs times (N,) and torques (N, 3)')
        if not (np.all(np.isfinite(self.time)) and np.all(np.isfinite(self.torque))):
            raise ValueError('disturbance times and torques must be finite')
        if np.any(np.diff(self.time) <= 0.0):
            raise ValueError('disturbance times must increase strictly')


@dataclass(frozen=True)
class ExerciseRun:
    """The outcome of :func:`run_exercise`; arrays (N, 3) except ``time`` (N,).

    ``metrics`` are the compiled loop's reduction of the same rows (:data:`llrr_sim.
    control.law.N_METRICS` slots), the numbers a batch keeps of a run.
    """

    time: FloatArray
    reference: FloatArray
    position: FloatArray
    velocity: FloatArray
    voltage: FloatArray
    current: FloatArray
    motion: Motion
    completed: bool
    events: list[SafetyEvent]
    fault: SafetyEvent | None
    rejected: int
    metrics: FloatArray

    @property
    def error(self) -> FloatArray:
        """Reference minus position."""
        return self.reference - self.position

    @property
    def rms_error(self) -> FloatArray:
        """Root mean square of :attr:`error` per joint (3,)."""
        return rms_error(self.metrics)

    @property
    def max_error(self) -> FloatArray:
        """Largest ``|error|`` per joint (3,)."""
        return self.metrics[law.MAX_ABS_ERROR:law.MAX_ABS_ERROR + 3].copy()

    @property
    def peak_current(self) -> FloatArray:
        """Largest ``|current|`` per joint (3,)."""
        return self.metrics[law.PEAK_CURRENT:law.PEAK_CURRENT + 3].copy()

    @property
    def peak_voltage(self) -> FloatArray:
        """Largest ``|voltage|`` per joint (3,)."""
        return self.metrics[law.PEAK_VOLTAGE:law.PEAK_VOLTAGE + 3].copy()

    @property
    def repetitions(self) -> int:
        """Cycles finished before the end of the run or the fault."""
        end = self.fault.time if self.fault else float(self.time[-1])
        return repetitions(self.motion, end)

    @property
    def fault_acted(self) -> float:
        """Time (s) of the first period in which an injected fault acted; NaN if none did.

        Acted: changed a reading, a voltage, the plant's joint table or its torque
        (:data:`llrr_sim.control.law.FAULT_ACTED`); an obstruction acts only once the leg
        reaches it, most faults at their onset.
        """
        acted = float(self.metrics[law.FAULT_ACTED])
        return acted if math.isfinite(acted) else math.nan

    @property
    def supply_energy(self) -> float:
        """Energy the supply delivered, ``integral of sum U i dt`` (J; regeneration < 0).

        The trapezoidal rule in the current, the voltage held over each period.
        """
        return float(self.metrics[law.SUPPLY_ENERGY])


def rms_error(metrics: FloatArray) -> FloatArray:
    """Return the rms tracking error per joint (3,) of a run's metrics."""
    rms: FloatArray = np.sqrt(metrics[law.SQUARED_ERROR:law.SQUARED_ERROR + 3]
                              / metrics[law.ROWS])
    return rms


def repetitions(motion: Motion, end: float) -> int:
    """Return the cycles of ``motion`` finished by ``end`` (s from its start)."""
    return sum(1 for t in motion.cycle_ends if t <= end + 1e-9)


@dataclass(frozen=True)
class ExerciseStart:
    """An exercise ready for the compiled loop: the started controller and the plant.

    What :func:`prepare_exercise` returns; :func:`run_exercise` runs one with a log,
    :func:`llrr_sim.control.batch.run_batch` many without.
    """

    controller: Controller
    motion: Motion
    x: FloatArray
    modes: IntArray
    joints: FloatArray
    plant: FloatArray
    integration_step: float
    steps: int
    n_periods: int
    disturbance_time: FloatArray
    disturbance_torque: FloatArray
    faults: FloatArray


def prepare_exercise(plant: PlantParams, config: ControlConfig, integration_step: float,
                     disturbance: Disturbance | None = None, *,
                     model: PlantParams | None = None, duration: float | None = None,
                     faults: Sequence[Fault] = ()) -> ExerciseStart:
    """Start the configured exercise from the plant's initial state, nothing simulated yet.

    The controller takes the initial posture at t = 0 and starts the exercise (the checks
    before a motion); arguments as :func:`run_exercise`.

    :raises MotionRefused: if the exercise may not start.
    :raises ParameterError: if the control period is not a whole number of steps.
    """
    steps = steps_per_period(config.controller.control_rate, integration_step)
    controller = Controller(model or plant, config)
    joints, table = pack(plant)
    x = np.zeros(hybrid.N_STATE)
    x[0:3] = [j.initial_position for j in plant.joints]
    x[3:6] = [j.initial_velocity for j in plant.joints]
    modes = hybrid.resolve_modes(x, np.zeros(3, dtype=np.int64), np.zeros(3, dtype=np.bool_),
                                 joints, table)
    controller.step(0.0, x[0:3], x[3:6], x[6:9])
    motion = controller.start_exercise(0.0)
    total = motion.duration + TAIL if duration is None else duration
    times, torques = ((disturbance.time, disturbance.torque) if disturbance
                      else (np.empty(0), np.empty((0, 3))))
    return ExerciseStart(controller, motion, x, modes, joints, table, integration_step, steps,
                         math.ceil(total / (steps * integration_step) - 1e-9),
                         np.ascontiguousarray(times), np.ascontiguousarray(torques),
                         fault_table(faults))


def run_exercise(plant: PlantParams, config: ControlConfig, integration_step: float,
                 disturbance: Disturbance | None = None, *,
                 model: PlantParams | None = None, duration: float | None = None,
                 faults: Sequence[Fault] = ()) -> ExerciseRun:
    """Run the configured exercise from the plant's initial state; return the log.

    :param model: the plant as the controller believes it to be (default: ``plant``).
    :param duration: simulated seconds (default: the exercise plus :data:`TAIL`); a fault
        ends the run :data:`FAULT_TAIL` seconds later.
    :param faults: faults injected into the run (:mod:`llrr_sim.faults`); the log's voltage
        is then what the motors got.
    :raises MotionRefused: if the exercise may not start (nothing is simulated).
    :raises ParameterError: if the control period is not a whole number of steps.
    """
    start = prepare_exercise(plant, config, integration_step, disturbance, model=model,
                             duration=duration, faults=faults)
    c = start.controller
    log = np.empty((start.n_periods + 1, law.N_LOG))
    metrics = np.zeros(law.N_METRICS)
    rows = law.closed_loop(start.x, start.modes, integration_step, start.steps,
                           start.n_periods, start.joints, start.plant, start.disturbance_time,
                           start.disturbance_torque, start.faults, c.state, c.events_table,
                           c.segments, c.gains, c.settings, c.soft, c.joints, c.plant_table,
                           FAULT_TAIL, metrics, log)
    log = log[:rows]

    def columns(first: int) -> FloatArray:
        return log[:, first:first + 3]

    return ExerciseRun(
        time=log[:, law.LOG_TIME], reference=columns(law.LOG_REFERENCE),
        position=columns(law.LOG_POSITION), velocity=columns(law.LOG_VELOCITY),
        voltage=columns(law.LOG_VOLTAGE), current=columns(law.LOG_CURRENT),
        motion=start.motion, completed=c.completed, events=c.events, fault=c.fault,
        rejected=c.rejected, metrics=metrics)


def spasm(joint: int, torque: float, onset: float, duration: float) -> Disturbance:
    """Return a rectangular external torque on one joint (``joint`` index, N m, s, s)."""
    pulse = np.zeros((2, 3))
    pulse[0, joint] = torque
    return Disturbance(np.array([onset, onset + duration]), pulse)


def as_disturbance(time: ArrayLike, torque: ArrayLike) -> Disturbance:
    """Return a :class:`Disturbance` from array-likes."""
    return Disturbance(np.asarray(time, dtype=float), np.asarray(torque, dtype=float))
