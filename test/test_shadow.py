"""The shadow twin's core without ROS: it follows a nominal robot quietly and flags a change.

Robots are runs of the model (closed-loop excitation, known parameters) seen through the
robot's sensors (``identify.synthetic.measured``: encoder quantisation, current noise);
the thresholds are derived from a different nominal run, as ``llrr identify`` derives them
from its training bags.
"""

from __future__ import annotations

import numpy as np
import pytest

from llrr_sim.identify.excite import ExcitationSpec, design, run_excitation
from llrr_sim.identify.recording import Recording
from llrr_sim.identify.shadow import (
    SYNC_RESYNCS,
    Level,
    LiveShadow,
    ResidualMonitor,
    SampleStream,
    ShadowTwin,
    replay,
    thresholds,
)
from llrr_sim.identify.synthetic import Sensors, measured
from llrr_sim.model.params import PlantParams, from_flat

NOMINAL = PlantParams()
STEP = 1.0e-3
RESYNC = 1.0
WINDOW = 0.5


def _recording(duration: float, seed: int, rate: float, changes=()) -> Recording:
    excitation = design(NOMINAL, ExcitationSpec(duration=duration, seed=seed))
    run = run_excitation(NOMINAL, NOMINAL, excitation, rate=rate, step=STEP, changes=changes)
    _, position, velocity, current = measured(run, Sensors(seed=seed))
    return Recording(f'run{seed}', run.time, position, velocity, current, run.voltage)


@pytest.fixture(scope='module')
def limits():
    return thresholds([_recording(30.0, 1, 1000.0)], NOMINAL, STEP, RESYNC, WINDOW)


def test_thresholds_come_from_the_residuals_of_the_fit_data(limits):
    # The windowed rms of a nominal twin is the sensor noise: quantisation (2.3e-5 rad rms)
    # and current noise (0.02 A), plus what builds up over a resync period.
    assert np.all(limits.warn_position > 2.3e-5) and np.all(limits.warn_position < 1e-3)
    assert limits.warn_current is not None and limits.error_current is not None
    assert np.all(limits.warn_current > 0.02) and np.all(limits.warn_current < 0.1)
    np.testing.assert_allclose(limits.error_position, 2 * limits.warn_position)


def test_knee_coulomb_friction_doubling_is_flagged_within_two_seconds(limits):
    change = 15.0
    worn = from_flat({'knee.static_friction': 2 * NOMINAL.knee.static_friction,
                      'knee.coulomb_friction': 2 * NOMINAL.knee.coulomb_friction}, NOMINAL)
    recording = _recording(30.0, 7, 1000.0, [(change, worn)])
    time, _, _, levels = replay(recording, NOMINAL, STEP, RESYNC, WINDOW, limits)
    before, after = levels[time < change], levels[time >= change]
    assert before.max() == Level.OK
    flagged = time[time >= change][np.argmax(after[:, 1] >= Level.WARN)]
    assert after[:, 1].max() == Level.ERROR and flagged - change <= 2.0


def test_five_minutes_of_the_nominal_robot_are_never_flagged(limits):
    # 100 Hz samples keep this test short; the thresholds came from a 1 kHz run, so they
    # are tighter than a 100 Hz fit would give (its windowed rms averages fewer samples).
    time, _, _, levels = replay(_recording(300.0, 11, 100.0), NOMINAL, STEP, RESYNC,
                                WINDOW, limits)
    assert time[-1] >= 300.0 and levels.max() == Level.OK


def test_resync_puts_the_twin_on_the_measured_state():
    twin = ShadowTwin(NOMINAL, STEP, resync_period=0.05)
    start = np.array([j.initial_position for j in NOMINAL.joints])
    first = twin.update(0.0, start, np.zeros(3), np.zeros(3))
    assert first.resynced and np.all(first.position_residual == 0.0)
    twin.command(0, 6.0)
    steps = [twin.update(0.001 * k, start, np.zeros(3), np.zeros(3)) for k in range(1, 120)]
    # Driven at 6 V the hip moves in the twin while the "robot" stays: the residual grows,
    # and it starts from zero again after each resync (every 50 samples).
    residual = np.array([abs(s.position_residual[0]) for s in steps])
    synced = [k for k, s in enumerate(steps) if s.resynced]
    assert synced == [49, 99]
    assert residual[48] > residual[10] > 0.0 and residual[55] < residual[48]


