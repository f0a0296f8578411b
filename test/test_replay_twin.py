"""The digital-twin use case: a bag of voltage commands replayed into a running plant.

``llrr-replay`` plays a bag of per-joint voltage staircases into ``llrr-plant`` while
``llrr-recorder`` records the plant's joint states, its telemetry and the commands as they
arrived. What the twin did is then checked against what it was given, by quantities that
the machine's speed cannot change:

* the replay lost and altered nothing: the recorded commands are the bag's, byte for byte;
* the twin applied the bag's commands, in order: per joint, the distinct voltages of its
  telemetry (``voltage``: what each integration step applied) follow the bag's staircase;
* the twin's states are the model's for exactly those voltages: an offline rerun of the
  voltages the telemetry reports, step by step from the plant's initial state, gives every
  recorded joint state to 1e-9 rad.

When, in the plant's simulated time, each command arrived depends on the load (a late
replay, a plant that catches up after a stall): the rerun takes the voltages as applied, so
that cannot fail it. A command lost, sent to the wrong joint or with another value fails
the first two checks; a plant that does not apply what it reports fails the third.
"""

from __future__ import annotations

import contextlib
import signal
import subprocess

import numpy as np
import pytest
from bag_helpers import FLOAT64, RELIABLE, START, float64_cdr
from rosharness import Harness, fresh_domain, node_process, ros_env, script

from llrr_sim.bag.reader import BagReader
from llrr_sim.bag.writer import BagWriter
from llrr_sim.processes import first_message_line

pytestmark = pytest.mark.ros
VOLTAGE_TOPICS = ('/hip/voltage', '/knee/voltage', '/ankle/voltage')
#: Per joint (hip, knee, ankle): the voltages of the staircase and the ticks (10 ms) each
#: starts at, different per joint so that a command sent to another joint shows.
STAIRS = (((0.0, 3.0, 1.0), (0, 30, 90)),
          ((0.0, -2.0, -0.5), (0, 50, 110)),
          ((0.0, 2.5, 0.5), (0, 40, 80)))
TICKS = 150  # 1.5 s at 100 Hz
#: The watchdog is off: a replay stalled by the load must not turn into a cut to 0 V.
PLANT = [script('llrr-plant'), '--ros-args', '-p', 'publish_rate:=1000.0',
         '-p', 'command_timeout:=0.0']
RECORDED = ('/joint_states', '/telemetry', *VOLTAGE_TOPICS)


def staircase(joint: int) -> list[float]:
    """The voltage of ``joint`` at each tick."""
    volts, starts = STAIRS[joint]
    return [volts[int(np.searchsorted(starts, tick, side='right')) - 1] for tick in range(TICKS)]


def write_command_bag(path):
    """Write the three staircases as 100 Hz voltage commands; return their bytes per topic."""
    commands = {topic: [float64_cdr(v) for v in staircase(j)]
                for j, topic in enumerate(VOLTAGE_TOPICS)}
    with BagWriter(path) as writer:
        channels = [writer.add_topic(topic, FLOAT64, [RELIABLE]) for topic in VOLTAGE_TOPICS]
        for tick in range(TICKS):
            for channel, topic in zip(channels, VOLTAGE_TOPICS, strict=True):
                writer.write(channel, commands[topic][tick], START + tick * 10**7)
    return commands


def levels(column) -> list[float]:
    """The distinct values of ``column`` in order (consecutive repeats dropped)."""
    column = np.asarray(column)
    return column[np.concatenate(([True], np.diff(column) != 0.0))].tolist()


