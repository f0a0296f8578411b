"""Identification from bags with known truth: bad input, de-jitter, recovery, honesty.

The bags are written directly with ``BagWriter`` (through ``identify.synthetic``) from runs
of the model with known parameters, seen through the sensors of a robot: encoder
quantisation (4096 counts per motor revolution behind the gearbox), current noise and 1 ms
of stamp jitter. No live recorder: the bag format itself is tested in test_bag_*.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from llrr_sim.identify.errors import IdentifyError
from llrr_sim.identify.excite import ExcitationSpec, check_motion, design, run_excitation
from llrr_sim.identify.fit import FitOptions, identify
from llrr_sim.identify.recording import load_recording, regular_times
from llrr_sim.identify.synthetic import Run, Sensors, write_robot_bag
from llrr_sim.model.params import PlantParams, from_flat, to_flat

NOMINAL = PlantParams()
RATE = 1000.0
STEP = 1.0e-3


def _still_run(seconds: float = 1.0) -> Run:
    n = int(seconds * RATE) + 1
    state = np.zeros((n, 9))
    state[:, 0:3] = [j.initial_position for j in NOMINAL.joints]
    return Run(np.arange(n) / RATE, state, np.zeros((n, 3)), np.full(3, 19.0))


def test_regular_times_removes_stamp_jitter_and_keeps_irregular_stamps():
    rng = np.random.default_rng(0)
    truth = 3.0 + np.arange(5000) * 1e-3
    jittered = truth + rng.uniform(-0.5e-3, 0.5e-3, truth.shape)
    # a line through 5000 stamps: about sigma sqrt(4/N) = 8 us at the ends, 25x below the jitter
    np.testing.assert_allclose(regular_times(jittered), truth, atol=2e-5)
    dropped = np.delete(truth, [100, 2000, 2001]) + rng.uniform(-2e-4, 2e-4, 4997)
    np.testing.assert_allclose(regular_times(dropped), np.delete(truth, [100, 2000, 2001]),
                               atol=2e-5)
    irregular = np.cumsum(rng.uniform(0.5e-3, 3e-3, 1000))
    np.testing.assert_array_equal(regular_times(irregular), irregular)


def test_joint_states_of_one_layout_decode_at_once_as_rclpy_decodes_them(tmp_path):
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    from llrr_sim.identify.recording import _joint_states

    rng = np.random.default_rng(1)
    messages = []
    for k in range(50):  # odd stamps, negative values, padding left as rclpy leaves it
        msg = JointState(name=['knee', 'hip', 'ankle'], position=rng.normal(size=3).tolist(),
                         velocity=rng.normal(size=3).tolist(), effort=[])
        msg.header.stamp.sec, msg.header.stamp.nanosec = 1_700_000_000 + k, 999_999_999 - k
        messages.append((k, serialize_message(msg)))
    for mixed in (messages, messages + [(50, serialize_message(JointState(
            name=['knee', 'hip', 'ankle'], position=[1.0, 2.0, 3.0], velocity=[0.0] * 3,
            effort=[0.5] * 3)))]):  # one of another layout: decoded one by one
        stamps, position, velocity, effort = _joint_states(mixed, 'bag', 'joint_states')
        decoded = [deserialize_message(data, JointState) for _, data in mixed]
        np.testing.assert_array_equal(stamps, [m.header.stamp.sec * 10**9
                                               + m.header.stamp.nanosec for m in decoded])
        np.testing.assert_array_equal(position, [[m.position[1], m.position[0], m.position[2]]
                                                 for m in decoded])
        np.testing.assert_array_equal(velocity, [[m.velocity[1], m.velocity[0], m.velocity[2]]
                                                 for m in decoded])
        assert effort is None  # not in every message


def test_bad_bags_are_one_line_errors(tmp_path):
    from llrr_sim.bag.writer import BagWriter

    still = write_robot_bag(tmp_path / 'still', _still_run(), Sensors(stamp_jitter=0.0))
    with pytest.raises(IdentifyError, match='no motion'):
        load_recording(still)
    with BagWriter(tmp_path / 'chatter') as writer:
        writer.write(writer.add_topic('/chatter', 'std_msgs/msg/Float64', []),
                     b'\x00\x01\x00\x00' + bytes(8), 1)
    with pytest.raises(IdentifyError, match='no joint_states topic .*/chatter'):
        load_recording(tmp_path / 'chatter')
    with pytest.raises(IdentifyError, match='nope'):
        load_recording(tmp_path / 'nope')
    # Stamps that go back: the jitter is larger than the period.
    with pytest.raises(IdentifyError, match='stamps not increasing at message'):
        load_recording(write_robot_bag(tmp_path / 'back', _still_run(),
                                       Sensors(stamp_jitter=3e-3)))


def test_a_bag_of_another_robot_and_one_without_commands(tmp_path):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from llrr_sim.bag.writer import BagWriter

    with BagWriter(tmp_path / 'arm') as writer:
        topic = writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [])
        for k in range(20):
            msg = JointState(name=['shoulder', 'elbow', 'wrist'], position=[0.1 * k] * 3,
                             velocity=[0.0] * 3)
            msg.header.stamp.nanosec = k * 1_000_000
            writer.write(topic, serialize_message(msg), 10 + k)
    with pytest.raises(IdentifyError, match='names joints shoulder, elbow, wrist, not this '
                                            "robot's .*another robot"):
        load_recording(tmp_path / 'arm')
    run = _still_run()
    moving = dataclasses.replace(run, state=run.state + np.linspace(0, 0.1, len(run.time))[:,
                                                                                          None])
    bag = write_robot_bag(tmp_path / 'silent', moving, Sensors())
    import shutil
    shutil.rmtree(bag)
    with BagWriter(bag) as writer:  # states only: no commands recorded
        topic = writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [])
        for k in range(20):
            msg = JointState(name=['hip', 'knee', 'ankle'], position=[0.01 * k] * 3,
                             velocity=[0.0] * 3)
            msg.header.stamp.nanosec = k * 1_000_000
            writer.write(topic, serialize_message(msg), 10 + k)
    with pytest.raises(IdentifyError, match='no <joint>/voltage or voltages commands'):
        load_recording(bag)


def test_motor_states_recorded_from_later_on_keep_the_currents_and_lose_those_samples():
    """A recorder that begins the motor states late (discovery on a loaded machine: 0.55 s
    of a live bag, 2.2 % of it) loses those samples, not every current of the bag."""
    from llrr_sim.identify.recording import _matched

    stamps = np.arange(1000, dtype=np.int64) * 1_000_000
    effort = np.arange(3000.0).reshape(1000, 3)
    current, matched = _matched(stamps[30:], effort[30:], stamps)  # 3 % without
    assert current is not None
    np.testing.assert_array_equal(matched, np.arange(1000) >= 30)
    np.testing.assert_array_equal(current[30:], effort[30:])
    # While both were recorded, 99 % must match: 2.5 % lost between them is another rate.
    kept = np.arange(1000) % 40 != 0
    assert _matched(stamps[kept], effort[kept], stamps)[0] is None
    # Motor states between the joint states' stamps: not sampled with them.
    current, matched = _matched(stamps + 500_000, effort, stamps)
    assert current is None and matched.all()


def test_commands_on_voltages_give_the_recording_of_the_per_joint_topics(tmp_path):
    from llrr_sim.identify.shadow import replay

    run = _still_run(0.2)
    n = len(run.time)
    rng = np.random.default_rng(3)
    run = dataclasses.replace(  # each joint steps to a new voltage every 20 samples
        run, state=run.state + np.linspace(0, 0.1, n)[:, None],
        voltage=np.repeat(rng.uniform(-10, 10, (n // 20 + 1, 3)), 20, axis=0)[:n])
    per_joint = load_recording(write_robot_bag(tmp_path / 'joint', run, Sensors()))
    combined = load_recording(write_robot_bag(tmp_path / 'all', run, Sensors(),
                                              combined=True))
    # Sent after sample k: held from sample k on, whichever topics carried them.
    np.testing.assert_array_equal(combined.voltage, run.voltage)
    for field in ('time', 'position', 'velocity', 'current', 'voltage'):
        np.testing.assert_array_equal(getattr(combined, field), getattr(per_joint, field))
    shadows = [replay(r, NOMINAL, STEP, 0.05, 0.05, None) for r in (per_joint, combined)]
    for a, b in zip(*shadows, strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_excitation_stays_inside_the_soft_range_and_under_the_limits():
    spec = ExcitationSpec(duration=30.0)
    excitation = design(NOMINAL, spec)
    run = run_excitation(NOMINAL, NOMINAL, excitation, rate=100.0, step=STEP,
                         closed_loop=False)
    assert check_motion(run, excitation) == []
    assert np.abs(run.voltage).max() <= spec.max_voltage
    # It sticks (stick phases) and moves every joint well beyond the encoder resolution.
    assert np.all((run.state[:, 3:6] == 0.0).mean(axis=0) > 0.1)
    assert np.all(np.ptp(run.state[:, 0:3], axis=0) > 0.3)


def _robot(seed: int) -> PlantParams:
    """Table 2 moved by up to +-30 %; the torque constant is the datasheet's (see fit.py)."""
    rng = np.random.default_rng(seed)
    flat = to_flat(NOMINAL)
    moved = {}
    for joint in ('hip', 'knee', 'ankle'):
        for field in ('coulomb_friction', 'viscous_friction', 'back_emf_constant',
                      'resistance', 'mass', 'com_distance'):
            moved[f'{joint}.{field}'] = flat[f'{joint}.{field}'] * rng.choice((0.7, 1.3)) \
                * rng.uniform(0.9, 1.0)
        moved[f'{joint}.static_friction'] = 1.15 * moved[f'{joint}.coulomb_friction']
    return from_flat(moved, NOMINAL)