# -- the shadow on a live stream: a join, lost states, lost commands -------------------------

def _messages(recording, *, lost=0.0, delayed=0.0, seed=0, start=0, commands_from=0):
    """The robot's messages from sample ``start`` on, in the order a listener takes them.

    Per sample ``k`` the robot sends its joint state, its motor state, and then (from
    ``commands_from`` on) the three voltages that answer it, as a controller does. The
    states arrive up to 0.3 periods late, in either order, the commands after the first
    of them that arrives, up to 0.3 periods late, a fraction ``delayed`` of them up to
    0.99 periods, but before the next sample's states; a fraction
    ``lost`` of the joint states never arrives (their motor states do). Rows of
    ``(kind, k, joint)``, kind one of ``'joint'``, ``'motor'``, ``'command'``."""
    rng = np.random.default_rng(seed)
    arrivals = []
    for k in range(start, len(recording.time)):
        joint, motor = 0.3 * rng.random(2)  # periods after the sampling instant
        if rng.random() >= lost:
            arrivals.append((k + joint, 'joint', k, -1))
        else:
            joint = motor
        arrivals.append((k + motor, 'motor', k, -1))
        first = min(joint, motor)
        for j in range(3) if k >= commands_from else ():
            latest = 0.99 if rng.random() < delayed else 0.3
            arrivals.append((k + first + 1e-3 + (latest - first) * rng.random(), 'command',
                             k, j))
    arrivals.sort()
    return [row[1:] for row in arrivals]


def _play(shadow, recording, messages):
    """Feed the messages through a :class:`SampleStream`; return the times and levels of
    the samples it completed."""
    stream = SampleStream(shadow)
    times, levels = [], []
    for kind, k, j in messages:
        time = float(recording.time[k])
        if kind == 'command':
            stream.command(j, float(recording.voltage[k, j]))
            continue
        if kind == 'applied':  # over the period up to sample k: held from sample k - 1
            steps = stream.applied(recording.voltage[max(k - 1, 0)])
            times.extend(step.time for step in steps)
            levels.extend(shadow.levels.copy() for _ in steps)
            continue
        steps = (stream.joint_state(time, recording.position[k], recording.velocity[k])
                 if kind == 'joint' else stream.motor_state(time, recording.current[k]))
        for step in steps:
            times.append(step.time)
            levels.append(shadow.levels.copy())
    return np.array(times), np.array(levels)


def _feed(shadow, recording, keep):
    """Feed ``recording``'s samples where ``keep`` is true, each one's voltages after it
    (also after a lost one: commands are a stream of their own); return the levels."""
    levels = []
    for k in range(len(recording.time)):
        if keep[k]:
            shadow.sample(float(recording.time[k]), recording.position[k],
                          recording.velocity[k], recording.current[k])
            levels.append(shadow.levels.copy())
        for j in range(3):
            shadow.command(j, float(recording.voltage[k, j]))
    return np.array(levels)


@pytest.fixture(scope='module')
def nominal():
    return _recording(30.0, 5, 1000.0)


def _live(limits, **options):
    return LiveShadow(NOMINAL, STEP, resync_period=RESYNC, window=WINDOW, thresholds=limits,
                      command_timeout=0.5, **options)


