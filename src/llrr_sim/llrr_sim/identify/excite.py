"""The excitation to record: multisine joint motions inside the soft range, with stick phases.

:func:`design` builds, per joint, a position reference: a multisine (a Fourier series of
harmonics of ``1 / period`` inside ``band``, Schroeder phases, each joint on its own
harmonics so their effects separate) about the middle of the joint's soft range of motion
(the hard stops shrunk by ``rom_margin``), entered by a smooth blend from the initial pose;
then, joint by joint, slow ramps between holds: the joint sticks at each hold and breaks
away on each ramp at low voltage, which makes static friction observable. Amplitudes shrink
until the reference respects ``max_speed``. Low harmonics exercise gravity and friction,
high ones inertia; the speeds make back-EMF, the voltage steps of the 100 Hz profile the
motor circuit (resistance, inductance) visible in the currents.

The voltages come from a PD law with model feedforward (:func:`controller_voltage`) on the
nominal model, held over each command period and clipped to ``max_voltage``:
:func:`run_excitation` runs them closed loop on any plant (the tests' robots) or open loop
(the profile CSV, as ``llrr pub --profile`` plays it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import NDArray

from llrr_sim.identify.errors import IdentifyError
from llrr_sim.identify.options import BLEND, ExcitationSpec
from llrr_sim.identify.regressor import Smoothed, equation_errors
from llrr_sim.identify.stepping import StateStepper
from llrr_sim.identify.synthetic import Run
from llrr_sim.model.params import JOINT_NAMES, PlantParams

FloatArray = NDArray[np.float64]

#: Samples per electrical time constant ``L / R`` a recording must have, at least.
SAMPLES_PER_TIME_CONSTANT: Final = 2.0


def minimum_sample_rate(params: PlantParams, command_rate: float) -> float:
    """Return the lowest sample rate, Hz, at which a bag carries the excited dynamics.

    Every command step moves the currents with the motor's electrical time constant
    ``L / R`` (2.2 ms in Table 2): the samples must resolve it
    (:data:`SAMPLES_PER_TIME_CONSTANT` per constant), and see every command (``command_rate``).
    """
    fastest = min(j.inductance / j.resistance for j in params.joints)
    return max(command_rate, SAMPLES_PER_TIME_CONSTANT / fastest)


@dataclass(frozen=True)
class Excitation:
    """The reference, sampled at ``command_rate``: ``time`` (K,), ``position`` etc. (K, 3)."""

    time: FloatArray
    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    soft_range: FloatArray
    spec: ExcitationSpec


def soft_range(params: PlantParams, margin: float) -> FloatArray:
    """Return the (3, 2) soft range of motion: the hard stops shrunk by ``margin``."""
    table = np.array([(j.position_min + margin, j.position_max - margin)
                      for j in params.joints])
    if np.any(table[:, 0] >= table[:, 1]):
        raise IdentifyError(f'rom_margin {margin:g} rad leaves no soft range of motion')
    return table


def _multisine(spec: ExcitationSpec, t: FloatArray) -> tuple[FloatArray, FloatArray,
                                                           FloatArray]:
    """Unit-peak multisines (K, 3) and their first two time derivatives."""
    f0 = 1.0 / spec.period
    harmonics = np.arange(math.ceil(spec.band[0] / f0 - 1e-9),
                          math.floor(spec.band[1] / f0 + 1e-9) + 1)
    rng = np.random.default_rng(spec.seed)
    out = [np.zeros((len(t), 3)) for _ in range(3)]
    for j in range(3):
        lines = harmonics[j::3]
        if not len(lines):
            raise IdentifyError(f'band {spec.band} Hz holds too few harmonics of '
                                f'{f0:g} Hz for three joints')
        count = len(lines)
        # Schroeder phases (low crest factor), shifted per joint; amplitude ~ 1/f keeps
        # the speed spectrum flat.
        phases = -np.pi * np.arange(count) * (np.arange(count) + 1) / count \
            + rng.uniform(0, 2 * np.pi)
        weights = 1.0 / lines
        omega = 2 * np.pi * f0 * lines
        arg = np.outer(t, omega) + phases
        value = np.cos(arg) @ weights
        peak = np.max(np.abs(value)) if len(t) else 1.0
        out[0][:, j] = value / peak
        out[1][:, j] = -(np.sin(arg) * omega) @ weights / peak
        out[2][:, j] = -(np.cos(arg) * omega ** 2) @ weights / peak
    return out[0], out[1], out[2]


def _smoothstep(x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    x = np.clip(x, 0.0, 1.0)
    return (x * x * x * (10 - 15 * x + 6 * x * x), 30 * x * x * (1 - x) ** 2,
            60 * x * (1 - x) * (1 - 2 * x))


def design(params: PlantParams, spec: ExcitationSpec | None = None) -> Excitation:
    """Design the reference for a robot with (nominal) ``params`` (module docstring)."""
    spec = spec or ExcitationSpec()
    rom = soft_range(params, spec.rom_margin)
    dt = 1.0 / spec.command_rate
    t = np.arange(round(spec.duration * spec.command_rate) + 1, dtype=np.float64) * dt
    sine_end = BLEND + (spec.duration - BLEND) * (1.0 - spec.stick_fraction)
    start = np.clip([j.initial_position for j in params.joints], rom[:, 0], rom[:, 1])
    # Towards the middle of the range from the (hanging) start: far from it the hip would
    # need most of the supply to hold the leg up.
    centre = start + spec.centre_bias * (rom.mean(axis=1) - start)
    shape, shape_d, shape_dd = _multisine(spec, t)
    amplitude = np.minimum(spec.amplitude_fraction * (rom[:, 1] - rom[:, 0]),
                           0.9 * np.minimum(centre - rom[:, 0], rom[:, 1] - centre))
    amplitude = np.minimum(amplitude, 0.95 * spec.max_speed / np.max(np.abs(shape_d), axis=0))
    blend, blend_d, blend_dd = (v[:, None] for v in _smoothstep(t / BLEND))
    blend_d, blend_dd = blend_d / BLEND, blend_dd / BLEND ** 2
    motion = centre + amplitude * shape
    q = start + blend * (motion - start)
    qd = blend_d * (motion - start) + blend * amplitude * shape_d
    qdd = blend_dd * (motion - start) + 2 * blend_d * amplitude * shape_d \
        + blend * amplitude * shape_dd
    late = t >= sine_end
    q[late], qd[late], qdd[late] = _stick_phase(t[late] - sine_end, q[~late][-1], rom, spec)
    return Excitation(t, q, qd, qdd, rom, spec)


def _stick_phase(t: FloatArray, hold: FloatArray, rom: FloatArray, spec: ExcitationSpec
                 ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Joint by joint: hold, ramp slowly away, hold, ramp back; the others held."""
    q = np.tile(hold, (len(t), 1))
    qd = np.zeros_like(q)
    slot = (t[-1] if len(t) else 0.0) / 3.0
    for j in range(3):
        span = 0.25 * spec.ramp_speed * slot  # two ramps fill half the slot at ramp_speed
        direction = 1.0 if hold[j] + span <= rom[j, 1] else -1.0
        local = t - j * slot
        ramp = slot / 4.0
        up = (local >= ramp) & (local < 2 * ramp)
        top = (local >= 2 * ramp) & (local < 3 * ramp)
        down = (local >= 3 * ramp) & (local < 4 * ramp)
        q[up, j] += direction * span * (local[up] - ramp) / ramp
        q[top, j] += direction * span
        q[down, j] += direction * span * (1.0 - (local[down] - 3 * ramp) / ramp)
        qd[up, j] = direction * span / ramp
        qd[down, j] = -direction * span / ramp
    return q, qd, np.zeros_like(q)


