#!/usr/bin/env python3
"""Regenerate the paper's Fig. 4 and Fig. 5 under docs/; print the numbers docs/figures.md quotes.

    python scripts/reproduce_figures.py [--docs DIR]

Fig. 4: one motor + gearbox + friction driving no link (:func:`simulate_drive`) at 10, 5
and 3 V, against the exact solution of the same linear ODE after break-away
(:func:`drive_response`, derived here independently of the model's integrator).
Fig. 5: the full plant from rest at q = 0 (config/llrr.yaml + config/paper_fig5.yaml, hard
stops off), 10 V on the hip motor only, with gravity and without. The holding torques the
knee and ankle would need to stay at zero are measured by running the model once more with
their static friction raised out of reach (:data:`UNREACHABLE_FRICTION`): the model then
reports, as their bearing torque, exactly the torque that holds them. The model's reference
solver (adaptive, event-located) runs Fig. 5 too, as a check of the fixed-step integrator.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from llrr_sim.loader import load_plant
from llrr_sim.model.params import JOINT_NAMES, JointParams, PlantParams
from llrr_sim.model.reference import reference_simulate
from llrr_sim.model.simulator import Simulator, simulate_drive
from llrr_sim.simulate.plot import save_png, trajectory_figure

ROOT = Path(__file__).resolve().parents[1]
FIG5_FILES = (ROOT / 'config' / 'llrr.yaml', ROOT / 'config' / 'paper_fig5.yaml')
FIG4_VOLTAGES = (10.0, 5.0, 3.0)
# The start-up transient lasts a few milliseconds: the figure uses a 0.1 ms step sampled at
# every step; the configured step is checked against the exact solution too.
FIG4_STEP = 1.0e-4
FIG4_RATE = 1.0 / FIG4_STEP
FIG4_ZOOM = 0.03  # s shown in the start-up column
FIG5_VOLTS = (10.0, 0.0, 0.0)
FIG5_RATE = 1000.0
DURATION = 2.0
NO_GRAVITY = (0.0, 0.0, 0.0)
UNREACHABLE_FRICTION = 1.0e4  # N m: no torque in these runs comes near it


def steady_speed(joint: JointParams, volts: float) -> float:
    """Return the steady joint speed of an unloaded drive at ``volts``, rad/s.

    From ``Kg Km i = Fc + b w`` and ``U = R i + Ke Kg w``.
    """
    torque_per_amp = joint.gear_ratio * joint.torque_constant
    return ((volts - joint.resistance * joint.coulomb_friction / torque_per_amp)
            / (joint.resistance * joint.viscous_friction / torque_per_amp
               + joint.back_emf_constant * joint.gear_ratio))


def drive_response(joint: JointParams, volts: float, times: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the exact joint speed, joint angle and current of an unloaded drive from rest.

    Until break-away the rotor is held and ``i = U/R (1 - exp(-R t/L))``; it breaks away
    when ``Kg Km i`` reaches ``Fs``; from then on ``x = (w, i)`` obeys the linear ODE
    ``J w' = Kg Km i - Fc - b w``, ``L i' = U - R i - Ke Kg w`` (``J = Kg^2 Im``), solved with
    the eigen-decomposition of its matrix. Valid while the speed stays positive (checked).
    """
    gear, resistance, inductance = joint.gear_ratio, joint.resistance, joint.inductance
    torque_per_amp = gear * joint.torque_constant
    inertia = gear ** 2 * joint.rotor_inertia
    breakaway = -inductance / resistance * np.log(
        1.0 - joint.static_friction * resistance / (torque_per_amp * volts))
    system = np.array([[-joint.viscous_friction / inertia, torque_per_amp / inertia],
                       [-joint.back_emf_constant * gear / inductance, -resistance / inductance]])
    forcing = np.array([-joint.coulomb_friction / inertia, volts / inductance])
    steady = -np.linalg.solve(system, forcing)
    start = np.array([0.0, joint.static_friction / torque_per_amp]) - steady
    # expm(A t) = V exp(diag(lambda) t) V^-1, and its integral, at every sample at once.
    rates, modes = np.linalg.eig(system)
    weights = np.linalg.solve(modes, start)
    elapsed = np.maximum(times - breakaway, 0.0)[:, None]
    moving = times > breakaway
    state = steady + ((np.exp(rates * elapsed) * weights) @ modes.T).real
    speed = np.where(moving, state[:, 0], 0.0)
    held_current = volts / resistance * (1.0 - np.exp(-resistance / inductance * times))
    current = np.where(moving, state[:, 1], held_current)
    angle = steady[0] * elapsed[:, 0] + (
        ((np.exp(rates * elapsed) - 1.0) / rates * weights) @ modes.T)[:, 0].real
    if np.any(speed[times > breakaway] <= 0.0):
        raise ArithmeticError('the drive stops again: the linear solution does not apply')
    return speed, angle, current


