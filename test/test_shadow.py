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

def _feed(shadow, recording, keep, commands_from=0):
    """Feed ``recording``'s samples where ``keep`` is true, and after each sample ``k`` (from
    ``commands_from`` on, kept or not: commands are a stream of their own) its voltages, as
    a controller answers a state; return the times and levels of the kept samples."""
    times, levels = [], []
    for k in range(len(recording.time)):
        if keep[k]:
            shadow.sample(float(recording.time[k]), recording.position[k],
                          recording.velocity[k], recording.current[k])
            times.append(recording.time[k])
            levels.append(shadow.levels.copy())
        if k >= commands_from and (keep[k] or times):
            for j in range(3):  # the robot applies it from sample k on
                shadow.command(j, float(recording.voltage[k, j]), at=float(recording.time[k]))
    return np.array(times), np.array(levels)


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


def test_five_percent_of_the_states_lost_raise_nothing_and_are_bridged(limits, nominal):
    keep = np.random.default_rng(3).random(len(nominal.time)) >= 0.05
    shadow = _live(limits)
    _, levels = _feed(shadow, nominal, keep)
    report = shadow.report()
    assert levels.max() == Level.OK and report.phase == 'monitoring'
    assert report.gaps == 0  # a lost sample or two: the twin advances over them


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


def test_the_friction_fault_after_a_join_is_flagged_within_two_seconds(limits):
    change = 15.0
    worn = from_flat({'knee.static_friction': 2 * NOMINAL.knee.static_friction,
                      'knee.coulomb_friction': 2 * NOMINAL.knee.coulomb_friction}, NOMINAL)
    recording = _recording(30.0, 7, 1000.0, [(change, worn)])
    keep = (np.arange(len(recording.time)) >= 5000) & (
        np.random.default_rng(4).random(len(recording.time)) >= 0.05)
    shadow = _live(limits)
    time, levels = _feed(shadow, recording, keep, commands_from=5020)
    assert levels[time < change].max() == Level.OK
    flagged = time[(time >= change) & (levels[:, 1] >= Level.WARN)][0]
    assert flagged - change <= 2.0



def test_five_percent_lost_at_100_hz_where_a_lost_sample_holds_a_command_change():
    """At 100 Hz a command changes at nearly every sample, so each lost sample hides one;
    it must apply from the lost sample also before the first window has set the period."""
    limits_100 = thresholds([_recording(30.0, 1, 100.0)], NOMINAL, STEP, RESYNC, WINDOW)
    robot = _recording(30.0, 5, 100.0)
    keep = np.random.default_rng(3).random(len(robot.time)) >= 0.05
    shadow = _live(limits_100)
    _, levels = _feed(shadow, robot, keep)
    assert levels.max() == Level.OK and shadow.report().phase == 'monitoring'
