"""``llrr pub`` beside a recorder: every pulse of many short publishers lands whole in the bag.

Each ``llrr pub`` is a new process: it discovers the plant and the recorder one after the
other, and a publisher that started at the first match lost its first commands to the
second (one pulse of twelve was missing from the bag). With the discovery rule
(:mod:`llrr_sim.client.matching`) the default options suffice.
"""

from __future__ import annotations

import re
import signal
import subprocess
from collections import Counter
from concurrent.futures import ThreadPoolExecutor

import pytest
from bag_helpers import FLOAT64, deserialize
from rosharness import Harness, fresh_domain, node_process, ros_env, script

from llrr_sim.bag.reader import BagReader

pytestmark = pytest.mark.ros
PULSES = 12
#: Publishers one after another in each lane, the lanes side by side: each ``llrr pub`` then
#: also discovers the others starting and ending (each waits at least its discovery window,
#: 3.5 s: twelve in a row took 80 s of the suite).
LANES = 3


def _pulse(domain: int, volts: float) -> tuple[float, int]:
    result = subprocess.run([script('llrr'), 'pub', 'hip', str(volts), '--duration', '0.2'],
                            env=ros_env(domain), capture_output=True, text=True, timeout=90)
    assert result.returncode == 0 and result.stderr == '', result.stderr
    return volts, int(re.search(r'sent (\d+) commands and 0 V', result.stdout).group(1))


def _lane(domain: int, voltages: list[float]) -> list[tuple[float, int]]:
    return [_pulse(domain, volts) for volts in voltages]


def is_interleaving(recorded: list[float], lanes: list[list[tuple[float, int]]]) -> bool:
    """Whether ``recorded`` holds each pulse whole, in its lane's order, and nothing else.

    A pulse ``(volts, n)`` is ``n`` messages of its own voltage, then one 0 V; each lane's
    pulses one after another; the lanes interleaved.
    """
    pulses = [pulse for lane in lanes for pulse in lane]
    expected = [v for volts, n in pulses for v in [volts] * n + [0.0]]
    if Counter(recorded) != Counter(expected):
        return False
    for lane in lanes:  # each lane's voltages in its order
        mine = {volts for volts, _ in lane}
        if [v for v in recorded if v in mine] != [v for volts, n in lane for v in [volts] * n]:
            return False
    # every 0 V ends a pulse: at each point no more of them than pulses sent whole so far
    remaining, whole, zeros = {volts: n for volts, n in pulses}, 0, 0
    for value in recorded:
        if value == 0.0:
            zeros += 1
            if zeros > whole:
                return False
        else:
            remaining[value] -= 1
            whole += remaining[value] == 0
    return True


def test_is_interleaving_tells_a_lost_or_moved_message():
    lanes = [[(1.0, 2), (2.0, 1)], [(3.0, 2)]]
    assert is_interleaving([1.0, 3.0, 1.0, 0.0, 3.0, 2.0, 0.0, 0.0], lanes)
    assert not is_interleaving([1.0, 3.0, 0.0, 3.0, 2.0, 0.0, 0.0], lanes)  # a 1 V lost
    assert not is_interleaving([1.0, 3.0, 0.0, 1.0, 3.0, 2.0, 0.0, 0.0], lanes)  # 0 V early
    assert not is_interleaving([2.0, 1.0, 1.0, 0.0, 3.0, 3.0, 0.0, 0.0], lanes)  # lane order


def test_twelve_pulses_in_lanes_are_each_whole_in_the_recorders_bag(tmp_path):
    domain, bag = fresh_domain(), tmp_path / 'pulses'
    plant = [script('llrr-plant'), '--ros-args', '-p', 'publish_rate:=100.0']
    recorder = [script('llrr-recorder'), '--ros-args', '-p', f'bag_path:={bag}',
                '-p', "topics:=['/hip/voltage']"]
    voltages = [1.0 + 0.5 * i for i in range(PULSES)]
    with node_process(plant, domain, log=tmp_path / 'plant.log'), \
            node_process(recorder, domain, log=tmp_path / 'recorder.log') as rec:
        with Harness(domain) as harness:  # both running: the recorder has subscribed
            harness.spin_until(lambda: harness.node.count_subscribers('/hip/voltage') >= 2,
                               timeout=90)
        with ThreadPoolExecutor(LANES) as pool:
            lanes = list(pool.map(lambda lane: _lane(domain, voltages[lane::LANES]),
                                  range(LANES)))
        rec.send_signal(signal.SIGINT)
        assert rec.wait(timeout=30) == 0
    with BagReader(bag) as reader:
        recorded = [deserialize(m.data, FLOAT64).data for m in reader.messages(['/hip/voltage'])]
    assert all(n >= 4 for lane in lanes for _, n in lane)  # 0.2 s at 20 Hz
    assert is_interleaving(recorded, lanes), (recorded, lanes)
    # Each pulse ended with 0 V: the watchdog held 0 V afterwards, which is no fault.
    assert 'watchdog' not in (tmp_path / 'plant.log').read_text()