def wait_for_final_voltages(harness, samples_after: int) -> None:
    """Spin until the plant's telemetry has shown the last step of every staircase applied,
    then ``samples_after`` more samples (the recorder takes them too before it stops).

    At most 60 s: a replay that never delivers them fails the checks that follow, which say
    what the twin applied instead.
    """
    from std_msgs.msg import Float64MultiArray

    from llrr_msgs_py.conversions import telemetry_rows

    final = [volts[-1] for volts, _ in STAIRS]
    after = []

    def note(msg) -> None:
        if after or list(telemetry_rows(msg)['voltage']) == final:
            after.append(msg)

    sub = harness.node.create_subscription(Float64MultiArray, '/telemetry', note, 100)
    with contextlib.suppress(TimeoutError):
        harness.spin_until(lambda: len(after) > samples_after, timeout=60)
    harness.node.destroy_subscription(sub)


def rerun(recording):
    """Positions and velocities of the model driven by the recording's applied voltages.

    From the plant's initial state at t = 0 (0 V until the first recorded sample: nothing
    was commanded before the replay), each recorded interval's voltage held for its steps.
    """
    from llrr_sim.loader import load
    from llrr_sim.model.simulator import Simulator

    plant = load([]).plant
    sim = Simulator(plant.params, plant.integration_step)
    positions, velocities = [], []
    previous = 0.0
    for k, t in enumerate(recording.time):
        steps = round((t - previous) / plant.integration_step)
        sim.advance(recording.voltage[k - 1] if k else np.zeros(3), steps)
        previous = t
        sample = sim.sample()
        positions.append(sample.position)
        velocities.append(sample.velocity)
    return np.array(positions), np.array(velocities)


def test_replayed_commands_drive_the_twin_as_the_model_says(tmp_path):
    from llrr_sim.identify.recording import APPLIED, load_recording

    commands, bag = write_command_bag(tmp_path / 'commands'), tmp_path / 'twin'
    domain, log = fresh_domain(), tmp_path / 'rec.log'
    with node_process(PLANT, domain, log=tmp_path / 'plant.log'), \
            node_process([script('llrr-recorder'), '--ros-args', '-p', f'bag_path:={bag}',
                          '-p', f'topics:={list(RECORDED)}'], domain, log=log) as rec, \
            Harness(domain) as harness:
        # The plant is up and recorded (it compiled, discovery is done) once the recorder
        # logs the first message of its states and of its telemetry.
        firsts = [first_message_line(t) for t in ('/joint_states', '/telemetry')]
        harness.spin_until(lambda: all(line in log.read_text() for line in firsts), timeout=120)
        player = subprocess.run(
            [script('llrr-replay'), '--ros-args', '-p', f'bag_path:={tmp_path / "commands"}',
             '-p', 'wait_for_subscribers:=2'],  # the plant and the recorder on each topic
            env=ros_env(domain), capture_output=True, text=True, timeout=120)
        assert player.returncode == 0, player.stderr
        wait_for_final_voltages(harness, samples_after=300)
        rec.send_signal(signal.SIGINT)
        assert rec.wait(timeout=30) == 0, log.read_text()

    with BagReader(bag) as reader:
        received = {topic: [m.data for m in reader.messages([topic])] for topic in VOLTAGE_TOPICS}
    assert received == commands  # the replay lost and altered nothing

    recording = load_recording(bag)
    assert recording.voltage_source == APPLIED
    for joint, (volts, _) in enumerate(STAIRS):  # every step's voltage, in the bag's order
        assert levels(recording.voltage[:-1, joint]) == list(volts), joint
    # A telemetry message the recorder lost (a queue overflow at load) is filled in from its
    # neighbours: exact unless the voltage changed there.
    if recording.intact is not None:
        lost = np.flatnonzero(~recording.intact[:-1])
        changed = np.any(recording.voltage[np.maximum(lost - 1, 0)]
                         != recording.voltage[lost + 1], axis=1)
        assert not changed.any(), f'telemetry lost where a voltage changed: {lost[changed]}'

    position, velocity = rerun(recording)
    motion = np.ptp(recording.position, axis=0)
    assert np.all(motion > 0.05), motion  # every joint really moved
    np.testing.assert_allclose(recording.position, position, rtol=0, atol=1e-9)
    np.testing.assert_allclose(recording.velocity, velocity, rtol=0, atol=1e-9)