@dataclasses.dataclass(frozen=True)
class SampledRun:
    """Outputs of a run sampled through :class:`Simulator`, arrays (N, 3) except ``time``."""

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    current: np.ndarray
    friction_torque: np.ndarray
    stuck: np.ndarray


def sampled_run(params: PlantParams, integration_step: float, volts: Sequence[float],
                duration: float, rate: float) -> SampledRun:
    """Run ``params`` from their initial state holding ``volts``; sample at ``rate``."""
    simulator = Simulator(params, integration_step)
    steps_per_sample = round(1.0 / (rate * integration_step))
    if steps_per_sample < 1 or abs(steps_per_sample * rate * integration_step - 1.0) > 1e-9:
        raise ValueError(f'a {rate:g} Hz sample rate is not a whole number of '
                         f'{integration_step:g} s steps')
    samples = [simulator.sample()]
    for _ in range(round(duration * rate)):
        simulator.advance(volts, steps_per_sample)
        samples.append(simulator.sample())
    return SampledRun(**{field.name: np.array([getattr(s, field.name) for s in samples])
                         for field in dataclasses.fields(SampledRun)})


def with_friction(params: PlantParams, joints: Sequence[str], static: float) -> PlantParams:
    """Return ``params`` with the static friction of ``joints`` set to ``static``."""
    return dataclasses.replace(params, **{
        name: dataclasses.replace(getattr(params, name), static_friction=static)
        for name in joints})


def fig4(docs: Path) -> dict[float, dict[str, float]]:
    """Draw docs/fig4_motor.png; return per voltage the simulated and analytic numbers."""
    joint = PlantParams().hip
    configured_step = load_plant(FIG5_FILES[:1]).integration_step
    figure = Figure(figsize=(11.0, 8.5), layout='constrained')
    axes = figure.subplots(3, 2, sharex='col')
    numbers: dict[float, dict[str, float]] = {}
    for volts, colour in zip(FIG4_VOLTAGES, ('tab:red', 'tab:blue', 'tab:green'), strict=True):
        run = simulate_drive(joint, volts, DURATION, FIG4_RATE, integration_step=FIG4_STEP)
        coarse = simulate_drive(joint, volts, DURATION, 1.0 / configured_step,
                                integration_step=configured_step)
        coarse_speed = drive_response(joint, volts, coarse.time)[0]
        time = run.time
        speed, angle, current = drive_response(joint, volts, time)
        simulated = (run.velocity[:, 0], run.motor_position[:, 0], run.current[:, 0])
        exact = (speed, joint.gear_ratio * angle, current)
        for column, shown in enumerate((time <= FIG4_ZOOM, slice(None))):
            for row in range(3):
                ax = axes[row, column]
                ax.plot(time[shown], simulated[row][shown], color=colour, label=f'U = {volts:g} V')
                ax.plot(time[shown], exact[row][shown], color='black', linewidth=0.8,
                        linestyle=(0, (4, 4)),
                        label='exact linear solution' if volts == FIG4_VOLTAGES[0] else None)
            axes[0, column].axhline(steady_speed(joint, volts), color=colour, linewidth=0.8,
                                    linestyle=':')
        numbers[volts] = {
            'steady_speed_analytic': steady_speed(joint, volts),
            'steady_speed_simulated': float(run.velocity[-1, 0]),
            'peak_speed': float(run.velocity[:, 0].max()),
            'peak_speed_time': float(time[np.argmax(run.velocity[:, 0])]),
            'peak_current': float(run.current[:, 0].max()),
            'steady_current': float(run.current[-1, 0]),
            'motor_angle_end': float(run.motor_position[-1, 0]),
            'max_speed_error': float(np.abs(run.velocity[:, 0] - speed).max()),
            'max_current_error': float(np.abs(run.current[:, 0] - current).max()),
            'max_motor_angle_error': float(np.abs(simulated[1] - exact[1]).max()),
            'max_speed_error_configured_step': float(
                np.abs(coarse.velocity[:, 0] - coarse_speed).max()),
        }
    for column, span in enumerate((f'start-up, first {1e3 * FIG4_ZOOM:g} ms', 'whole run')):
        axes[0, column].set_title(span)
        axes[0, column].set_ylabel('joint speed dq/dt [rad/s]')
        axes[1, column].set_ylabel('motor angle theta_m = Kg q [rad]')
        axes[2, column].set_ylabel('motor current i [A]')
        axes[2, column].set_xlabel('time t [s]')
        for ax in axes[:, column]:
            ax.grid(True, alpha=0.3)
    axes[0, 1].legend(loc='center right')
    figure.suptitle('Fig. 4: DC motor + gearbox (Kg = 19) + friction, no link load, voltage '
                    'step at t = 0\n(dotted: analytic steady speed)')
    save_png(figure, docs / 'fig4_motor.png')
    return numbers


