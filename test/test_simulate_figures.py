import dataclasses
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from llrr_sim.model.params import PlantParams
from llrr_sim.model.simulator import simulate_drive

SCRIPT = Path(__file__).resolve().parents[1] / 'scripts' / 'reproduce_figures.py'
_spec = importlib.util.spec_from_file_location('reproduce_figures', SCRIPT)
figures = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(figures)

HIP = PlantParams().hip
STEP = 0.001  # config/llrr.yaml
G = 9.81
# Gravity torques of eq. (17) at q = 0 with Table 2: the holding torques of a resting leg.
HOLDING_AT_ZERO = (G * (3.2 * 0.2 + 3.1 * (0.4 + 0.24) + 0.25 * (0.4 + 0.48 + 0.165)),
                   G * (3.1 * 0.24 + 0.25 * (0.48 + 0.165)), G * 0.25 * 0.165)


def test_the_steady_speed_formula_gives_the_briefs_value():
    assert figures.steady_speed(HIP, 10.0) == pytest.approx(1.464, abs=5e-4)


@pytest.mark.parametrize('volts', [10.0, 5.0, 3.0])
def test_the_exact_drive_solution_is_consistent(volts):
    times = np.linspace(0.0, 0.2, 200001)
    speed, angle, current = figures.drive_response(HIP, volts, times)
    assert speed[-1] == pytest.approx(figures.steady_speed(HIP, volts), rel=1e-12)
    torque_per_amp = HIP.gear_ratio * HIP.torque_constant
    steady_current = (HIP.coulomb_friction + HIP.viscous_friction * speed[-1]) / torque_per_amp
    assert current[-1] == pytest.approx(steady_current, rel=1e-12)
    # Central differences; the acceleration jumps at break-away, hence the tolerance.
    np.testing.assert_allclose(np.gradient(angle, times), speed, atol=1e-5)
    # Held until Kg Km i reaches Fs, which takes less than 1 ms even at 3 V.
    first = np.argmax(speed > 0.0)
    assert 0.0 < times[first] < 1e-3
    assert torque_per_amp * current[first - 1] < HIP.static_friction
    assert torque_per_amp * current[first] >= HIP.static_friction


@pytest.mark.parametrize('volts', [10.0, 5.0, 3.0])
def test_fig4_simulation_matches_the_exact_solution_at_the_configured_step(volts):
    run = simulate_drive(HIP, volts, 0.2, 1.0 / STEP, integration_step=STEP)
    speed, angle, current = figures.drive_response(HIP, volts, run.time)
    # The fastest transient of the model (the bare rotor: 644 rad/s, L/R = 2.2 ms). At 10 V
    # measured 1.8e-3 rad/s (0.1 % of the peak speed), 6.9e-3 A, 6.3e-5 rad of motor angle;
    # a 4th-order method's errors shrink as h^4 (16x less at 0.5 ms).
    assert np.abs(run.velocity[:, 0] - speed).max() < 3e-3 * volts / 10.0
    assert np.abs(run.current[:, 0] - current).max() < 1e-2 * volts / 10.0
    assert run.velocity[-1, 0] == pytest.approx(figures.steady_speed(HIP, volts), rel=1e-9)
    np.testing.assert_allclose(run.motor_position[:, 0], HIP.gear_ratio * angle, atol=1.2e-4)


def fig5_params(gravity):
    params = figures.load_plant(figures.FIG5_FILES).params
    return params if gravity else dataclasses.replace(params, gravity=figures.NO_GRAVITY)


def test_fig5_holding_torques_at_rest_are_the_gravity_torques_minus_the_motor():
    held = figures.with_friction(fig5_params(True), ('hip', 'knee', 'ankle'),
                                 figures.UNREACHABLE_FRICTION)
    run = figures.sampled_run(held, STEP, figures.FIG5_VOLTS, 0.05, 1000.0)
    np.testing.assert_array_equal(run.position, 0.0)
    np.testing.assert_allclose(run.friction_torque[0], HOLDING_AT_ZERO, rtol=1e-12)
    stall_torque = HIP.gear_ratio * HIP.torque_constant * 10.0 / HIP.resistance  # 12.67 N m
    np.testing.assert_allclose(run.friction_torque[-1],
                               np.subtract(HOLDING_AT_ZERO, (stall_torque, 0, 0)), rtol=1e-9)
    assert HOLDING_AT_ZERO[0] - stall_torque > HIP.static_friction  # the hip cannot be held
    assert HOLDING_AT_ZERO[1] > HIP.static_friction > HOLDING_AT_ZERO[2]


@pytest.mark.parametrize('gravity', [True, False])
def test_fig5_the_knee_leaves_zero_and_the_ankle_stays_exactly_there(gravity):
    run = figures.sampled_run(fig5_params(gravity), STEP, figures.FIG5_VOLTS, 0.05, 1000.0)
    assert run.position[-1, 1] < -0.01  # the knee lags behind the hip (gravity on: falls)
    np.testing.assert_array_equal(run.position[:, 2], 0.0)
    assert run.stuck[1:, 2].all()


def test_fig5_without_gravity_the_hip_drags_the_knee_beyond_static_friction():
    held = figures.with_friction(fig5_params(False), ('knee', 'ankle'),
                                 figures.UNREACHABLE_FRICTION)
    run = figures.sampled_run(held, STEP, figures.FIG5_VOLTS, 0.05, 1000.0)
    knee_demand, ankle_demand = np.abs(run.friction_torque[:, 1:]).max(axis=0)
    assert knee_demand > 4.0 * HIP.static_friction
    assert ankle_demand < 0.5 * HIP.static_friction
