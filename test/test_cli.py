"""The ``llrr`` command as a user runs it: separate processes against a running plant."""

from __future__ import annotations

import itertools
import re
import signal
import subprocess

import numpy as np
import pytest
from bag_helpers import FLOAT64, deserialize, read_with_rosbags
from rosharness import (
    CONFIG,
    ROOT,
    Harness,
    fresh_domain,
    held_domain,
    node_process,
    ros_env,
    script,
)
from test_plant_node import FIG5_FILES, STEP, params_args, plant_argv

from llrr_msgs_py.conversions import TELEMETRY_FIELDS
from llrr_sim.cli.demo import RECORDED_FIRST
from llrr_sim.cli.main import retype_command
from llrr_sim.twin.config import PARAMETER_SPECS

pytestmark = pytest.mark.ros


def llrr(domain: int, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    """Run ``llrr`` and return what it did; one that outlives ``timeout`` fails the test with
    the Python stacks of all its threads (faulthandler on SIGABRT): where it hung."""
    argv = [script('llrr'), '--timeout', '10', *args]
    with subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          env=ros_env(domain, PYTHONFAULTHANDLER='1'), cwd=ROOT) as proc:
        try:
            out, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGABRT)
            out, err = proc.communicate()
            pytest.fail(f'{" ".join(args)}: still running after {timeout:g} s; '
                        f'stdout: {out!r}; its stacks: {err}')
    assert 'Traceback' not in err, err
    return subprocess.CompletedProcess(argv, proc.returncode, out, err)


def reference(files, voltage, duration):
    """The offline simulator's run with the params files (published at 100 Hz)."""
    from llrr_sim.model.params import from_flat
    from llrr_sim.model.simulator import simulate
    from llrr_sim.paramfile import load_params_files

    return simulate(from_flat(load_params_files(files)), np.array(voltage), duration, 100.0,
                    STEP)


def times_echoed(output: str) -> list[float]:
    return [float(t) for t in re.findall(r'^t=([0-9.]+)', output, re.MULTILINE)]


@pytest.fixture(scope='module')
def plant_domain(tmp_path_factory):
    log = tmp_path_factory.mktemp('cli') / 'plant.log'
    with held_domain() as domain, node_process(
            plant_argv(*params_args(*FIG5_FILES, start_paused='true')), domain, log=log):
        yield domain


def test_param_set_get_and_refusal(plant_domain):
    done = llrr(plant_domain, 'param', 'set', 'hip.mass', '5')  # an int for a double
    assert done.returncode == 0, done.stderr
    assert llrr(plant_domain, 'param', 'get', 'hip.mass').stdout.strip() == 'hip.mass = 5.0'
    refused = llrr(plant_domain, 'param', 'set', 'knee.length', '-0.1')
    assert refused.returncode == 2  # the caller's mistake, as for llrr-simulate
    assert refused.stderr.strip() == ("llrr param: error: llrr_plant refused knee.length: "
                                      "parameter 'knee.length' = -0.1: must be > 0")
    unknown = llrr(plant_domain, 'param', 'set', 'hip.mas', '5')
    assert unknown.returncode == 2 and unknown.stderr.strip() == (
        "llrr param: error: llrr_plant has no parameter 'hip.mas' (did you mean hip.mass?)")
    missing = llrr(plant_domain, 'param', 'get', 'nonexistent')
    assert missing.returncode == 2 and missing.stderr.strip() == (
        "llrr param: error: llrr_plant has no parameter 'nonexistent' "
        # the declared specs plus rclpy's use_sim_time and start_type_description_service
        f'(it has {len(PARAMETER_SPECS) + 2}; llrr param list shows them)')
    assert 'hip.mass' in llrr(plant_domain, 'param', 'list').stdout.split()
    heavy = llrr(plant_domain, 'param', 'set', 'hip.mass', 'heavy')  # llrr-simulate's words
    assert heavy.returncode == 2 and heavy.stderr.strip() == (
        "llrr param: error: parameter 'hip.mass' = 'heavy': must be a number")
    llrr(plant_domain, 'param', 'set', 'hip.mass', '3.2')


def test_step_reset_resume_pause_and_echo(plant_domain):
    assert llrr(plant_domain, 'reset').returncode == 0
    stepped = llrr(plant_domain, 'step', '100')
    assert stepped.returncode == 0 and 'stepping 100 integration steps' in stepped.stdout
    echoed = llrr(plant_domain, 'echo', '--count', '3')
    assert echoed.returncode == 0
    assert times_echoed(echoed.stdout) == [100 * STEP] * 3  # paused: republished, not advanced
    assert len(echoed.stdout.splitlines()) == 3 and 'position=[' in echoed.stdout
    assert llrr(plant_domain, 'resume').returncode == 0
    refused = llrr(plant_domain, 'step', '10')
    assert refused.returncode == 1 and 'not paused' in refused.stderr
    assert llrr(plant_domain, 'pause').returncode == 0
    later = times_echoed(llrr(plant_domain, 'echo', '--count', '2').stdout)
    assert later[0] == later[1] > 100 * STEP