@pytest.fixture(scope='module')
def robot_bags(tmp_path_factory):
    truth = _robot(4)
    folder = tmp_path_factory.mktemp('robot')
    bags = []
    for name, seconds, seed in (('train', 40.0, 0), ('check', 20.0, 3)):
        excitation = design(NOMINAL, ExcitationSpec(duration=seconds, seed=seed))
        run = run_excitation(truth, NOMINAL, excitation, rate=500.0, step=5e-4)
        bags.append(write_robot_bag(folder / name, run, Sensors(seed=seed)))
    return truth, bags


@pytest.fixture(scope='module')
def fitted(robot_bags):
    truth, (train, _) = robot_bags
    result, _ = identify([load_recording(train)], NOMINAL, options=FitOptions())
    return result


def test_identify_recovers_every_identifiable_parameter_within_5_percent(robot_bags, fitted):
    from llrr_sim.identify.fit import Problem, Segments, channel_stats, noise_floor

    truth, (_, check) = robot_bags
    truth_flat = to_flat(truth)
    identified = [e for e in fitted.estimates if e.identified]
    assert len(identified) >= 18
    for e in identified:
        assert abs(e.value - truth_flat[e.name]) <= 0.05 * abs(truth_flat[e.name]), e
    # The coarse fit from the linear start explains a robot's bag: no restart.
    assert (fitted.start, fitted.start_count) == ('the linear start', 1)
    # Not identified: the torque scale (Km), kept at its value, with the reason.
    assert {e.name for e in fitted.estimates if not e.identified} >= {
        'hip.torque_constant', 'knee.torque_constant', 'ankle.torque_constant'}
    validation = load_recording(check)
    segments = Segments([validation], FitOptions(), True)
    noise = noise_floor(validation.position), noise_floor(validation.current)
    twin = Problem(fitted.params, [], segments, *noise)
    stats = channel_stats(segments.predictions(twin.corrected_states(np.zeros(0))))
    assert stats.current_rms is not None
    assert np.all(stats.position_rms <= 1.5 * noise[0])
    assert np.all(stats.current_rms <= 1.5 * noise[1])