def test_joined_mid_stream_it_waits_for_the_commands_and_a_full_window(limits, nominal):
    """Started 10 s into a run, its command subscription matched 50 ms after its state one:
    a shadow that compared at once (0 V assumed) flags the nominal robot; this one does not,
    and it raises nothing before a full window of valid predictions."""
    join, late = 10_000, 50
    keep = np.arange(len(nominal.time)) >= join
    naive_twin, naive = ShadowTwin(NOMINAL, STEP, RESYNC), ResidualMonitor(500, limits)
    flagged = 0
    for k in np.flatnonzero(keep):
        naive.add(naive_twin.update(float(nominal.time[k]), nominal.position[k],
                                    nominal.velocity[k], nominal.current[k]))
        flagged = max(flagged, int(naive.levels().max()))
        if k >= join + late:
            for j in range(3):
                naive_twin.command(j, float(nominal.voltage[k, j]))
    assert flagged >= Level.WARN  # the scenario does raise a false alarm without the rule

    shadow = _live(limits)
    phases = []
    for k in np.flatnonzero(keep):
        shadow.sample(float(nominal.time[k]), nominal.position[k], nominal.velocity[k],
                      nominal.current[k])
        if k >= join + late:
            for j in range(3):
                shadow.command(j, float(nominal.voltage[k, j]))
        phases.append(shadow.report().phase)
        assert shadow.levels.max() == Level.OK, nominal.time[k]
    assert phases[0] == 'waiting for commands' and phases[late] == 'syncing'
    # synced again on the sample after the commands came, run to its first periodic resync,
    # then a window of valid predictions
    synced = SYNC_RESYNCS * RESYNC
    assert phases.index('filling the window') == late + 1 + round(synced * 1000)
    assert phases.index('monitoring') == late + 1 + round((synced + WINDOW) * 1000)
    assert shadow.report().unknown_commands == 3 and shadow.report().gaps == 0


@pytest.fixture(scope='module')
def limits_100():
    return thresholds([_recording(30.0, 1, 100.0)], NOMINAL, STEP, RESYNC, WINDOW)


@pytest.mark.parametrize('rate', [100.0, 1000.0])
def test_five_percent_of_the_joint_states_lost_and_commands_delayed_raise_nothing(
        rate, limits, limits_100, nominal):
    """At 100 Hz the voltages change at nearly every sample, so nearly every lost joint
    state hides a command change: its motor state must place the commands after it."""
    robot = nominal if rate == 1000.0 else _recording(30.0, 5, 100.0)
    messages = _messages(robot, lost=0.05, delayed=0.2, seed=3)
    shadow = _live(limits if rate == 1000.0 else limits_100)
    _, levels = _play(shadow, robot, messages)
    report = shadow.report()
    kept = {k for kind, k, _ in messages if kind == 'joint'}
    dropped = max(kept) + 1 - len(kept)  # those after the last one are still open
    assert dropped > 0.04 * len(robot.time)
    assert levels.max() == Level.OK and report.phase == 'monitoring'
    assert report.lost == dropped and report.gaps == report.resets == report.unplaced == 0


def test_a_lost_sample_is_bridged_unless_it_hides_a_command_change(limits, nominal):
    """Both parts of one sample lost (nothing marks it): with the voltages unchanged the
    twin runs over it; with a change, which sample it answered is unknown, so the twin
    syncs again (measured: one sample off moved the windowed rms to 6-7x WARN)."""
    same = (nominal.voltage[1:] == nominal.voltage[:-1]).all(axis=1)  # k + 1 held as k
    monitored = np.arange(5000, 8000)
    # the commands after samples k - 1 and k, all the same as those held before / not
    quiet = monitored[same[monitored - 2] & same[monitored - 1]][0]
    changing = monitored[~same[monitored - 1]][0]
    for lost, unplaced in ((quiet, 0), (changing, 1)):
        shadow = _live(limits)
        keep = np.arange(lost + 20) != lost
        levels = _feed(shadow, _head(nominal, lost + 20), keep)
        report = shadow.report()
        assert levels.max() == Level.OK and report.lost == 1
        assert report.unplaced == unplaced
        assert report.phase == ('syncing' if unplaced else 'monitoring')


def _head(recording, n):
    return Recording(recording.name, recording.time[:n], recording.position[:n],
                     recording.velocity[:n], recording.current[:n], recording.voltage[:n])


def test_a_late_part_of_a_lost_sample_is_ignored(limits, nominal):
    """A motor state that comes after its sample was given up is no reset of the robot."""
    shadow = _live(limits)
    stream = SampleStream(shadow)
    r = nominal
    for k in range(100):
        stream.joint_state(float(r.time[k]), r.position[k], r.velocity[k])
        if k != 50:
            stream.motor_state(float(r.time[k]), r.current[k])
        if k == 52:  # sample 50's motor state, late
            stream.motor_state(float(r.time[50]), r.current[50])
    report = shadow.report()
    assert report.lost == 1 and report.resets == report.gaps == 0
    assert report.time == r.time[99]