def test_pub_holds_a_voltage_the_plant_applies(plant_domain):
    llrr(plant_domain, 'reset')
    with subprocess.Popen([script('llrr'), 'pub', 'knee', '-4'], env=ros_env(plant_domain),
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as pub:
        try:
            for _ in range(20):
                rows = llrr(plant_domain, 'echo', '--topic', 'telemetry', '--count', '1').stdout
                if 'command=[+0.000000 -4.000000 +0.000000]' in rows:
                    break
            else:
                pytest.fail(f'the plant never held -4 V on the knee: {rows}')
        finally:
            pub.send_signal(signal.SIGINT)  # Ctrl-C ends "until Ctrl-C" cleanly
            _, stderr = pub.communicate(timeout=20)
    assert pub.returncode == 0 and stderr == ''


class Telemetry:
    """The plant's telemetry ``command`` rows as received, in order (a harness of our own)."""

    def __init__(self, domain):
        from rclpy.qos import QoSProfile
        from std_msgs.msg import Float64MultiArray

        from llrr_msgs_py.conversions import telemetry_rows

        self.domain = domain
        self.harness = Harness(domain)
        self.commands = []
        self.harness.node.create_subscription(
            Float64MultiArray, '/telemetry',
            lambda m: self.commands.append(tuple(telemetry_rows(m)['command'])),
            QoSProfile(depth=1000))
        self.harness.spin_until(lambda: self.commands, timeout=30)

    def run(self, *argv, timeout=60):
        """Run ``llrr ARGV`` while receiving; return it completed."""
        with subprocess.Popen([script('llrr'), *argv], stdout=subprocess.PIPE, text=True,
                              stderr=subprocess.PIPE, env=ros_env(self.domain)) as proc:
            self.harness.spin_until(lambda: proc.poll() is not None, timeout=timeout)
            self.harness.spin_for(0.2)  # the last samples
            stdout, stderr = proc.communicate()
        assert 'Traceback' not in stderr, stderr
        return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)

    def runs(self, since):
        """Return ``(command, samples)`` runs of equal consecutive rows from index ``since``."""
        return [(c, len(list(g))) for c, g in itertools.groupby(self.commands[since:])]


@pytest.fixture
def telemetry(plant_domain):
    """The shared plant running paced (its telemetry then counts simulated time)."""
    assert llrr(plant_domain, 'resume').returncode == 0
    probe = Telemetry(plant_domain)
    try:
        yield probe
    finally:
        probe.harness.close()
        llrr(plant_domain, 'pause')


def test_pub_duration_is_the_pulse_the_plant_applies_then_0_volts(telemetry):
    start = len(telemetry.commands)
    done = telemetry.run('pub', 'hip', '1000', '--duration', '1.0')
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith('publishing on /hip/voltage at 20 Hz for 1 s, then 0 V')
    assert done.stderr.strip() == ("llrr pub: warning: 1000 V is beyond the plant's "
                                   'supply_voltage; it applies at most +-24 V')
    runs = telemetry.runs(start)
    # The pulse, then 0 V. (Its length in simulated time depends on how the busy machine
    # paced llrr pub and the plant against the wall clock: not asserted.)
    assert [c for c, _ in runs][-2:] == [(1000.0, 0.0, 0.0), (0.0, 0.0, 0.0)]