def feedforward(params: PlantParams, q: FloatArray, qd: FloatArray, qdd: FloatArray
                ) -> FloatArray:
    """Voltages (K, 3) that drive the model along ``q`` (the motor equation, L neglected)."""
    zeros = np.zeros_like(q)
    reference = Smoothed(q, qd, qdd, zeros, zeros, zeros)
    errors = equation_errors(params, reference)
    # With i = 0 and U = 0 the joint error is the torque the motor must give, the motor
    # error -Ke Kg qd: U = R tau / (Kg Km) + Ke Kg qd.
    gear = np.array([j.gear_ratio for j in params.joints])
    km = np.array([j.torque_constant for j in params.joints])
    resistance = np.array([j.resistance for j in params.joints])
    volts: FloatArray = resistance * errors[:, :3] / (gear * km) - errors[:, 3:]
    return volts


@dataclass(frozen=True)
class Gains:
    """PD gains of the excitation's tracking law, V/rad and V s/rad."""

    position: float = 40.0
    velocity: float = 1.0


def controller_voltage(reference: tuple[FloatArray, FloatArray, FloatArray],
                       state: FloatArray, gains: Gains, limit: float) -> FloatArray:
    """``clip(U_ff + Kp (q_ref - q) + Kd (qd_ref - qd))`` for one command period."""
    q_ref, qd_ref, u_ff = reference
    volts: FloatArray = np.clip(u_ff + gains.position * (q_ref - state[0:3])
                                + gains.velocity * (qd_ref - state[3:6]), -limit, limit)
    return volts