def test_the_stated_uncertainty_covers_every_error(robot_bags, fitted):
    truth_flat = to_flat(robot_bags[0])
    identified = [e for e in fitted.estimates if e.identified]
    for e in identified:
        assert abs(e.value - truth_flat[e.name]) <= 3.0 * e.sigma, e
    # ... and is not merely inflated: the errors are of the size the sigmas say (the mean
    # square of error / sigma is 1 for honest sigmas; 0.1 would mean sigmas 3x too large).
    ratios = [(e.value - truth_flat[e.name]) / e.sigma for e in identified]
    assert 0.1 <= float(np.mean(np.square(ratios))) <= 4.0, ratios


def test_the_coarse_fit_starts_at_the_regressor_the_base_values_and_their_mix():
    """The starts are the linear start (inertia first), the params files' values, and the
    linear start with the masses and centres of mass (from noisy accelerations) at their base
    values."""
    from types import SimpleNamespace

    from llrr_sim.identify.fit import Problem, starts

    names = ['hip.coulomb_friction', 'hip.static_friction', 'hip.mass', 'knee.com_distance']
    problem = Problem(NOMINAL, names, SimpleNamespace(block=1),  # type: ignore[arg-type]
                      np.ones(3), None)
    base = np.array([NOMINAL.hip.coulomb_friction, NOMINAL.hip.static_friction,
                     NOMINAL.hip.mass, NOMINAL.knee.com_distance])
    linear = np.array([0.8, 0.5, 1.6, 0.7])
    found = {start.label: start for start in starts(problem, linear)}
    assert list(found) == ['the linear start', 'the base values',
                           'the linear start with base masses']
    # Only the regressor's friction and motor circuit are good enough to hold while the
    # inertias are fitted alone.
    assert [start.inertia_first for start in found.values()] == [True, False, False]
    np.testing.assert_array_equal(found['the linear start'].point, linear)
    np.testing.assert_allclose(problem.values(found['the base values'].point), base,
                               rtol=1e-15)
    mixed = problem.values(found['the linear start with base masses'].point)
    np.testing.assert_allclose(mixed[:2], problem.values(linear)[:2], rtol=1e-15)
    np.testing.assert_allclose(mixed[2:], base[2:], rtol=1e-15)
    # A linear start at the base values is one start, not three.
    assert len(starts(problem, found['the base values'].point)) == 1


