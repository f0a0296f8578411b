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

import pytest
from bag_helpers import FLOAT64, deserialize
from rosharness import Harness, fresh_domain, node_process, ros_env, script

from llrr_sim.bag.reader import BagReader

pytestmark = pytest.mark.ros
PULSES = 12


def test_twelve_pulses_in_a_row_are_each_whole_in_the_recorders_bag(tmp_path):
    domain, bag = fresh_domain(), tmp_path / 'pulses'
    plant = [script('llrr-plant'), '--ros-args', '-p', 'publish_rate:=100.0']
    recorder = [script('llrr-recorder'), '--ros-args', '-p', f'bag_path:={bag}',
                '-p', "topics:=['/hip/voltage']"]
    sent = []
    with node_process(plant, domain, log=tmp_path / 'plant.log'), \
            node_process(recorder, domain, log=tmp_path / 'recorder.log') as rec:
        with Harness(domain) as harness:  # both running: the recorder has subscribed
            harness.spin_until(lambda: harness.node.count_subscribers('/hip/voltage') >= 2,
                               timeout=90)
        for i in range(PULSES):
            volts = 1.0 + 0.5 * i
            result = subprocess.run([script('llrr'), 'pub', 'hip', str(volts), '--duration',
                                     '0.2'], env=ros_env(domain), capture_output=True,
                                    text=True, timeout=90)
            assert result.returncode == 0 and result.stderr == '', result.stderr
            sent.append((volts, int(re.search(r'sent (\d+) commands and 0 V',
                                              result.stdout).group(1))))
        rec.send_signal(signal.SIGINT)
        assert rec.wait(timeout=30) == 0
    with BagReader(bag) as reader:
        recorded = [deserialize(m.data, FLOAT64).data for m in reader.messages(['/hip/voltage'])]
    expected = [v for volts, n in sent for v in [volts] * n + [0.0]]
    assert all(n >= 4 for _, n in sent)  # 0.2 s at 20 Hz
    assert recorded == expected
    # Each pulse ended with 0 V: the watchdog held 0 V afterwards, which is no fault.
    assert 'watchdog' not in (tmp_path / 'plant.log').read_text()