def test_ctrl_c_on_pub_sends_0_volts(telemetry):
    # The watchdog off: the 0 V can then only come from llrr pub's Ctrl-C, however late.
    domain = telemetry.domain
    assert llrr(domain, 'param', 'set', 'command_timeout', '0.0').returncode == 0
    try:
        start = len(telemetry.commands)
        with subprocess.Popen([script('llrr'), 'pub', 'knee', '-4'], env=ros_env(domain),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as pub:
            telemetry.harness.spin_until(
                lambda: (0.0, -4.0, 0.0) in telemetry.commands[start:], timeout=30)
            interrupted = len(telemetry.commands)
            pub.send_signal(signal.SIGINT)
            telemetry.harness.spin_until(lambda: pub.poll() is not None, timeout=20)
            telemetry.harness.spin_until(
                lambda: (0.0, 0.0, 0.0) in telemetry.commands[interrupted:], timeout=30)
            _, stderr = pub.communicate()
    finally:
        assert llrr(domain, 'param', 'set', 'command_timeout', '0.5').returncode == 0
    assert pub.returncode == 0 and stderr == ''


def test_pub_profile_reads_the_simulators_csv(tmp_path, telemetry):
    profile = tmp_path / 'profile.csv'
    profile.write_text('time,hip,knee,ankle\n0,1,2,3\n0.3,-1,0,0.5\n0.5,0,0,0\n')
    start = len(telemetry.commands)
    done = telemetry.run('pub', '--profile', str(profile), '--rate', '50')
    assert done.returncode == 0, done.stderr
    # A row is three messages, one per joint: the samples taken while they arrive show a
    # mix of two rows (one sample on a quiet machine, several at load). The rows come whole,
    # in the file's order; when each is sent is send_times' (tested above without ROS).
    assert_rows_in_order(telemetry.runs(start),
                         [(1.0, 2.0, 3.0), (-1.0, 0.0, 0.5), (0.0, 0.0, 0.0)])
    bad = tmp_path / 'bad.csv'
    bad.write_text('time,hip,knee\n0,1,2\n')
    refused = llrr(telemetry.domain, 'pub', '--profile', str(bad))
    assert refused.returncode == 2 and refused.stderr.startswith('llrr pub: error: ')


def assert_rows_in_order(runs, rows):
    """Assert that ``runs`` show every one of ``rows`` in order from the first on, with
    nothing between two rows but joint-by-joint mixes of them."""
    seen = [command for command, _ in runs]
    at = seen.index(rows[0])
    row = 0
    for command in seen[at:]:
        if row + 1 < len(rows) and command == rows[row + 1]:
            row += 1
        elif command != rows[row]:
            assert row + 1 < len(rows) and all(
                v in (before, after) for v, before, after
                in zip(command, rows[row], rows[row + 1], strict=True)), (command, seen)
    assert row == len(rows) - 1, seen


def test_every_command_of_short_publishers_is_in_the_bag(tmp_path, telemetry):
    """The recorder is in the graph before each ``llrr pub`` starts, and each waits for it.

    ``-w 2``: a new process may discover the plant a second before the recorder (measured
    here under load), and it cannot wait for a subscription it has not discovered.
    """
    bag, domain = tmp_path / 'short', telemetry.domain
    harness = telemetry.harness
    recorder = [script('llrr-recorder'), '--ros-args', '-p', f'bag_path:={bag}',
                '-p', "topics:=['hip/voltage', 'telemetry']"]
    sent = {}
    with node_process(recorder, domain, log=tmp_path / 'rec.log') as proc:
        harness.spin_until(lambda: harness.node.count_subscribers('/hip/voltage') >= 2,
                           timeout=30)
        for volts in range(1, 4):  # test_pub_recording: twelve with the default options
            done = llrr(domain, 'pub', '-w', '2', 'hip', str(volts), '--duration', '0.2')
            assert done.returncode == 0, done.stderr
            assert '(matched: /hip/voltage 2 of 2)' in done.stdout
            sent[float(volts)] = int(re.search(r'sent (\d+) commands', done.stdout)[1])
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0, (tmp_path / 'rec.log').read_text()
    _, messages = read_with_rosbags(bag)
    commands = [deserialize(d, FLOAT64).data for t, _, d in messages if t == '/hip/voltage']
    expected = [v for volts, n in sent.items() for v in [volts] * n + [0.0]]
    assert commands == expected  # every message of every publisher, in order
    hip_command = TELEMETRY_FIELDS.index('command') * 3  # rows of three joints
    applied = {float(deserialize(d, 'std_msgs/msg/Float64MultiArray').data[hip_command])
               for t, _, d in messages if t == '/telemetry'}
    assert set(sent) <= applied <= set(commands) | {0.0}  # the plant applied what we have


def test_send_times_are_the_rate_grid_and_the_profile_rows_before_the_end():
    from llrr_sim.cli.actions import send_times

    assert list(send_times(10, 0.25, (0.0, 0.05, 0.2, 0.3))) == [0.0, 0.05, 0.1, 0.2]
    assert list(send_times(20, 1.0, ())) == [k / 20 for k in range(20)]  # 1.0 is the end
    assert list(itertools.islice(send_times(20, None, (0.07,)), 4)) == [0.0, 0.05, 0.07, 0.1]


def test_the_rate_pub_says_is_the_rate_it_sends_at():
    from llrr_sim.cli.actions import send_rate, send_times

    rows = [k / 100 for k in range(300)]  # llrr excite's profile: a row every 10 ms
    assert send_rate(20, 3.05, rows) == pytest.approx(100.0)  # not the 20 Hz re-send rate
    assert len(list(send_times(20, 3.05, rows))) == 300 + 1  # the rows, and a re-send at 3 s
    assert send_rate(20, 2.0, ()) == 20.0  # a step: the re-sends only
    assert send_rate(50, 0.52, (0.0, 0.3, 0.5)) == pytest.approx(50.0)  # rows on the grid


def test_no_plant_is_a_one_line_error():
    result = subprocess.run([script('llrr'), '--timeout', '1', 'reset'], capture_output=True,
                            text=True, timeout=30, env=ros_env(fresh_domain()))
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [
        'llrr reset: error: timed out waiting for service /llrr_plant/reset '
        '(is llrr_plant running on this ROS_DOMAIN_ID?)']


def test_the_demos_hint_names_an_llrr_the_shell_finds(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    venv_llrr = tmp_path / '.venv' / 'bin' / 'llrr'
    venv_llrr.parent.mkdir(parents=True)
    venv_llrr.touch()
    assert retype_command(str(venv_llrr), None) == '.venv/bin/llrr'  # ./dev demo, no venv
    assert retype_command(str(venv_llrr), '/usr/bin/llrr') == '.venv/bin/llrr'  # another one
    assert retype_command(str(venv_llrr), str(venv_llrr)) == 'llrr'  # an activated venv
    assert retype_command('-c', None) == 'llrr'  # not started as the llrr script


def test_demo_records_the_papers_step_as_the_offline_simulator_predicts(tmp_path):
    bag = tmp_path / 'bags' / 'demo'
    domain = fresh_domain()
    result = subprocess.run(
        [script('llrr'), 'demo', '--duration', '0.5', '--bag', str(bag)], capture_output=True,
        text=True, timeout=90, env=ros_env(domain), cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert f'bag:  {bag}' in result.stdout and f'plot: {bag / "plot.png"}' in result.stdout
    assert (bag / 'plot.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    _, messages = read_with_rosbags(bag)
    first = {topic: min(t for name, t, _ in messages if name == topic)
             for topic in ('/hip/voltage', *RECORDED_FIRST)}
    assert max(first[t] for t in RECORDED_FIRST) < first['/hip/voltage'], \
        'the bag holds a command before the plant\'s first states'
    states = [deserialize(raw, 'sensor_msgs/msg/JointState')
              for topic, _, raw in messages if topic == '/joint_states']
    by_step = {round((s.header.stamp.sec + s.header.stamp.nanosec * 1e-9) / STEP):
               np.array(s.position) for s in states}
    expected = reference([CONFIG / 'llrr.yaml', CONFIG / 'paper_fig5.yaml'],
                         [10.0, 0.0, 0.0], 0.5)
    steps = [round(t / STEP) for t in expected.time]
    assert all(k in by_step for k in steps), 'the bag misses samples of the run'
    np.testing.assert_allclose([by_step[k] for k in steps], expected.position, atol=1e-3)
    assert abs(expected.position[-1, 0]) > 0.05


def test_demo_refuses_an_existing_bag(tmp_path):
    result = subprocess.run([script('llrr'), 'demo', '--bag', str(tmp_path)],
                            capture_output=True, text=True, timeout=30,
                            env=ros_env(fresh_domain()), cwd=ROOT)
    assert result.returncode == 2
    assert result.stderr.strip() == f'llrr demo: error: {tmp_path} exists already; ' \
        'choose another --bag'


def test_usage_errors_exit_2_without_traceback():
    result = subprocess.run([script('llrr'), 'pub', 'elbow', '1'], capture_output=True,
                            text=True, timeout=30)
    assert result.returncode == 2 and "invalid choice: 'elbow'" in result.stderr
    assert 'Traceback' not in result.stderr



def test_namespaced_plant_is_reached_with_namespace(tmp_path):
    domain = fresh_domain()
    argv = plant_argv(*params_args(*FIG5_FILES, start_paused='true'), '-r', '__ns:=/llrr')
    with node_process(argv, domain, log=tmp_path / 'plant.log'):
        assert llrr(domain, '--namespace', '/llrr', 'step', '20').returncode == 0
        # The plant's options go on either side of the command's name.
        echoed = llrr(domain, 'echo', '-n', '/llrr', '--count', '1').stdout
        assert times_echoed(echoed) == [20 * STEP]
        missing = llrr(domain, '--timeout', '1', 'reset')  # not in the root namespace
        assert missing.returncode == 1 and '/llrr_plant/reset' in missing.stderr
        # Long enough for this new process to discover the plant (seconds under load).
        silent = llrr(domain, '--timeout', '4', 'echo', '--count', '1')
        assert silent.returncode == 1 and silent.stderr.strip() == (
            'llrr echo: error: timed out waiting for a message on /joint_states '
            '(plants seen: /llrr/llrr_plant, use -n /llrr)')