#: The masses and centres of mass of a live bag's linear start over the truth (hip, knee,
#: ankle; the twin moved 20-30 %, recorded at 1 kHz): the regressor's accelerations are
#: filtered, its inertias far off (the ankle's centre of mass at the link's end).
LIVE_INERTIA_ERRORS: dict[str, tuple[float, float, float]] = {
    'mass': (0.414, 1.301, 0.393), 'com_distance': (1.570, 1.622, 2.752)}


def test_the_coarse_fit_from_good_friction_and_far_inertias_fits_the_inertias_first(robot_bags):
    """With the friction and motor circuit as the regressor gives them (here the truth) and
    the inertias as far off as on a live bag, the coarse fit reaches the truth's basin."""
    from llrr_sim.identify.fit import (
        COARSE_SHORTENING,
        Problem,
        Segments,
        Start,
        candidates,
        coarse_fit,
        noise_floor,
    )

    truth, (train, _) = robot_bags
    recording = load_recording(train)
    options = FitOptions()
    short = Segments([recording], dataclasses.replace(
        options, segment=options.segment / COARSE_SHORTENING), True).thinned(4)
    assert recording.current is not None
    problem = Problem(NOMINAL, candidates(NOMINAL, recording.moving()), short,
                      noise_floor(recording.position), noise_floor(recording.current))
    flat = to_flat(truth)
    exact = np.array([flat[name] for name in problem.names])
    factors = np.array([LIVE_INERTIA_ERRORS.get(name.partition('.')[2], (1.0,) * 3)[
        ('hip', 'knee', 'ankle').index(name.partition('.')[0])] for name in problem.names])
    start = Start('far inertias', problem.variables(exact * factors), inertia_first=True)
    end = coarse_fit(problem, start, options.max_evaluations)
    # A robot's bag (encoder, current noise) ends near 1 noise floor at the truth.
    assert end.converged and end.explains
    assert end.misfit == pytest.approx(problem.misfit(end.point)) and end.misfit <= 2.0
    np.testing.assert_allclose(problem.values(end.point), exact, rtol=0.05)