def test_a_gap_with_lost_commands_resyncs_and_restarts_the_window(limits, nominal):
    """0.3 s lost on both topics (a stalled subscriber): the voltages changed meanwhile and
    the first command after the gap comes 20 ms after the first state."""
    gap = (12_000 <= np.arange(len(nominal.time))) & (np.arange(len(nominal.time)) < 12_300)
    keep = ~gap
    shadow = _live(limits)
    levels, phases = [], []
    for k in np.flatnonzero(keep):
        shadow.sample(float(nominal.time[k]), nominal.position[k], nominal.velocity[k],
                      nominal.current[k])
        if not 12_300 <= k < 12_320:
            for j in range(3):
                shadow.command(j, float(nominal.voltage[k, j]))
        levels.append(int(shadow.levels.max()))
        phases.append((nominal.time[k], shadow.report().phase))
    assert max(levels) == Level.OK
    report = shadow.report()
    assert report.gaps == 1 and report.unknown_commands == 6  # at the start, after the gap
    after = [p for t, p in phases if 12.3 <= t < 12.3 + SYNC_RESYNCS * RESYNC + WINDOW]
    assert 'monitoring' not in after and after[0] == 'waiting for commands'


def test_no_commander_at_all_means_0_V_after_the_robots_command_timeout(limits, nominal):
    rest = nominal
    shadow = _live(limits)
    for k in range(400):
        shadow.sample(float(rest.time[k]), rest.position[k], rest.velocity[k], rest.current[k])
    assert shadow.report().phase == 'waiting for commands'
    for k in range(400, 600):
        shadow.sample(float(rest.time[k]), rest.position[k], rest.velocity[k], rest.current[k])
    assert shadow.report().phase == 'syncing'


