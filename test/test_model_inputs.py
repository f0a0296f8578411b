"""The applied joint torques: external torque input, passive moments, explicit link inertia."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from model_helpers import numpy_passive, patient_like_passive

from llrr_sim.model import integrator
from llrr_sim.model.params import PlantParams, rod_inertia
from llrr_sim.model.reference import reference_simulate
from llrr_sim.model.simulator import (
    Simulator,
    Trajectory,
    drive_tables,
    passive_torque,
    simulate,
)

FIELDS = ('position', 'velocity', 'current', 'effort', 'stuck', 'at_limit')
VOLTS = (8.0, -6.0, 3.0)


def _equal(a: Trajectory, b: Trajectory) -> bool:
    return all(np.array_equal(getattr(a, name), getattr(b, name)) for name in FIELDS)


def test_kernel_passive_moments_equal_the_numpy_formula() -> None:
    passive = patient_like_passive()
    params = PlantParams(passive=passive)
    rng = np.random.default_rng(4)
    low = np.array([j.position_min for j in params.joints])
    high = np.array([j.position_max for j in params.joints])
    for _ in range(300):
        q, qd = rng.uniform(low, high), rng.uniform(-4.0, 4.0, 3)
        expected = numpy_passive(passive, q, qd)
        np.testing.assert_allclose(passive_torque(params, q, qd), expected, rtol=1e-13,
                                   atol=1e-13)
    # The spastic parts: nothing below the thresholds, gain times the excess above.
    spastic = PlantParams(passive=dataclasses.replace(
        passive, offset=(0.0,) * 3, scale=((0.0,) * 4,) * 3, damping=(0.0,) * 3))
    assert passive_torque(spastic, np.zeros(3), (0.49, -0.59, 0.3)).tolist() == [0.0] * 3
    # Hip: -g+ (1.5 - v+) = -2 (1.5 - 0.5); knee: g- (1.8 - v-) = 1.5 (1.8 - 0.6).
    np.testing.assert_allclose(passive_torque(spastic, np.zeros(3), (1.5, -1.8, 0.0)),
                               (-2.0, 1.8, 0.0), rtol=1e-15)


def test_everything_disabled_is_bit_for_bit_the_plain_plant() -> None:
    """Disabled passive moments (whatever their numbers), zero torque, rod inertia given."""
    base = PlantParams()
    plain = simulate(base, VOLTS, 1.0, 1000)
    off = dataclasses.replace(base, passive=dataclasses.replace(patient_like_passive(),
                                                                enabled=False))
    assert _equal(plain, simulate(off, VOLTS, 1.0, 1000))
    assert _equal(plain, simulate(base, VOLTS, 1.0, 1000, external_torque=(0.0, 0.0, 0.0)))
    assert _equal(plain, simulate(base, VOLTS, 1.0, 1000, external_torque=lambda t: np.zeros(3)))
    rods = [dataclasses.replace(joint, inertia=rod_inertia(joint.mass, joint.length))
            for joint in base.joints]
    explicit = dataclasses.replace(base, hip=rods[0], knee=rods[1], ankle=rods[2])
    assert _equal(plain, simulate(explicit, VOLTS, 1.0, 1000))
    assert not plain.passive_torque.any() and not plain.external_torque.any()
    sim = Simulator(off)
    for _ in range(10):
        sim.advance(VOLTS, 100, external_torque=None)
    assert np.array_equal(sim.sample().position, plain.position[-1])
    # And a real inertia, passive set or torque changes the motion.
    heavier = dataclasses.replace(base, knee=dataclasses.replace(base.knee, inertia=0.2))
    assert not np.array_equal(simulate(heavier, VOLTS, 1.0, 1000).position, plain.position)


@pytest.mark.parametrize('external', [0.5, -0.3])
def test_constant_external_torque_shifts_the_drive_speed_analytically(external: float) -> None:
    """Steady state Kg Km i + tau_e = Fc + b w with i = (U - Ke Kg w) / R."""
    joint = PlantParams().hip
    joints, plant = drive_tables(joint, 0.0)
    volts, steps = 10.0, 3000
    x = np.zeros(9)
    modes = np.array((1, 0, 0), dtype=np.int64)
    torques = np.array(((external, 0.0, 0.0),))
    states, _, _ = integrator.run(x, modes, np.tile((volts, 0.0, 0.0), (steps, 1)), torques,
                                  1e-3, np.array((steps,)), joints, plant.copy())
    kt = joint.gear_ratio * joint.torque_constant
    r = joint.resistance
    speed = ((volts - r * (joint.coulomb_friction - external) / kt)
             / (r * joint.viscous_friction / kt + joint.back_emf_constant * joint.gear_ratio))
    assert states[-1, 3] == pytest.approx(speed, rel=1e-9)
    without = (volts - r * joint.coulomb_friction / kt) / (
        r * joint.viscous_friction / kt + joint.back_emf_constant * joint.gear_ratio)
    assert abs(speed - without) > 0.01  # the shift is real: 0.5 N m moves it by 0.04 rad/s


def test_external_torque_is_held_and_breaks_a_stuck_joint_away() -> None:
    params = PlantParams(gravity=(0.0, 0.0, 0.0))
    sim = Simulator(params)
    start = sim.sample().position
    assert sim.sample().stuck.all()
    sim.advance((0.0, 0.0, 0.0), 200, external_torque=(0.5, 0.0, -0.4))  # below Fs = 0.9
    sample = sim.sample()
    assert sample.stuck.all() and np.array_equal(sample.position, start)
    assert sample.external_torque.tolist() == [0.5, 0.0, -0.4]
    # The hip's holding torque takes the external one exactly.
    np.testing.assert_allclose(sample.friction_torque[[0, 2]], (-0.5, 0.4), atol=1e-12)
    sim.advance((0.0, 0.0, 0.0), 1, external_torque=(2.0, 0.0, 0.0))
    sample = sim.sample()
    assert not sample.stuck[0] and sample.velocity[0] > 0.0
    sim.set_params(params)
    assert sim.sample().external_torque.tolist() == [2.0, 0.0, 0.0]  # still held
    sim.advance((0.0, 0.0, 0.0), 1)
    assert sim.sample().external_torque.tolist() == [0.0, 0.0, 0.0]
    sim.advance((0.0, 0.0, 0.0), 1, external_torque=(0.5, 0.0, 0.0))
    sim.reset()
    assert sim.sample().external_torque.tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match='external torques must be finite'):
        sim.advance((0.0, 0.0, 0.0), external_torque=(np.inf, 0.0, 0.0))
    with pytest.raises(ValueError, match=r'shape \(3,\)'):
        sim.advance((0.0, 0.0, 0.0), external_torque=(1.0, 2.0))


def test_external_torque_callable_is_held_per_step_and_reported() -> None:
    params = PlantParams()
    def push(t: float) -> tuple[float, float, float]:
        return (5.0 * (t >= 0.1), 0.0, 0.0)
    pushed = simulate(params, (0.0, 0.0, 0.0), 0.3, 100, external_torque=push)
    still = simulate(params, (0.0, 0.0, 0.0), 0.3, 100)
    assert np.array_equal(pushed.position[:11], still.position[:11])
    assert not np.array_equal(pushed.position[12:], still.position[12:])
    # Sample k (t = k/100) reports the torque held over the step that ended there.
    assert pushed.external_torque[:, 0].tolist() == [0.0] * 11 + [5.0] * 20
    sim = Simulator(params)
    for k in range(300):
        sim.advance((0.0, 0.0, 0.0), 1, external_torque=push(k * 1e-3))
    assert np.array_equal(sim.sample().position, pushed.position[-1])


def test_fixed_step_matches_the_reference_with_patient_like_passive_moments() -> None:
    params = PlantParams(passive=patient_like_passive())
    external = (1.5, -0.8, 0.2)
    fixed = simulate(params, VOLTS, 2.0, 1000, external_torque=external)
    reference = reference_simulate(params, VOLTS, 2.0, 1000, external_torque=external)
    assert np.ptp(fixed.position, axis=0).min() > 0.05  # every joint moves
    assert len(reference.events) > 0
    assert np.abs(fixed.position - reference.position).max() <= 1e-5
    near_event = np.zeros(len(fixed.time), dtype=bool)
    for t_event, _ in reference.events:
        near_event |= np.abs(fixed.time - t_event) <= 2.5e-3
    assert np.array_equal(fixed.stuck[~near_event], reference.stuck[~near_event])
    np.testing.assert_allclose(
        fixed.passive_torque,
        [numpy_passive(params.passive, q, qd)
         for q, qd in zip(fixed.position, fixed.velocity, strict=True)], rtol=1e-12, atol=1e-12)


def test_motor_side_outputs_follow_from_the_state_in_runs_and_samples() -> None:
    """effort = Kg Km i, motor position and velocity = Kg q, Kg qd: per joint, with a gear
    and a motor of its own, in :func:`simulate` as in a :class:`Simulator` sample."""
    base = PlantParams()
    params = dataclasses.replace(base, **{
        name: dataclasses.replace(joint, gear_ratio=gear, torque_constant=km)
        for name, joint, gear, km in zip(('hip', 'knee', 'ankle'), base.joints,
                                         (19.0, 23.0, 11.0), (0.08, 0.05, 0.11), strict=True)})
    gear = np.array([j.gear_ratio for j in params.joints])
    km = np.array([j.torque_constant for j in params.joints])
    run = simulate(params, VOLTS, 0.5, 1000, external_torque=(0.4, -0.3, 0.2))
    sim = Simulator(params)
    sim.advance(VOLTS, 250, external_torque=(0.4, -0.3, 0.2))
    sample = sim.sample()
    for out in (run, sample):
        assert np.abs(np.reshape(out.current, (-1, 3))[-1]).min() > 0.01  # every motor is on
        np.testing.assert_allclose(out.effort, gear * km * out.current, rtol=1e-15)
        np.testing.assert_allclose(out.motor_position, gear * out.position, rtol=1e-15)
        np.testing.assert_allclose(out.motor_velocity, gear * out.velocity, rtol=1e-15)
        np.testing.assert_array_equal(np.reshape(out.external_torque, (-1, 3))[-1],
                                      (0.4, -0.3, 0.2))


def test_currents_decaying_at_rest_end_exactly_zero_not_subnormal() -> None:
    """exp(-R t / L) passes 1e-300 A at about 1.5 s; below the floor a current is zero."""
    def pulse(t: float) -> tuple[float, float, float]:
        return (3.0, -2.0, 1.0) if t < 0.3 else (0.0, 0.0, 0.0)
    run = simulate(PlantParams(), pulse, 3.3, 100)
    magnitude = np.abs(run.current)
    assert magnitude[30].min() > 0.01  # the pulse drove real currents
    assert np.all((magnitude == 0.0) | (magnitude >= 1e-300))
    assert np.all(run.current[-1] == 0.0) and run.stuck[-1].all()