def run_excitation(plant: PlantParams, nominal: PlantParams, excitation: Excitation, *,
                   rate: float, step: float, closed_loop: bool = True,
                   changes: Sequence[tuple[float, PlantParams]] = (),
                   gains: Gains = Gains()) -> Run:
    """Run the excitation on ``plant`` (the truth), sampled at ``rate``.

    Closed loop the PD law sees ``plant``'s state every command period; open loop it saw the
    ``nominal`` model's (the voltages of :func:`profile`). ``changes``: from each time on,
    those parameters apply (state kept).
    """
    spec = excitation.spec
    per_command = round(1.0 / (spec.command_rate * step))
    per_sample = round(1.0 / (rate * step))
    if per_command % per_sample:
        raise IdentifyError('the command period must be a whole number of sample periods')
    u_ff = feedforward(nominal, excitation.position, excitation.velocity,
                       excitation.acceleration)
    truth = StateStepper(plant, step)
    model = StateStepper(nominal, step)
    x0 = np.zeros(9)
    x0[0:3] = [j.initial_position for j in plant.joints]
    for stepper in (truth, model):
        stepper.set_state(x0[0:3], x0[3:6], x0[6:9])
    pending = sorted(changes, key=lambda c: c[0])
    samples = per_command // per_sample
    states, volts = [truth.state], []
    for k in range(len(excitation.time) - 1):
        if pending and excitation.time[k] >= pending[0][0] - 1e-12:
            state = truth.state
            truth = StateStepper(pending.pop(0)[1], step)
            truth.set_state(state[0:3], state[3:6], state[6:9])
        seen = truth.state if closed_loop else model.state
        u = controller_voltage((excitation.position[k], excitation.velocity[k], u_ff[k]),
                               seen, gains, spec.max_voltage)
        if not closed_loop:
            model.advance(u, per_command)
        states.extend(truth.run(u, per_command, per_sample))
        volts.extend([u] * samples)
    volts.append(volts[-1])
    time = (np.arange(len(states)) * per_sample).astype(np.float64) * step
    gear = np.array([j.gear_ratio for j in plant.joints])
    return Run(time, np.array(states), np.array(volts), gear)


def profile(nominal: PlantParams, excitation: Excitation, step: float) -> FloatArray:
    """Return the open-loop voltage profile (K, 4): ``time, hip, knee, ankle`` rows."""
    run = run_excitation(nominal, nominal, excitation, rate=excitation.spec.command_rate,
                         step=step, closed_loop=False)
    rows: FloatArray = np.column_stack((run.time[:-1], run.voltage[:-1]))
    return rows


def check_motion(run: Run, excitation: Excitation) -> list[str]:
    """Return what the run did outside the limits (soft range, speed), as sentences."""
    problems = []
    rom = excitation.soft_range
    for j, joint in enumerate(JOINT_NAMES):
        low, high = run.state[:, j].min(), run.state[:, j].max()
        if low < rom[j, 0] or high > rom[j, 1]:
            problems.append(f'{joint} reaches [{low:.3f}, {high:.3f}] rad, outside the soft '
                            f'range [{rom[j, 0]:.3f}, {rom[j, 1]:.3f}]')
        speed = np.abs(run.state[:, 3 + j]).max()
        if speed > excitation.spec.max_speed:
            problems.append(f'{joint} reaches {speed:.2f} rad/s > max_speed '
                            f'{excitation.spec.max_speed:g}')
    return problems


def write_profile(path: Path | str, rows: FloatArray) -> None:
    """Write the ``time,hip,knee,ankle`` CSV of ``llrr-simulate --profile``."""
    header = 'time,' + ','.join(JOINT_NAMES)
    np.savetxt(path, rows, delimiter=',', header=header, comments='', fmt='%.6f')