def fig5(docs: Path, gravity: bool) -> dict[str, object]:
    """Draw docs/fig5_gravity_<on|off>.png; return the numbers of the run and the demands."""
    params = load_plant(FIG5_FILES).params
    if not gravity:
        params = dataclasses.replace(params, gravity=NO_GRAVITY)
    step = load_plant(FIG5_FILES).integration_step
    run = sampled_run(params, step, FIG5_VOLTS, DURATION, FIG5_RATE)
    held_outer = sampled_run(with_friction(params, ('knee', 'ankle'), UNREACHABLE_FRICTION),
                             step, FIG5_VOLTS, DURATION, FIG5_RATE)
    held_all = sampled_run(with_friction(params, JOINT_NAMES, UNREACHABLE_FRICTION),
                           step, FIG5_VOLTS, DURATION, FIG5_RATE)

    reference = reference_simulate(params, np.array(FIG5_VOLTS), DURATION, FIG5_RATE)

    label = 'on' if gravity else 'off'
    figure = trajectory_figure(
        run, f'Fig. 5: 10 V on the hip motor only, from rest at q = 0, gravity {label}',
        quantities=('position', 'velocity', 'current', 'friction_torque'))
    static = params.knee.static_friction
    for sign in (1.0, -1.0):
        figure.axes[-1].axhline(sign * static, color='grey', linewidth=0.8, linestyle='--',
                                label=f'static friction +-Fs = {static:g} N m'
                                if sign > 0 else None)
    figure.axes[-1].legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), fontsize='small')
    figure.set_figwidth(9.5)  # room for the legend beside the last panel
    save_png(figure, docs / f'fig5_gravity_{label}.png')

    moved = np.any(run.position != 0.0, axis=0)
    first_motion = [float(run.time[np.argmax(run.position[:, j] != 0.0)]) if moved[j] else None
                    for j in range(3)]
    return {
        'max_position_difference_to_reference': np.abs(
            run.position - reference.position).max(axis=0).tolist(),
        'holding_all_t0': held_all.friction_torque[0].tolist(),
        'holding_all_end': held_all.friction_torque[-1].tolist(),
        'outer_demand_peak': np.abs(held_outer.friction_torque).max(axis=0).tolist(),
        'outer_demand_peak_time': held_outer.time[
            np.abs(held_outer.friction_torque).argmax(axis=0)].tolist(),
        'first_motion_time': first_motion,
        'final_position': run.position[-1].tolist(),
        'extreme_position': run.position[np.abs(run.position).argmax(axis=0), range(3)].tolist(),
        'holding_peak_while_stuck': np.where(run.stuck, np.abs(run.friction_torque), 0.0
                                             ).max(axis=0).tolist(),
        'stuck_at_end': run.stuck[-1].tolist(),
        'last_slip_time': [float(run.time[~run.stuck[:, j]].max()) if moved[j] else None
                           for j in range(3)],
    }


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--docs', type=Path, default=ROOT / 'docs', help='output folder')
    args = parser.parse_args(argv)
    args.docs.mkdir(parents=True, exist_ok=True)
    np.set_printoptions(precision=4, suppress=True)
    for volts, numbers in fig4(args.docs).items():
        print(f'Fig. 4, U = {volts:g} V:',
              ', '.join(f'{name} {value:.6g}' for name, value in numbers.items()))
    for gravity in (True, False):
        for name, value in fig5(args.docs, gravity).items():
            print(f'Fig. 5, gravity {"on" if gravity else "off"}: {name} {value}')


if __name__ == '__main__':
    main()