@pytest.mark.parametrize('rate', [100.0, 1000.0])
def test_the_friction_fault_after_a_join_is_flagged_within_two_seconds(rate, limits,
                                                                        limits_100):
    """Joined at 5 s, commands from 20 ms later, 5 % of the joint states lost, 20 % of the
    commands up to a period late."""
    change = 15.0
    worn = from_flat({'knee.static_friction': 2 * NOMINAL.knee.static_friction,
                      'knee.coulomb_friction': 2 * NOMINAL.knee.coulomb_friction}, NOMINAL)
    recording = _recording(30.0, 7, rate, [(change, worn)])
    per_s = round(rate)
    messages = _messages(recording, lost=0.05, delayed=0.2, seed=4, start=5 * per_s,
                         commands_from=5 * per_s + per_s // 50)
    shadow = _live(limits if rate == 1000.0 else limits_100)
    time, levels = _play(shadow, recording, messages)
    assert levels[time < change].max() == Level.OK
    flagged = time[(time >= change) & (levels[:, 1] >= Level.WARN)][0]
    assert flagged - change <= 2.0


# -- the voltages the robot reports applied (telemetry) ---------------------------------------

def _overtaken(recording, overtaking, seed, telemetry=True):
    """Per sample its joint state, motor state and (``telemetry``) applied voltages, then the
    commands that answer it; a fraction ``overtaking`` of the commands comes ahead of the
    states of the sample it answers, and of the applied voltages ahead of the motor state or
    of both states (DDS orders each topic alone)."""
    rng = np.random.default_rng(seed)
    messages = []
    for k in range(len(recording.time)):
        ahead = [j for j in range(3) if rng.random() < overtaking]
        messages += [('command', k, j) for j in ahead]
        states = [('joint', k, -1), ('motor', k, -1)]
        if telemetry:
            states.insert(2 - int(rng.random() < overtaking) - int(rng.random() < overtaking),
                          ('applied', k, -1))
        messages += states
        messages += [('command', k, j) for j in range(3) if j not in ahead]
    return messages


def _exact(shadow, recording, first, lost=()):
    """Each sample from ``first`` on (but those ``lost``) after the voltages held up to it,
    in order: the residuals of the truth."""
    steps = []
    for k in range(first, len(recording.time)):
        if k in lost:
            continue
        for j in range(3):
            shadow.command(j, float(recording.voltage[max(k - 1, 0), j]))
        steps.append(shadow.sample(float(recording.time[k]), recording.position[k],
                                   recording.velocity[k], recording.current[k]))
    return np.array([step.position_residual for step in steps])


def test_with_applied_voltages_commands_that_overtake_their_sample_change_nothing(limits_100):
    """At 100 Hz the voltages change at nearly every sample. 5 % of the commands come ahead
    of their sample's states: taken by their order they hold a sample early, which raises
    a false alarm on the nominal robot; with the applied voltages every residual is the
    one of the exact order, and nothing is flagged or lost."""
    robot = _recording(20.0, 5, 100.0)
    # The first sample is whole before the first telemetry came (the stream cannot know
    # one will): its voltages unknown, the twin syncs again on the second, as one started there.
    exact = _exact(_live(limits_100), robot, first=1)
    for telemetry in (False, True):
        shadow = _live(limits_100)
        stream = SampleStream(shadow)
        residuals, worst = [], Level.OK
        for kind, k, j in _overtaken(robot, 0.05, seed=6, telemetry=telemetry):
            time = float(robot.time[k])
            if kind == 'command':
                stream.command(j, float(robot.voltage[k, j]))
                continue
            steps = (stream.joint_state(time, robot.position[k], robot.velocity[k])
                     if kind == 'joint' else stream.motor_state(time, robot.current[k])
                     if kind == 'motor' else stream.applied(robot.voltage[max(k - 1, 0)]))
            residuals += [step.position_residual for step in steps]
            worst = max(worst, int(shadow.levels.max()))
        if not telemetry:  # the scenario does raise a false alarm on the commands
            assert worst >= Level.WARN
            continue
        np.testing.assert_array_equal(np.array(residuals[1:]), exact)
        report = shadow.report()
        assert worst == Level.OK and report.phase == 'monitoring'
        assert report.lost == report.unplaced == report.gaps == report.resets == 0


@pytest.mark.parametrize('states_lost', [False, True])
def test_applied_voltages_ahead_of_their_states_wait_for_their_sample(limits, nominal,
                                                                     states_lost):
    """Telemetry has no stamp: voltages that find their sample's voltages already given came
    ahead of their own sample and go with the next one that opens, unless a sample was lost
    between (then whose they are is unknown: dropped, that sample lost). Never a sample
    early."""
    changed = (nominal.voltage[1:] != nominal.voltage[:-1]).any(axis=1)  # k + 1 from k
    ahead = 300 + int(np.argmax(changed[298:]))  # voltages 300 and 299 apply differ
    r = _head(nominal, ahead + 100)
    exact = _exact(_live(limits), r, first=1, lost={ahead} if states_lost else ())
    shadow = _live(limits)
    stream = SampleStream(shadow)
    taken = []
    for k in range(len(r.time)):
        time = float(r.time[k])
        if k == ahead - 1:  # sample 300's voltages come after 299's, before its motor state
            taken += stream.joint_state(time, r.position[k], r.velocity[k])
            taken += stream.applied(r.voltage[k - 1])
            taken += stream.applied(r.voltage[k])
            taken += stream.motor_state(time, r.current[k])
            continue
        if k == ahead and states_lost:
            continue
        taken += stream.joint_state(time, r.position[k], r.velocity[k])
        taken += stream.motor_state(time, r.current[k])
        if k != ahead:
            taken += stream.applied(r.voltage[max(k - 1, 0)])
    times = [step.time for step in taken]
    residuals = [step.position_residual for step in taken[1:]]
    report = shadow.report()
    assert report.gaps == report.resets == 0
    np.testing.assert_array_equal(residuals, exact)  # each sample with its own voltages
    if states_lost:
        assert r.time[ahead] not in times and len(times) == len(r.time) - 1
        assert report.lost == 1
    else:
        assert len(times) == len(r.time) and report.lost == 0