@pytest.mark.parametrize(('ends', 'chosen'), [
    # Residuals below the restart bound, but trf stopped on its way (a live bag's coarse fit
    # stopped so 6 % off in a static friction): the next start, which converges, goes on.
    (((3.0, False), (0.5, True), (0.1, True)), ('the base values', 2)),
    # No start converges within the bound: all three are tried and the lowest goes on.
    (((0.5, False), (30.0, True), (0.2, False)), ('the linear start with base masses', 3)),
    # The third converges within the bound, but the first, stopped at its limit, is lower.
    (((0.5, False), (30.0, True), (3.0, True)), ('the linear start', 3)),
])
def test_the_coarse_fit_restarts_until_a_start_converges_within_the_bound(
        robot_bags, monkeypatch, ends, chosen):
    from llrr_sim.identify import fit

    truth, (train, _) = robot_bags
    recording = load_recording(train)
    short = recording.window(0, len(recording.time) // 8)
    scripted = iter(ends)

    def coarse_fit(problem, start, evaluations):  # ends as scripted, at the start itself
        misfit, converged = next(scripted)
        return fit.CoarseEnd(start, start.point, misfit, converged,
                             7 if converged else evaluations)

    monkeypatch.setattr(fit, 'coarse_fit', coarse_fit)
    lines: list[str] = []
    result, _ = identify([short], NOMINAL, ['knee.coulomb_friction', 'knee.mass'],
                         FitOptions(final_evaluations=1), log=lines.append)
    assert (result.start, result.start_count) == chosen
    coarse = [line for line in lines if line.startswith('coarse fit on')]
    assert len(coarse) == chosen[1]
    for line, (_, converged) in zip(coarse, ends, strict=False):
        assert line.endswith('converged in 7 evaluations' if converged else
                             f'stopped at its limit of {FitOptions().max_evaluations} '
                             'evaluations'), line
    assert f'going on from {chosen[0]} ({chosen[1]} of 3 starts tried)' in lines


def test_a_linear_start_on_a_rods_fold_does_not_drop_its_centre_of_mass(robot_bags, monkeypatch):
    """At ``c = l / sqrt(12)`` a rod's centre of mass moves the link as its mass does (the
    inertia ``m (c^2 + l^2 / 12)`` and the moment ``m c`` change alike); a live bag's linear
    start came out there for the ankle. The free set is chosen at the base values."""
    import math

    from llrr_sim.identify import fit

    truth, (train, _) = robot_bags
    short = load_recording(train).window(0, len(load_recording(train).time) // 8)

    def on_the_fold(base, names, recordings, params_at):  # the regressor (relative values)
        flat = to_flat(base)
        fold = flat['ankle.length'] / math.sqrt(12.0) / flat['ankle.com_distance']
        return np.array([fold if n == 'ankle.com_distance' else 1.0 for n in names])

    monkeypatch.setattr(fit, 'linear_start', on_the_fold)
    lines: list[str] = []
    identify([short], NOMINAL, options=FitOptions(max_evaluations=1, final_evaluations=1),
             log=lines.append)
    count = len(fit.candidates(NOMINAL, short.moving()))
    assert f'identifiable from these bags: {count} of {count} candidates' in lines, lines


def test_a_joint_that_never_moves_is_reported_unidentified_not_guessed(robot_bags):
    truth, (train, _) = robot_bags
    recording = load_recording(train)
    held = dataclasses.replace(  # the ankle locked at its start for the whole bag
        recording, position=np.column_stack((recording.position[:, :2],
                                             np.full(len(recording.time),
                                                     recording.position[0, 2]))))
    short = held.window(0, len(held.time) // 4)
    result, _ = identify([short], NOMINAL, options=FitOptions(max_evaluations=3))
    ankle = [e for e in result.estimates if e.name.startswith('ankle.')]
    assert ankle and not any(e.identified for e in ankle)
    assert all(e.value == e.base and e.note == 'its joint never moves in the bags'
               for e in ankle)
    assert result.params.ankle == NOMINAL.ankle
    with pytest.raises(IdentifyError, match='ankle never moves'):
        identify([short], NOMINAL, ['ankle.mass'])


def test_the_covariance_is_the_residual_variance_times_the_inverse_information():
    """Linear least squares with white noise of sigma 0.1: cov = sigma^2 (J^T J)^-1.

    The fit's residuals are weighted to unit variance by the noise floor, so a covariance
    that forgot the residual variance would still look right there; here the residuals are
    ten times smaller than one.
    """
    from types import SimpleNamespace

    from llrr_sim.identify.fit import covariance

    rng = np.random.default_rng(5)
    segments, blocks, parameters, sigma = 40, 50, 4, 0.1
    jac = rng.normal(size=(segments * blocks * 3, parameters))
    noise = rng.normal(0.0, sigma, len(jac))
    estimate, *_ = np.linalg.lstsq(jac, noise, rcond=None)
    residuals = noise - jac @ estimate
    problem = SimpleNamespace(segments=SimpleNamespace(count=segments, block_count=blocks))
    expected = sigma ** 2 * np.diag(np.linalg.inv(jac.T @ jac))
    found = np.diag(covariance(problem, jac, residuals))  # type: ignore[arg-type]
    np.testing.assert_allclose(found, expected, rtol=0.2)


def test_a_fit_whose_only_free_parameter_runs_to_its_bound_keeps_the_base_value(robot_bags):
    from llrr_sim.identify.fit import FitResult

    truth, (train, _) = robot_bags
    recording = load_recording(train)
    short = recording.window(0, len(recording.time) // 8)
    # The base knee mass a tenth of the robot's: the fit runs into its bound (5x the base).
    base = from_flat({'knee.mass': 0.1 * truth.knee.mass}, NOMINAL)
    lines: list[str] = []
    result, _ = identify([short], base, ['knee.mass'], FitOptions(),
                         log=lines.append)
    assert isinstance(result, FitResult)
    (knee_mass,) = result.estimates
    assert not knee_mass.identified and knee_mass.value == knee_mass.base
    assert 'ran to its bound' in knee_mass.note
    assert result.params.knee.mass == base.knee.mass
    assert 'every free parameter ran to its bound' in lines[-1]
