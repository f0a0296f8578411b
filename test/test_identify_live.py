"""Calibration on bags recorded live: `llrr excite --play` from a running twin, `llrr identify`.

The twin's parameters are moved 20-30 % from Table 2 (friction, motor circuit, masses,
centres of mass); the plant runs at its default ``publish_rate`` (100 Hz), which ``excite
--play`` raises to 1 kHz for the recording (the README's flow), so this one recording is
also the 1 kHz one. The bags are recorded once per module: 60 s of training excitation and
20 s of another for validation, played in real time (the commands go out on the wall clock,
so the plant is not paused), and every live test reads them (what ``--play`` records, and
the calibration). Nothing here is asserted about timing: the fit reads what the plant
applied from its telemetry.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bag_helpers import FLOAT64, deserialize, read_with_rosbags
from rosharness import CONFIG, ROOT, Harness, fresh_domain, node_process, ros_env, script
from test_plant_node import params_args, plant_argv

from llrr_msgs_py.names import JOINT_NAMES

pytestmark = pytest.mark.ros

TRAINING = 60.0  # s of excitation, bag time (as the README's flow records)
VALIDATION = 20.0
MOVED = ('coulomb_friction', 'viscous_friction', 'resistance', 'back_emf_constant', 'mass',
         'com_distance')


def _truth() -> dict[str, float]:
    """Table 2 moved by 20-30 % up or down per parameter (static friction above Coulomb's)."""
    from llrr_sim.model.params import PlantParams, to_flat

    rng = np.random.default_rng(24)
    flat = to_flat(PlantParams())
    moved = {}
    for joint in ('hip', 'knee', 'ankle'):
        for field in MOVED:
            factor = 1.0 + rng.choice((-1.0, 1.0)) * rng.uniform(0.2, 0.3)
            moved[f'{joint}.{field}'] = float(flat[f'{joint}.{field}'] * factor)
        moved[f'{joint}.static_friction'] = float(1.15 * moved[f'{joint}.coulomb_friction'])
    return moved


def _params_file(path: Path, values: dict[str, float]) -> Path:
    lines = ['/**/llrr_plant:', '  ros__parameters:']
    for joint in ('hip', 'knee', 'ankle'):
        lines.append(f'    {joint}:')
        lines += [f'      {name.split(".")[1]}: {value!r}' for name, value in values.items()
                  if name.startswith(joint + '.')]
    path.write_text('\n'.join(lines) + '\n')
    return path


def _llrr(domain: int, *args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    # A plant at 1 kHz on a loaded machine (load 19) once took over 30 s to answer the
    # parameter call that put its publish_rate back after a recording.
    result = subprocess.run([script('llrr'), '--timeout', '120', *args], capture_output=True,
                            text=True, timeout=timeout, env=ros_env(domain), cwd=ROOT)
    assert 'Traceback' not in result.stderr, result.stderr
    assert result.returncode == 0, result.stdout + result.stderr
    return result


@pytest.fixture(scope='module')
def live_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from sensor_msgs.msg import JointState

    folder = tmp_path_factory.mktemp('live')
    truth = _truth()
    moved = _params_file(folder / 'robot.yaml', truth)
    domain = fresh_domain()
    base = str(CONFIG / 'llrr.yaml')
    played = {}
    with node_process(plant_argv(*params_args(CONFIG / 'llrr.yaml', moved)), domain,
                      log=folder / 'plant.log'), Harness(domain) as harness:
        states: list[object] = []
        harness.node.create_subscription(JointState, '/joint_states', states.append, 10)
        harness.spin_until(lambda: states, timeout=120)  # room for a cold kernel compile
        for name, seconds, seed in (('train', TRAINING, 0), ('check', VALIDATION, 2)):
            _llrr(domain, 'reset')  # the profile starts at rest in the initial pose
            played[name] = _llrr(domain, 'excite', '--params', base, '--duration',
                                 str(seconds), '--seed', str(seed), '--play', '--bag',
                                 str(folder / name)).stdout
    return {'truth': truth, 'folder': folder, 'played': played, 'domain': domain}


@pytest.fixture(scope='module')
def identified(live_bags: dict[str, Any]) -> dict[str, Any]:
    folder = live_bags['folder']
    out = _llrr(live_bags['domain'], 'identify', str(folder / 'train'), '--params',
                str(CONFIG / 'llrr.yaml'), '--validate', str(folder / 'check'), '-o',
                str(folder / 'identified.yaml')).stdout
    estimates = {m[1]: (float(m[2]), float(m[3])) for m in re.finditer(
        r'^((?:hip|knee|ankle)\.\w+) +(\S+) +(\S+) +\S+$', out, re.MULTILINE)}
    return {'out': out, 'estimates': estimates}


def is_subsequence(items, sequence) -> bool:
    """Whether ``items`` occur in ``sequence`` in their order (not necessarily adjacent)."""
    rest = iter(sequence)
    return all(any(item == other for other in rest) for item in items)


def test_play_records_every_row_of_the_designed_profile_in_order(live_bags):
    from llrr_sim.identify.recording import load_recording

    folder = live_bags['folder']
    # The profile's rows come every 10 ms: that is the rate it sends at, not --rate's 20 Hz.
    assert re.search(r'^publishing on .* at 100 Hz', live_bags['played']['train'],
                     re.MULTILINE), live_bags['played']['train']
    rows = np.loadtxt(folder / 'train.csv', delimiter=',', skiprows=1)  # what --play wrote
    assert rows[-1, 0] >= TRAINING - 0.1
    _, messages = read_with_rosbags(folder / 'train')
    sent = {j: [(t, deserialize(raw, FLOAT64).data)
                for topic, t, raw in messages if topic == f'/{j}/voltage'] for j in JOINT_NAMES}
    for j, joint in enumerate(JOINT_NAMES):
        values = [v for _, v in sent[joint]]
        # every row of the profile, in order (the 20 Hz re-sends fall on rows), the last
        # row held one re-send period as llrr pub holds it, then 0 V
        np.testing.assert_array_equal(values[:len(rows)], rows[:, 1 + j])
        np.testing.assert_array_equal(values[len(rows):], [rows[-1, 1 + j], 0.0])
    # The bag holds the plant's states from before the first command to after the last.
    # (How long the play took and how densely the states cover it depend on the machine's
    # load: bench/bench_ros_plant_node.py measures the pacing.)
    state_times = np.array([t for topic, t, _ in messages if topic == '/joint_states'])
    assert state_times[0] < sent['hip'][0][0] and state_times[-1] > sent['hip'][-1][0]
    recording = load_recording(folder / 'train')  # llrr identify's reading step
    # Each state holds a voltage that was played, in the order played, whatever the timing.
    held = [float(v) for v in recording.voltage[:-1, 0]]
    changes = [v for k, v in enumerate(held) if k == 0 or v != held[k - 1]]
    assert is_subsequence([v for v in changes if v != 0.0], rows[:, 1]), changes
    assert len(set(changes) & set(rows[:, 1])) >= 2


def test_excite_raises_the_publish_rate_for_the_recording_and_identify_uses_telemetry(
        live_bags, identified):
    from llrr_sim.identify.recording import APPLIED, load_recording

    for played in live_bags['played'].values():
        assert 'publish_rate raised from 100 to 1000 Hz' in played
    recording = load_recording(live_bags['folder'] / 'train')
    assert recording.period == pytest.approx(1e-3, rel=1e-6)
    # Not a second's margin: at load the plant's simulated time falls behind the wall clock
    # that paces the commands (57 s of stamps for 60 s of excitation at load 10).
    assert recording.duration > 0.5 * TRAINING
    assert recording.voltage_source == APPLIED
    assert f'voltages: {APPLIED}' in identified['out']
    # The coarse fit says which of its starts it went on from.
    assert re.search(r'^going on from the .* \([123] of 3 starts tried\)$',
                     identified['out'], re.MULTILINE), identified['out']


def test_live_calibration_is_within_5_percent_and_3_sigma_with_honest_sigmas(
        live_bags, identified):
    truth = live_bags['truth']
    estimates = identified['estimates']
    assert len(estimates) >= 15, identified['out']
    ratios = []
    for name, (value, sigma) in estimates.items():
        if name not in truth:
            continue  # identified at its base value (Table 2 is the truth there)
        error = value - truth[name]
        assert abs(error) <= 0.05 * abs(truth[name]), (name, value, truth[name])
        assert abs(error) <= 3.0 * sigma, (name, value, sigma, truth[name])
        ratios.append(error / sigma)
    # Not confidently wrong: the errors are no larger than the sigmas say. (Not asserted:
    # a mean square of at least 0.1. The twin's bags are exact floats: the fit can reach
    # values 1e-11 to 1.2e-7 of themselves off, below the fit's resolution (1e-6 of each
    # value, the sigmas' floor); a mean square near 1 needs a robot's sensors. On a bag
    # where the fit stops at its limit it was 1.4-2.1.)
    assert float(np.mean(np.square(ratios))) <= 4.0, ratios


def test_live_validation_is_within_1_5_times_the_noise_floor_of_a_robot(identified):
    """The validation bag (another excitation) is predicted within 1.5x a robot's noise floor.

    The twin publishes exact floats: the noise floor ``llrr identify`` prints for its bags
    is the signals' own curvature (1e-7 rad, 1e-4 A), which any parameter error exceeds. The
    floor that matters is that of the robot the calibration is for: a 4096-count encoder
    behind the 19:1 gearbox (grid / sqrt(12)) and 0.02 A of current noise (as
    ``identify.synthetic.Sensors`` model it).
    """
    from llrr_sim.identify.synthetic import Sensors

    sensors = Sensors()
    position_floor = 2.0 * np.pi / (sensors.encoder_counts * 19.0) / np.sqrt(12.0)
    out = identified['out']
    rows = re.findall(r'^ +(?:hip|knee|ankle) +(\S+) +\S+ +\S+ +(\S+)',
                      out[out.index('validation: joint'):], re.MULTILINE)[:3]
    assert len(rows) == 3, out
    for position_rms, current_rms in rows:
        assert float(position_rms) <= 1.5 * position_floor, out
        assert float(current_rms) <= 1.5 * sensors.current_noise, out
