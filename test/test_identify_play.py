"""``llrr excite --play`` against a running plant: the bag holds what was played, and loads."""

from __future__ import annotations

import re
import subprocess

import numpy as np
import pytest
from bag_helpers import FLOAT64, deserialize, read_with_rosbags
from rosharness import CONFIG, ROOT, Harness, fresh_domain, node_process, ros_env, script
from test_plant_node import params_args, plant_argv

from llrr_msgs_py.names import JOINT_NAMES

pytestmark = pytest.mark.ros

PLAYED = 4.0  # s of the designed profile played (a design lasts 16 s at least)


def is_subsequence(items, sequence) -> bool:
    """Whether ``items`` occur in ``sequence`` in their order (not necessarily adjacent)."""
    rest = iter(sequence)
    return all(any(item == other for other in rest) for item in items)


def excite(domain: int, *args: str, timeout: str = '10') -> subprocess.CompletedProcess[str]:
    result = subprocess.run([script('llrr'), '--timeout', timeout, 'excite', *args],
                            capture_output=True, text=True, timeout=120, env=ros_env(domain),
                            cwd=ROOT)
    assert 'Traceback' not in result.stderr, result.stderr
    return result


def test_play_records_the_designed_profile_and_identify_loads_it(tmp_path):
    from sensor_msgs.msg import JointState

    from llrr_sim.identify.recording import load_recording

    domain = fresh_domain()
    params = str(CONFIG / 'llrr.yaml')
    designed = tmp_path / 'designed.csv'
    assert excite(domain, '--params', params, '--duration', '17', '-o',
                  str(designed)).returncode == 0
    lines = designed.read_text().splitlines()
    count = int(PLAYED * 100)
    played = tmp_path / 'played.csv'
    played.write_text('\n'.join(lines[:count + 1]) + '\n')
    rows = np.loadtxt(designed, delimiter=',', skiprows=1)[:count]

    neither = excite(domain, '--params', params)
    assert neither.returncode == 2 and '-o' in neither.stderr and '--play' in neither.stderr

    nobody = excite(domain, '--play', '--profile', str(played), '--bag',
                    str(tmp_path / 'nobody'), timeout='2')
    assert nobody.returncode == 1
    assert nobody.stderr.count('\n') == 1 and 'llrr_plant' in nobody.stderr
    assert not (tmp_path / 'nobody').exists()

    bag = tmp_path / 'excite'
    with node_process(plant_argv(*params_args(CONFIG / 'llrr.yaml')), domain,
                      log=tmp_path / 'plant.log'), Harness(domain) as harness:
        states: list[object] = []
        harness.node.create_subscription(JointState, '/joint_states', states.append, 10)
        harness.spin_until(lambda: states, timeout=120)  # room for a cold kernel compile
        done = excite(domain, '--play', '--profile', str(played), '--bag', str(bag))
    assert done.returncode == 0, done.stderr
    # The profile's rows come every 10 ms: that is the rate it sends at, not --rate's 20 Hz.
    assert re.search(r'^publishing on .* at 100 Hz', done.stdout, re.MULTILINE), done.stdout

    _, messages = read_with_rosbags(bag)
    sent = {j: [(t, deserialize(raw, FLOAT64).data)
                for topic, t, raw in messages if topic == f'/{j}/voltage'] for j in JOINT_NAMES}
    for j, joint in enumerate(JOINT_NAMES):
        values = [v for _, v in sent[joint]]
        # every row of the profile, in order (the 20 Hz re-sends fall on rows), the last
        # row held one re-send period as llrr pub holds it, then 0 V
        np.testing.assert_array_equal(values[:count], rows[:, 1 + j])
        np.testing.assert_array_equal(values[count:], [rows[-1, 1 + j], 0.0])
    # The bag holds the plant's states from before the first command to after the last.
    # (How long the play took and how densely the states cover it depend on the machine's
    # load: bench/bench_ros_plant_node.py measures the pacing.)
    first = sent['hip'][0][0]
    last = sent['hip'][-1][0]
    state_times = np.array([t for topic, t, _ in messages if topic == '/joint_states'])
    assert state_times[0] < first and state_times[-1] > last

    recording = load_recording(bag)  # llrr identify's reading step
    # Each state holds a voltage that was played, in the order played, whatever the timing.
    held = [float(v) for v in recording.voltage[:-1, 0]]
    changes = [v for k, v in enumerate(held) if k == 0 or v != held[k - 1]]
    assert is_subsequence([v for v in changes if v != 0.0], rows[:, 1]), changes
    assert len(set(changes) & set(rows[:, 1])) >= 2

    # and llrr identify runs on it as it is (how well it fits depends on how the busy
    # machine delayed the commands: open loop, the bag's log times stand for the plant's)
    fitted = subprocess.run(
        [script('llrr'), 'identify', str(bag), '--params', params, '--free',
         'hip.viscous_friction', '-o', str(tmp_path / 'identified.yaml')],
        capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert fitted.returncode == 0, fitted.stderr
    assert re.search(r'^hip\.viscous_friction ', fitted.stdout, re.MULTILINE), fitted.stdout
    assert (tmp_path / 'identified.yaml').is_file()
