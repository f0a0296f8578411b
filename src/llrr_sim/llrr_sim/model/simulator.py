"""The plant simulator: the model API used by ``llrr-simulate`` and the plant node.

:class:`Simulator` is the stepping object (reset, advance with a zero-order-hold voltage,
sample); :func:`simulate` runs a whole voltage (and external torque) programme offline;
:func:`simulate_drive` runs one motor + gearbox + friction without a link (the paper's
Fig. 4). All three use the same compiled fixed-step integrator (:mod:`llrr_sim.model.integrator`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any, Final, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from llrr_sim.model import hybrid, integrator, sampling
from llrr_sim.model.errors import ParameterError
from llrr_sim.model.packing import (
    COM,
    EXTERNAL,
    GEAR,
    INDUCTANCE,
    INERTIA,
    LENGTH,
    MASS,
    N_PLANT_COLUMNS,
    PASSIVE,
    QMAX,
    QMIN,
    RESISTANCE,
    ROTOR,
    STATIC,
    SUPPLY,
    pack,
    pack_joint,
)
from llrr_sim.model.params import JointParams, PlantParams

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@runtime_checkable
class TimedInput(Protocol):
    """A per-joint input that gives its values at many times in one call (a profile table)."""

    def at(self, times: ArrayLike) -> ArrayLike:
        """Return the values (N, 3) at ``times`` (N,), seconds."""


VoltageSource = TimedInput | Callable[[float], ArrayLike] | ArrayLike
TorqueSource = TimedInput | Callable[[float], ArrayLike] | ArrayLike

DEFAULT_INTEGRATION_STEP: Final = 1.0e-3
MIN_INTEGRATION_STEP: Final = 1.0e-6
MAX_INTEGRATION_STEP: Final = 2.0e-3
# RK4 is stable on the real axis up to |lambda h| = 2.78; keep the electrical pole R/L inside.
MAX_ELECTRICAL_STEP_FACTOR: Final = 2.0
PROGRESS_STEPS: Final = 20000


def validate_integration_step(step: float) -> float:
    """Return ``step`` as a float if it is a usable integration step in seconds.

    :raises ParameterError: unless ``MIN_INTEGRATION_STEP <= step <= MAX_INTEGRATION_STEP``.
    """
    if isinstance(step, bool) or not isinstance(step, (int, float)) or not math.isfinite(step):
        raise ParameterError('integration_step', step, 'must be a finite number of seconds')
    if not MIN_INTEGRATION_STEP <= step <= MAX_INTEGRATION_STEP:
        raise ParameterError('integration_step', step,
                             f'must lie within [{MIN_INTEGRATION_STEP}, {MAX_INTEGRATION_STEP}] s')
    return float(step)


def _check_stable(joints: FloatArray, step: float) -> None:
    for row in joints:
        if step * row[RESISTANCE] / row[INDUCTANCE] > MAX_ELECTRICAL_STEP_FACTOR:
            raise ParameterError(
                'integration_step', step,
                f'must be at most {MAX_ELECTRICAL_STEP_FACTOR} L/R = '
                f'{MAX_ELECTRICAL_STEP_FACTOR * row[INDUCTANCE] / row[RESISTANCE]:.3g} s '
                'for the fixed-step integrator to stay stable with these motors')


@dataclass(frozen=True, eq=False)
class PackedPlant:
    """Plant parameters checked for an integration step, with their kernel tables.

    Made by :func:`pack_plant`. A :class:`Simulator` given one takes copies of its tables
    instead of packing the parameters again, so a configuration validated once is applied
    from that same result.
    """

    params: PlantParams
    integration_step: float
    joints: FloatArray
    plant: FloatArray


def pack_plant(params: PlantParams,
               integration_step: float = DEFAULT_INTEGRATION_STEP) -> PackedPlant:
    """Return ``params`` packed and checked for ``integration_step``.

    :raises ParameterError: if the step is invalid or too large for the motors' L/R.
    """
    step = validate_integration_step(integration_step)
    joints, plant = pack(params)
    _check_stable(joints, step)
    return PackedPlant(params, step, joints, plant)


@dataclass(frozen=True)
class PlantSample:
    """One output sample; all arrays have shape (3,), joints in order hip, knee, ankle.

    ``passive_torque`` is the passive joint moment ``tau_p`` at the sample's state (zeros
    when the passive moments are off), ``external_torque`` the external joint torque held
    over the last step; both in N m on the joint side, like ``effort``.
    """

    time: float
    position: FloatArray
    velocity: FloatArray
    current: FloatArray
    effort: FloatArray
    motor_position: FloatArray
    motor_velocity: FloatArray
    friction_torque: FloatArray
    stuck: BoolArray
    at_limit: BoolArray
    voltage: FloatArray
    saturated: BoolArray
    passive_torque: FloatArray
    external_torque: FloatArray


#: The rows of :data:`~llrr_sim.model.sampling.ROWS` in the order of the sample's fields.
_SAMPLE_ORDER: Final = tuple(sampling.ROWS.index(f.name) for f in fields(PlantSample)[1:])


@dataclass(frozen=True)
class Trajectory:
    """Samples of a run: ``time`` (N,), every other array (N, joints).

    ``effort`` is the motor's joint torque ``Kg Km i``; ``motor_position`` and
    ``motor_velocity`` are ``Kg q`` and ``Kg qd``; ``stuck`` and ``at_limit`` say whether a
    joint was held by static friction or by a hard stop at that sample. ``passive_torque`` is
    ``tau_p`` at the sample's state; ``external_torque`` the external joint torque held over
    the step that ends at the sample (at ``t = 0``, the first step's).
    """

    time: FloatArray
    position: FloatArray
    velocity: FloatArray
    current: FloatArray
    effort: FloatArray
    motor_position: FloatArray
    motor_velocity: FloatArray
    stuck: BoolArray
    at_limit: BoolArray
    passive_torque: FloatArray
    external_torque: FloatArray


def _initial_state(params: PlantParams) -> FloatArray:
    x = np.zeros(hybrid.N_STATE)
    x[0:3] = [joint.initial_position for joint in params.joints]
    x[3:6] = [joint.initial_velocity for joint in params.joints]
    return x


def _settled_modes(x: FloatArray, joints: FloatArray, plant: FloatArray) -> NDArray[np.int64]:
    unknown = np.zeros(hybrid.N_JOINTS, dtype=np.int64)
    return hybrid.resolve_modes(x, unknown, np.zeros(hybrid.N_JOINTS, dtype=np.bool_), joints,
                                plant)


ONE_ROW: Final = (hybrid.N_JOINTS,)


def _checked(values: ArrayLike, name: str, shape: tuple[int, ...] = ONE_ROW) -> FloatArray:
    array = np.asarray(values, dtype=float)
    if array.shape != shape:
        raise ValueError(f'{name} must have shape {shape}, got {array.shape}')
    if not np.isfinite(array).all():  # the method: a third of np.all's cost per call
        bad = array if array.ndim == 1 else array[~np.isfinite(array).all(axis=1)][0]
        raise ValueError(f'{name} must be finite, got {bad.tolist()}')
    return array


def _clamp(voltage: ArrayLike, supply: float,
           shape: tuple[int, ...] = ONE_ROW) -> tuple[FloatArray, BoolArray]:
    volts = _checked(voltage, 'voltages', shape)
    clamped = np.minimum(np.maximum(volts, -supply), supply)  # np.clip, at half the cost
    return clamped, clamped != volts


def _external(torque: ArrayLike | None, shape: tuple[int, ...] = ONE_ROW) -> FloatArray:
    if torque is None:
        return np.zeros(shape)
    return _checked(torque, 'external torques', shape)


class Simulator:
    """The plant stepped with a fixed integration step; deterministic.

    :param params: plant parameters (or the same from :func:`pack_plant` for this step);
        the state starts at their initial positions and velocities with zero currents.
    :param integration_step: fixed step in seconds (:func:`validate_integration_step`).
    :raises ParameterError: if the step is invalid or too large for the motors' L/R.
    :raises ValueError: if ``params`` was packed for another step.
    """

    def __init__(self, params: PlantParams | PackedPlant,
                 integration_step: float = DEFAULT_INTEGRATION_STEP) -> None:
        self._step = validate_integration_step(integration_step)
        self._install(params)
        self.reset()

    @property
    def params(self) -> PlantParams:
        """The parameters in force."""
        return self._params

    @property
    def integration_step(self) -> float:
        """The fixed integration step in seconds."""
        return self._step

    @property
    def steps(self) -> int:
        """Integration steps taken since the last reset."""
        return self._steps

    @property
    def time(self) -> float:
        """Simulated seconds since the last reset, ``steps * integration_step``."""
        return self._steps * self._step

    @property
    def impact_energy(self) -> float:
        """Kinetic energy lost in hard-stop impacts since the last reset, J."""
        return self._impact_energy

    def reset(self) -> None:
        """Return to the initial state of the parameters, at time 0, with no torque held."""
        self._x = _initial_state(self._params)
        self._plant[EXTERNAL:EXTERNAL + hybrid.N_JOINTS] = 0.0
        self._modes = _settled_modes(self._x, self._joints, self._plant)
        self._steps = 0
        self._impact_energy = 0.0
        self._voltage = np.zeros(hybrid.N_JOINTS)
        self._saturated = np.zeros(hybrid.N_JOINTS)  # 1.0 where the voltage was clamped

    def set_params(self, params: PlantParams | PackedPlant) -> None:
        """Use ``params`` from the next step on, keeping the state.

        ``params`` may come from :func:`pack_plant` for this step (not packed again). A joint
        outside new enabled limits is put on the nearest stop at rest; the modes of the joints
        at rest are resolved again (friction or limits may have changed) with the external
        torque held so far.
        """
        held = self._plant[EXTERNAL:EXTERNAL + hybrid.N_JOINTS].copy()
        self._install(params)
        self._plant[EXTERNAL:EXTERNAL + hybrid.N_JOINTS] = held
        if self._params.limits_enabled:
            for j, joint in enumerate(self._params.joints):
                if not joint.position_min <= self._x[j] <= joint.position_max:
                    self._x[j] = min(max(self._x[j], joint.position_min), joint.position_max)
                    self._x[3 + j] = 0.0
        self._modes = _settled_modes(self._x, self._joints, self._plant)

    @property
    def state(self) -> FloatArray:
        """A copy of the state ``(q, qd, i)`` (9,)."""
        return self._x.copy()

    def override(self, joints: FloatArray, x: FloatArray) -> None:
        """Go on from state ``x`` (9,) with the joint table ``joints`` until the next override.

        For faults (:mod:`llrr_sim.faults`), which change the joint table (an open motor, a
        brake, friction) and the currents; the parameters stay those in force. The modes of
        the joints at rest are resolved again, with the external torque held so far.
        """
        self._joints[:] = joints
        self._x[:] = x
        self._modes = _settled_modes(self._x, self._joints, self._plant)

    def advance(self, voltages: ArrayLike, n_steps: int = 1,
                external_torque: ArrayLike | None = None) -> None:
        """Integrate ``n_steps`` steps holding ``voltages`` (V, shape (3,)) constant.

        Voltages beyond the supply are clamped to ``+-supply_voltage`` (:func:`clamp_to_supply`,
        see :meth:`sample`'s ``saturated``). ``external_torque`` (N m, shape (3,), joint side;
        None = zeros) is held over the steps too.

        :raises ValueError: if a voltage or torque is not finite or ``n_steps`` is negative.
        """
        if n_steps < 0:
            raise ValueError(f'n_steps must be >= 0, got {n_steps}')
        torque = _external(external_torque)
        self.apply(*clamp_to_supply(voltages, self._params.supply_voltage))
        self.step(int(n_steps), torque)

    def apply(self, voltages: FloatArray, saturated: BoolArray) -> None:
        """Hold ``voltages`` for the steps that follow: the motors' voltages, already clamped.

        For a caller that applies :func:`clamp_to_supply` once per command itself (the
        twin's command hold); ``saturated`` is its flag per joint (not checked).
        """
        self._voltage[:], self._saturated[:] = voltages, saturated

    def step(self, n_steps: int, external_torque: FloatArray) -> None:
        """Integrate ``n_steps`` (>= 0) holding the applied voltages and ``external_torque``.

        ``external_torque``: float64, shape (3,); neither is checked.
        """
        self._impact_energy += integrator.advance(self._x, self._modes, self._voltage,
                                                  external_torque, n_steps, self._step,
                                                  self._joints, self._plant)
        self._steps += n_steps

    def step_sampled(self, n_steps: int, external_torque: FloatArray, out: FloatArray) -> bool:
        """:meth:`step`, then :meth:`sample_into` ``out``, in one compiled call.

        For a caller at a sample rate (the live twin).

        :raises ValueError: if a torque is not finite (nothing changes).
        """
        lost, finite = sampling.advance_sampled(
            self._x, self._modes, self._voltage, self._saturated, external_torque, n_steps,
            self._step, self._joints, self._plant, out)
        self._impact_energy += lost
        self._steps += n_steps
        return bool(finite)

    def sample_into(self, out: FloatArray) -> bool:
        """Write the current outputs into ``out`` (:data:`~llrr_sim.model.sampling.ROWS`).

        :return: whether the state is finite.
        """
        return bool(sampling.sample_rows(self._x, self._modes, self._voltage, self._saturated,
                                         self._joints, self._plant, out))

    def sample(self) -> PlantSample:
        """Return the current outputs."""
        rows = sampling.new_block()
        self.sample_into(rows)
        return plant_sample(self.time, rows)

    def _install(self, params: PlantParams | PackedPlant) -> None:
        if not isinstance(params, PackedPlant):
            params = pack_plant(params, self._step)
        elif params.integration_step != self._step:
            raise ValueError(f'parameters packed for a {params.integration_step:g} s step, '
                             f'the simulator steps {self._step:g} s')
        # Copies: the simulator writes the held external torque into its plant vector.
        self._params, self._joints, self._plant = (
            params.params, params.joints.copy(), params.plant.copy())


def plant_sample(time: float, rows: FloatArray) -> PlantSample:
    """Return the sample at ``time`` of a block of :data:`~llrr_sim.model.sampling.ROWS`.

    Its arrays are views of ``rows`` (the booleans are new arrays).
    """
    return PlantSample(time, *(rows[k] != 0.0 if k in sampling.BOOLEAN_ROWS else rows[k]
                               for k in _SAMPLE_ORDER))


def _sample_steps(duration: float, rate: float, step: float) -> tuple[int, NDArray[np.int64]]:
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f'duration must be a positive number of seconds, got {duration}')
    if not (math.isfinite(rate) and rate > 0.0):
        raise ValueError(f'rate must be a positive number of samples per second, got {rate}')
    n_steps = round(duration / step)
    n_samples = math.floor(duration * rate + 1e-9) + 1
    sample_steps = np.rint(np.arange(n_samples) / (rate * step)).astype(np.int64)
    sample_steps[-1] = min(sample_steps[-1], n_steps)
    return n_steps, sample_steps


def _passive_torques(states: FloatArray, joints: FloatArray, plant: FloatArray) -> FloatArray:
    if plant[PASSIVE] > 0.0:
        moments: FloatArray = hybrid.passive_series(states, joints, plant)
        return moments
    return np.zeros((states.shape[0], hybrid.N_JOINTS))


def passive_torque(params: PlantParams, position: ArrayLike,
                   velocity: ArrayLike = (0.0, 0.0, 0.0)) -> FloatArray:
    """Return the passive joint moments ``tau_p`` (N m, (3,)) of ``params`` at a state.

    The compiled kernel's evaluation (:mod:`llrr_sim.model.passive`); zeros when disabled.
    """
    joints, plant = pack(params)
    x = np.zeros((1, hybrid.N_STATE))
    x[0, 0:3] = _checked(position, 'positions')
    x[0, 3:6] = _checked(velocity, 'velocities')
    moments: FloatArray = _passive_torques(x, joints, plant)[0]
    return moments


def _input_table(source: VoltageSource, n_steps: int, step: float,
                 convert: Callable[[ArrayLike, tuple[int, ...]], FloatArray]) -> FloatArray:
    """Return the (n_steps, 3) table of ``source`` at the step starts (or a constant)."""
    if isinstance(source, TimedInput):
        # One look-up for every step instead of one Python call per step.
        return convert(source.at(np.arange(n_steps) * step), (n_steps, hybrid.N_JOINTS))
    if callable(source):
        rows = [convert(source(k * step), ONE_ROW) for k in range(n_steps)]
        return np.array(rows).reshape(n_steps, hybrid.N_JOINTS)
    return np.tile(convert(source, ONE_ROW), (n_steps, 1))


def _voltage_table(voltage: VoltageSource, n_steps: int, step: float,
                   supply: float) -> FloatArray:
    return _input_table(voltage, n_steps, step,
                        lambda volts, shape: _clamp(volts, supply, shape)[0])


def _torque_table(torque: TorqueSource | None, n_steps: int, step: float) -> FloatArray:
    # A constant torque is one row (held over every step), as integrator.integrate allows.
    if torque is None or not (callable(torque) or isinstance(torque, TimedInput)):
        return _external(torque).reshape(1, hybrid.N_JOINTS)
    return _input_table(torque, n_steps, step, _external)


def _run(x: FloatArray, joints: FloatArray, plant: FloatArray, voltages: FloatArray,
         torques: FloatArray, sample_steps: NDArray[np.int64], step: float,
         progress: Callable[[float], None] | None) -> tuple[FloatArray, NDArray[np.int64]]:
    modes = _settled_modes(x, joints, plant)
    if progress is None:
        states, modes_log, _ = integrator.run(x, modes, voltages, torques, step, sample_steps,
                                              joints, plant)
        return states, modes_log
    chunks_states, chunks_modes = [], []
    start = 0
    for stop in range(PROGRESS_STEPS, len(voltages) + PROGRESS_STEPS, PROGRESS_STEPS):
        stop = min(stop, len(voltages))
        wanted = sample_steps[(sample_steps >= start + (start > 0)) & (sample_steps <= stop)]
        chunk = torques[start:stop] if len(torques) > 1 else torques
        states, modes_log, _ = integrator.run(x, modes, voltages[start:stop], chunk, step,
                                              wanted - start, joints, plant)
        chunks_states.append(states)
        chunks_modes.append(modes_log)
        start = stop
        progress(stop * step)
    return np.concatenate(chunks_states), np.concatenate(chunks_modes)


#: The rows of :data:`~llrr_sim.model.sampling.ROWS` in the order of the trajectory's fields.
_TRAJECTORY_ORDER: Final = tuple(sampling.ROWS.index(f.name) for f in fields(Trajectory)[1:])


def _trajectory(states: FloatArray, modes: NDArray[np.int64], sample_steps: NDArray[np.int64],
                step: float, joints: FloatArray, plant: FloatArray, torques: FloatArray,
                n: int) -> Trajectory:
    held = np.clip(sample_steps - 1, 0, len(torques) - 1)
    rows = np.empty((len(sampling.ROWS), *states.shape[:1], hybrid.N_JOINTS))
    sampling.series_rows(states, modes, torques, held, joints, plant, rows)
    # Typed as any array: the fields are float or (the BOOLEAN_ROWS) bool arrays.
    series: list[NDArray[Any]] = [rows[k, :, :n] != 0.0 if k in sampling.BOOLEAN_ROWS
                                  else rows[k, :, :n] for k in _TRAJECTORY_ORDER]
    return Trajectory(np.asarray(sample_steps * step, dtype=np.float64), *series)


def simulate(params: PlantParams, voltage: VoltageSource, duration: float, rate: float,
             integration_step: float = DEFAULT_INTEGRATION_STEP,
             progress: Callable[[float], None] | None = None,
             external_torque: TorqueSource | None = None) -> Trajectory:
    """Simulate the plant from its initial state for ``duration`` seconds.

    :param voltage: a callable ``t -> (3,)`` volts, evaluated at each integration step's
        start time and held over the step, or a constant (3,) array, or a
        :class:`TimedInput` (asked once for every step's start time, e.g. a voltage
        profile). Clamped to the supply.
    :param external_torque: joint-side torque in N m, given like ``voltage`` (not clamped);
        None = zeros.
    :param rate: output samples per second; samples are taken at ``t = k / rate`` for
        ``k = 0 .. floor(duration * rate)``, each rounded to the nearest integration step
        when ``1 / (rate * integration_step)`` is not an integer; ``time`` holds the
        simulated time actually sampled (a multiple of the step). The run covers
        ``round(duration / integration_step)`` steps.
    :param progress: called with the simulated time every so many steps.
    :raises ValueError: for a non-positive duration or rate, or non-finite inputs.
    :raises ParameterError: for an invalid integration step.
    """
    step = validate_integration_step(integration_step)
    joints, plant = pack(params)
    _check_stable(joints, step)
    n_steps, sample_steps = _sample_steps(duration, rate, step)
    voltages = _voltage_table(voltage, n_steps, step, params.supply_voltage)
    torques = _torque_table(external_torque, n_steps, step)
    states, modes = _run(_initial_state(params), joints, plant.copy(), voltages, torques,
                         sample_steps, step, progress)
    return _trajectory(states, modes, sample_steps, step, joints, plant, torques,
                       hybrid.N_JOINTS)


def simulate_batch(plants: Sequence[PlantParams], voltage: ArrayLike, duration: float,
                   rate: float, integration_step: float = DEFAULT_INTEGRATION_STEP
                   ) -> list[Trajectory]:
    """Simulate several parameter sets at once (threads over the sets; e.g. studies).

    :param voltage: constant volts, shape (3,) for all sets or (len(plants), 3).
    :return: one :class:`Trajectory` per set, bit-identical to :func:`simulate` of that set.
    """
    step = validate_integration_step(integration_step)
    n_steps, sample_steps = _sample_steps(duration, rate, step)
    volts = np.broadcast_to(np.asarray(voltage, dtype=float), (len(plants), hybrid.N_JOINTS))
    tables = [pack(params) for params in plants]
    for joints, _ in tables:
        _check_stable(joints, step)
    x = np.array([_initial_state(params) for params in plants])
    joints = np.array([t[0] for t in tables])
    plant = np.array([t[1] for t in tables])
    modes = np.array([_settled_modes(x[b], joints[b], plant[b]) for b in range(len(plants))])
    voltages = np.array([_voltage_table(volts[b], n_steps, step, p.supply_voltage)
                         for b, p in enumerate(plants)])
    torques = np.zeros((len(plants), 1, hybrid.N_JOINTS))
    states, mode_log = integrator.run_batch(x, modes, voltages, torques, step, sample_steps,
                                            joints, plant.copy())
    return [_trajectory(states[b], mode_log[b], sample_steps, step, joints[b], plant[b],
                        torques[b], hybrid.N_JOINTS) for b in range(len(plants))]


def drive_tables(joint: JointParams, load_inertia: float) -> tuple[FloatArray, FloatArray]:
    """Return the packed tables of the single-drive test bench used by :func:`simulate_drive`.

    Joint 1 carries ``joint``'s motor, gearbox and friction and a load of inertia
    ``load_inertia`` with its centre of mass on the axis (and no mass). Joints 2 and 3 are
    inert (no mass, no friction, no torque: they stay stuck). No gravity, no limits.
    """
    if not (math.isfinite(load_inertia) and load_inertia >= 0.0):
        raise ParameterError('load_inertia', load_inertia, 'must be a finite number >= 0')
    if joint.gear_ratio ** 2 * joint.rotor_inertia + load_inertia <= 0.0:
        raise ParameterError('load_inertia', load_inertia,
                             'must be > 0 when the rotor inertia is 0')
    drive = pack_joint(joint)
    drive[MASS] = 0.0
    drive[COM] = 0.0
    drive[INERTIA] = load_inertia
    inert = np.zeros_like(drive)
    # Unit rotor, motor and static friction, no load: an inert joint held at rest.
    inert[[LENGTH, GEAR, ROTOR, INDUCTANCE, RESISTANCE, STATIC]] = 1.0
    inert[QMIN], inert[QMAX] = -math.inf, math.inf
    plant = np.zeros(N_PLANT_COLUMNS)
    plant[SUPPLY] = math.inf
    return np.array([drive, inert, inert]), plant


def simulate_drive(joint: JointParams, voltage: float | Callable[[float], float],
                   duration: float, rate: float, *, load_inertia: float = 0.0,
                   integration_step: float = DEFAULT_INTEGRATION_STEP) -> Trajectory:
    """Simulate one DC motor + gearbox + friction driving no link (the paper's Fig. 4).

    The drive starts at rest with zero current, joint-side inertia ``Kg^2 Im +
    load_inertia``, no gravity and no hard stops, and runs through the same fixed-step
    integrator as :func:`simulate`. Useful analytic values: stall torque ``Kg Km U / R``;
    break-away needs ``Kg Km U / R > Fs``; steady speed ``(U - R Fc/(Kg Km)) / (R b/(Kg Km)
    + Ke Kg)`` (1.464 rad/s at 10 V with Table 2).

    :param joint: the joint whose motor, gearbox and friction are used (e.g.
        ``PlantParams().hip``); its link mass, length and limits are ignored.
    :param voltage: volts, constant or a callable ``t -> volts`` held over each step; not
        clamped (no supply limit on this bench).
    :param duration: seconds; :param rate: samples per second (as for :func:`simulate`).
    :return: a :class:`Trajectory` whose per-joint arrays have shape (N, 1); plot
        ``motor_position`` (``theta_m = Kg q``) for Fig. 4.
    :raises ValueError, ParameterError: as :func:`simulate`, or for a bad ``load_inertia``.
    """
    step = validate_integration_step(integration_step)
    joints, plant = drive_tables(joint, load_inertia)
    _check_stable(joints, step)
    n_steps, sample_steps = _sample_steps(duration, rate, step)

    def three(t: float) -> FloatArray:
        return np.array((float(voltage(t) if callable(voltage) else voltage), 0.0, 0.0))

    voltages = _voltage_table(three if callable(voltage) else three(0.0), n_steps, step,
                              math.inf)
    torques = np.zeros((1, hybrid.N_JOINTS))
    states, modes = _run(np.zeros(hybrid.N_STATE), joints, plant, voltages, torques,
                         sample_steps, step, None)
    return _trajectory(states, modes, sample_steps, step, joints, plant, torques, 1)


def clamp_to_supply(voltage: ArrayLike, supply: float) -> tuple[FloatArray, BoolArray]:
    """Return the voltages the motors get and whether each was clamped to ``+-supply``.

    The one voltage rule of the twin, applied once per command: by :meth:`Simulator.advance`,
    :func:`simulate` (per row of its voltage table) and the twin's command hold (on receipt;
    the simulator then takes its result through :meth:`Simulator.apply`).

    :raises ValueError: unless ``voltage`` is three finite numbers.
    """
    return _clamp(voltage, supply)


__all__ = ['DEFAULT_INTEGRATION_STEP', 'PackedPlant', 'PlantSample', 'Simulator', 'TimedInput',
           'Trajectory', 'clamp_to_supply', 'pack_plant', 'passive_torque', 'plant_sample',
           'simulate', 'simulate_batch', 'simulate_drive', 'validate_integration_step']
