"""``llrr-shadow`` on a replayed robot bag: quiet on the nominal robot, WARN after a fault.

The bag is a robot's recording (``identify.synthetic``: the model in closed-loop
excitation seen through encoders and a noisy current sensor, 100 Hz, the plant's default)
whose knee friction doubles at :data:`FAULT`; the thresholds come from another nominal run,
as ``llrr identify`` derives them from its training bags. The shadow runs before the
replayer starts, so it joins the stream whenever the replayer's publishers match it; its
diagnostics carry the bag time of their latest sample and of the alarm's start. The same
bag with 5 % of its joint states removed (their motor states kept) must give the same:
the shadow places the commands by their order among the samples, so how fast the machine
plays and delivers them does not change what it predicts.
"""

from __future__ import annotations

import numpy as np
import pytest
from rosharness import Harness, fresh_domain, node_process, script

from llrr_msgs_py.names import JOINT_STATES
from llrr_sim.identify.excite import ExcitationSpec, design, run_excitation
from llrr_sim.identify.recording import Recording
from llrr_sim.identify.shadow import Level, thresholds
from llrr_sim.identify.synthetic import Sensors, measured, write_robot_bag
from llrr_sim.model.params import PlantParams, from_flat

pytestmark = pytest.mark.ros
NOMINAL = PlantParams()
STEP, RATE, RESYNC, WINDOW = 1.0e-3, 100.0, 1.0, 0.5
#: Run time of the fault; the bag's stamps start at 1 s (identify.synthetic).
FAULT, FIRST_STAMP = 11.0, 1.0
SENSORS = Sensors(stamp_jitter=0.0, seed=3)


def _run(seed, changes=()):
    excitation = design(NOMINAL, ExcitationSpec(duration=16.5, seed=seed))
    return run_excitation(NOMINAL, NOMINAL, excitation, rate=RATE, step=STEP, changes=changes)


def _without_joint_states(bag, path, fraction, seed):
    """Copy ``bag`` to ``path`` without a random ``fraction`` of its joint states."""
    from llrr_sim.bag.reader import BagReader
    from llrr_sim.bag.writer import BagWriter

    rng = np.random.default_rng(seed)
    dropped = 0
    with BagReader(bag) as reader, BagWriter(path) as writer:
        topics = {name: writer.add_topic(name, info.type, info.offered_qos_profiles)
                  for name, info in reader.topics.items()}
        for message in reader.messages():
            if message.topic == '/' + JOINT_STATES and rng.random() < fraction:
                dropped += 1
                continue
            writer.write(topics[message.topic], message.data, message.log_time)
    return path, dropped


@pytest.mark.parametrize('lost', [0.0, 0.05])
def test_the_shadow_is_quiet_on_the_nominal_part_and_warns_within_2_s_of_the_fault(tmp_path,
                                                                                   lost):
    from diagnostic_msgs.msg import DiagnosticArray

    from llrr_msgs_py import names
    from llrr_msgs_py.qos import DIAGNOSTICS_QOS

    training = _run(1)
    _, position, velocity, current = measured(training, SENSORS)
    limits = thresholds([Recording('training', training.time, position, velocity, current,
                                   training.voltage)], NOMINAL, STEP, RESYNC, WINDOW)
    worn = from_flat({'knee.static_friction': 2 * NOMINAL.knee.static_friction,
                      'knee.coulomb_friction': 2 * NOMINAL.knee.coulomb_friction}, NOMINAL)
    bag = write_robot_bag(tmp_path / 'robot', _run(7, [(FAULT, worn)]), SENSORS)
    if lost:
        bag, dropped = _without_joint_states(bag, tmp_path / 'lossy', lost, seed=9)
        assert dropped > 0.03 * RATE * training.time[-1]
    triple = lambda values: '[' + ', '.join(repr(float(v)) for v in values) + ']'  # noqa: E731
    # The synthetic robot has no watchdog, and its bag has a command only when it changes.
    shadow = [script('llrr-shadow'), '--ros-args', '-p', f'integration_step:={STEP}',
              '-p', 'command_timeout:=0.0',
              '-p', f'resync_period:={RESYNC}', '-p', f'window:={WINDOW}',
              '-p', f'warn_position:={triple(limits.warn_position)}',
              '-p', f'error_position:={triple(limits.error_position)}',
              '-p', f'warn_current:={triple(limits.warn_current)}',
              '-p', f'error_current:={triple(limits.error_current)}']
    domain = fresh_domain()
    statuses = []  # (level, values) of the shadow's status
    with Harness(domain) as harness, \
            node_process(shadow, domain, log=tmp_path / 'shadow.log'):
        harness.node.create_subscription(
            DiagnosticArray, names.DIAGNOSTICS, lambda m: statuses.extend(
                (s.level[0], {kv.key: kv.value for kv in s.values}) for s in m.status
                if s.name.startswith(names.SHADOW_NODE)), DIAGNOSTICS_QOS)
        harness.spin_until(lambda: statuses, timeout=90)  # the shadow is up
        with node_process([script('llrr-replay'), '--ros-args', '-p', f'bag_path:={bag}'],
                          domain, log=tmp_path / 'replay.log') as player:
            harness.spin_until(lambda: player.poll() is not None, timeout=90)
        assert player.returncode == 0
        end = FIRST_STAMP + training.time[-1] - 0.05
        harness.spin_until(lambda: any(v['time'] and float(v['time']) >= end
                                       for _, v in statuses), timeout=10)
    fault = FIRST_STAMP + FAULT
    alarms = [float(v['alarm since']) for level, v in statuses if level >= Level.WARN]
    assert alarms, 'no alarm after the fault'
    assert fault <= min(alarms) <= fault + 2.0, alarms  # nothing before, WARN within 2 s
    monitored = [float(v['time']) for _, v in statuses if v['phase'] == 'monitoring']
    assert monitored and min(monitored) < fault - 3.0  # it did watch the nominal part
    final = statuses[-1][1]
    assert (int(final['lost states']) > 0) == bool(lost) and final['gaps'] == '0'
    assert final['unplaced'] == '0'  # every lost joint state was marked by its motor state
