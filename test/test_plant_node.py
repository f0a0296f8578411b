"""The plant node as a separate process, driven through its topics, services and parameters.

Expected values come from the model run offline (:func:`simulate`, :class:`Simulator`) on
the parameters read from the same files, compared at every published sample.
"""

from __future__ import annotations

import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from rosharness import CONFIG, Harness, fresh_domain, node_process, ros_env, script

pytestmark = pytest.mark.ros

FIG5_FILES = (CONFIG / 'llrr.yaml', CONFIG / 'paper_fig5.yaml')
STEP = 0.001  # config/llrr.yaml
PER_PUBLISH = 10  # 100 Hz
HIP_STEP = {'hip': 10.0, 'knee': 0.0, 'ankle': 0.0}
EXACT = 1e-9


def plant_argv(*ros_args: str) -> list[str]:
    return [script('llrr-plant'), '--ros-args', *ros_args]


def params_args(*files: Path, **overrides: object) -> list[str]:
    args = [a for f in files for a in ('--params-file', str(f))]
    for name, value in overrides.items():
        args += ['-p', f'{name}:={value}']
    return args


def file_params(files, **changes):
    from llrr_sim.model.params import from_flat
    from llrr_sim.paramfile import load_params_files

    return from_flat({**load_params_files(files), **changes})


class PlantProbe:
    """The test side: a PlantClient plus everything the plant published, checked finite."""

    def __init__(self, domain: int) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray, String

        from llrr_msgs_py.conversions import joint_arrays, seconds, telemetry_rows
        from llrr_msgs_py.qos import CLOCK_QOS, DESCRIPTION_QOS, STATE_QOS
        from llrr_sim.client import PlantClient

        self.harness = Harness(domain)
        node = self.harness.node
        self.client = PlantClient(node, self.harness.executor, timeout=15.0)
        self.states: list = []
        self.motors: list = []
        self.telemetry: dict = {}
        self.telemetry_log: list = []  # (publisher's wall time, rows)
        self.clock: list[tuple[float, float]] = []
        self.diagnostics: list = []
        self.descriptions: list[str] = []

        def on_state(msg, info) -> None:
            arrays = joint_arrays(msg)
            for values in (arrays.position, arrays.velocity, arrays.effort):
                assert np.all(np.isfinite(values)), f'non-finite joint_states {msg}'
            self.states.append((info['source_timestamp'] * 1e-9, arrays))

        def on_telemetry(msg, info) -> None:
            rows = telemetry_rows(msg)
            assert all(np.all(np.isfinite(v)) for k, v in rows.items() if k != 'command')
            self.telemetry = rows
            self.telemetry_log.append((info['source_timestamp'] * 1e-9, rows))

        deep = QoSProfile(depth=1000, reliability=STATE_QOS.reliability)
        node.create_subscription(JointState, 'joint_states', on_state, deep)
        node.create_subscription(
            JointState, 'motor_states',
            lambda m, info: self.motors.append((info['source_timestamp'] * 1e-9,
                                                joint_arrays(m))), deep)
        node.create_subscription(Float64MultiArray, 'telemetry', on_telemetry, deep)
        node.create_subscription(
            Clock, '/clock', lambda m: self.clock.append((time.monotonic(), seconds(m.clock))),
            CLOCK_QOS)
        node.create_subscription(DiagnosticArray, '/diagnostics',
                                 self.diagnostics.append, STATE_QOS)
        node.create_subscription(String, 'robot_description',
                                 lambda m: self.descriptions.append(m.data), DESCRIPTION_QOS)

    def latest(self):
        return self.states[-1][1] if self.states else None

    def spin(self, seconds: float) -> None:
        self.harness.spin_for(seconds)

    def wait_command(self, volts: dict[str, float]) -> None:
        wanted = [volts[j] for j in ('hip', 'knee', 'ankle')]
        self.client.spin_until(
            lambda: 'command' in self.telemetry and
            np.array_equal(self.telemetry['command'], wanted), what=f'command {wanted}')

    def run_steps(self, count: int) -> tuple[list, list, list]:
        """Step ``count`` while paused; return the states, motor states and telemetry rows
        of every new sample, the last one at the last step (the paused plant re-publishes
        its current sample meanwhile: repeats are dropped)."""
        start = self.latest().time
        for log in (self.states, self.motors, self.telemetry_log):
            log.clear()
        self.client.step(count)
        self.spin(0.1)
        self.client.spin_until(
            lambda: bool(self.states and self.motors and self.telemetry_log)
            and self.motors[-1][1].time >= self.states[-1][1].time
            and self.telemetry_log[-1][0] >= self.states[-1][0],
            what='the newest sample on every topic')
        # A sample's motor_states carry its stamp; its telemetry (no stamp) is the first
        # written at or after its joint_states (the plant writes motor_states, joint_states,
        # telemetry). Not by position in the logs: a repeat's messages can fall on both sides
        # of the clearing above.
        states, motors, telemetry = [], [], []
        for written, state in self.states:
            if state.time > (states[-1].time if states else start):
                motor = next(m for _, m in self.motors if m.time == state.time)
                states.append(state)
                motors.append(motor)
                telemetry.append(next(rows for w, rows in self.telemetry_log if w >= written))
        assert states[-1].time == pytest.approx(start + count * STEP, abs=1e-12)
        return states, motors, telemetry

    def sim_rate(self, seconds: float) -> float:
        """Simulated seconds per wall second over ``seconds``: the slope of the samples'
        simulated time against the plant's publish time (DDS source timestamps)."""
        self.spin(0.2)
        self.states.clear()
        self.spin(seconds)
        wall = np.array([w for w, _ in self.states])
        return float(np.polyfit(wall - wall[0], [a.time for _, a in self.states], 1)[0])

    def close(self) -> None:
        self.harness.close()


@contextmanager
def running_plant(log: Path, *ros_args: str) -> Iterator[PlantProbe]:
    domain = fresh_domain()
    with node_process(plant_argv(*ros_args), domain, log=log) as proc:
        probe = PlantProbe(domain)
        try:
            probe.client.wait_for_command_subscribers()
            probe.client.spin_until(probe.latest, what='first joint_states')
            yield probe
        except Exception:
            print(log.read_text(errors='replace')[-4000:])
            raise
        finally:
            probe.close()
        assert proc.poll() is None, 'plant exited early'


def reference_run(params, volts, chunks: int, changed=None, after: int = 0):
    """Step a Simulator ``chunks`` publish periods at ``volts`` (then ``set_params(changed)``
    and ``after`` more), sampling at every publish boundary as the plant publishes."""
    from llrr_sim.model.simulator import Simulator

    sim = Simulator(params, STEP)
    samples = []
    for index in range(chunks + after):
        if index == chunks and changed is not None:
            sim.set_params(changed)
        sim.advance(volts, PER_PUBLISH)
        samples.append(sim.sample())
    return samples


def assert_every_sample(states, motors, telemetry, expected) -> None:
    """Joint and motor states and telemetry at every sample, against model samples."""
    assert [round(s.time / STEP) for s in states] == [round(e.time / STEP) for e in expected]
    for field, got in (('position', 'position'), ('velocity', 'velocity'),
                       ('effort', 'effort')):
        np.testing.assert_allclose([getattr(s, got) for s in states],
                                   [getattr(e, field) for e in expected], rtol=0, atol=EXACT)
    for field, got in (('motor_position', 'position'), ('motor_velocity', 'velocity'),
                       ('current', 'effort')):
        np.testing.assert_allclose([getattr(m, got) for m in motors],
                                   [getattr(e, field) for e in expected], rtol=0, atol=EXACT)
    for field in ('friction_torque', 'stuck', 'at_limit', 'voltage', 'saturated'):
        np.testing.assert_allclose([rows[field] for rows in telemetry],
                                   [np.asarray(getattr(e, field), float) for e in expected],
                                   rtol=0, atol=EXACT, err_msg=field)


@pytest.fixture(scope='module')
def paused_plant(tmp_path_factory) -> Iterator[tuple[PlantProbe, tuple[Path, ...]]]:
    tmp = tmp_path_factory.mktemp('paused_plant')
    overlay = tmp / 'friction.yaml'
    overlay.write_text('llrr_plant:\n  ros__parameters:\n    hip:\n'
                       '      viscous_friction: 2.0\n')
    files = (*FIG5_FILES, overlay)
    with running_plant(tmp / 'plant.log', *params_args(
            *files, start_paused='true', command_timeout=0.0)) as probe:
        yield probe, files


def start_from_rest(probe: PlantProbe, volts: dict[str, float]) -> None:
    probe.client.trigger('~/reset')
    probe.client.spin_until(lambda: probe.latest().time == 0.0, what='the reset state')
    probe.client.publish_voltages(volts)
    probe.wait_command(volts)


def test_hip_step_follows_the_offline_simulator_at_every_sample(paused_plant):
    from llrr_sim.model.simulator import simulate

    probe, files = paused_plant
    start_from_rest(probe, HIP_STEP)
    np.testing.assert_array_equal(probe.latest().position, [0.0, 0.0, 0.0])  # paper_fig5.yaml
    # Two calls of 50 samples each: a burst never exceeds the publishers' depth of 100.
    first, second = probe.run_steps(50 * PER_PUBLISH), probe.run_steps(50 * PER_PUBLISH)
    states, motors, telemetry = (a + b for a, b in zip(first, second, strict=True))
    expected = simulate(file_params(files), np.array([10.0, 0.0, 0.0]), 1.0, 100.0, STEP)
    assert abs(expected.position[-1, 0]) > 0.05, 'the reference hip barely moves'
    assert [round(s.time / STEP) for s in states] == [round(t / STEP) for t in expected.time[1:]]
    for field in ('position', 'velocity', 'effort'):
        np.testing.assert_allclose([getattr(s, field) for s in states],
                                   getattr(expected, field)[1:], rtol=0, atol=EXACT)
    # Motor side and telemetry against the stepping model, which also has the friction.
    assert_every_sample(states, motors, telemetry,
                        reference_run(file_params(files), [10.0, 0.0, 0.0], 100))
    # The file's hip.viscous_friction reached the model: the default friction differs.
    default = simulate(file_params(files, **{'hip.viscous_friction': 1.2}),
                       np.array([10.0, 0.0, 0.0]), 1.0, 100.0, STEP)
    assert np.max(np.abs(default.position[:, 0] - expected.position[:, 0])) > 1e-2


def test_step_set_step_equals_set_params_and_reaches_the_ankle(paused_plant):
    probe, files = paused_plant
    volts = {'hip': 10.0, 'knee': 0.0, 'ankle': -6.0}
    change = {'hip.mass': 2.0, 'ankle.viscous_friction': 3.0}
    start_from_rest(probe, volts)
    try:
        before = probe.run_steps(20 * PER_PUBLISH)
        probe.client.set_parameters(change)
        after = probe.run_steps(20 * PER_PUBLISH)
    finally:
        probe.client.set_parameters({'hip.mass': 3.2, 'ankle.viscous_friction': 1.2})
    states, motors, telemetry = (a + b for a, b in zip(before, after, strict=True))
    params, list_volts = file_params(files), [volts[j] for j in ('hip', 'knee', 'ankle')]
    expected = reference_run(params, list_volts, 20, file_params(files, **change), 20)
    assert_every_sample(states, motors, telemetry, expected)
    # The ankle's own parameter is visible in the ankle: without it the ankle differs.
    hip_only = reference_run(params, list_volts, 20,
                             file_params(files, **{'hip.mass': 2.0}), 20)
    assert abs(hip_only[-1].position[2] - states[-1].position[2]) > 1e-4


def test_robot_description_is_republished_after_a_change(paused_plant):
    from llrr_sim.urdf import urdf

    probe, files = paused_plant
    original = urdf(file_params(files))
    probe.client.spin_until(lambda: probe.descriptions and probe.descriptions[-1] == original,
                            what='robot_description of the files\' parameters')
    count = len(probe.descriptions)
    try:
        probe.client.set_parameters({'ankle.length': 0.3})
        probe.client.spin_until(lambda: len(probe.descriptions) > count,
                                what='a new robot_description')
        assert probe.descriptions[-1] == urdf(file_params(files, **{'ankle.length': 0.3}))
        assert probe.descriptions[-1] != probe.descriptions[count - 1]
    finally:
        probe.client.set_parameters({'ankle.length': 0.33})
    probe.client.spin_until(lambda: probe.descriptions[-1] == original,
                            what='the original description back')


@pytest.mark.parametrize(('name', 'value', 'reason'), [
    ('hip.mass', -1.0, "'hip.mass' = -1.0: must be > 0"),
    ('hip.mass', float('nan'), 'must be finite'),
    ('hip.mass', 'heavy', 'must be a number'),
    ('knee.coulomb_friction', 5.0, 'must not exceed static_friction'),
    ('hip.viscous_friction', -0.5, 'out of range'),
    ('integration_step', 0.001, 'read-only'),
    ('publish_rate', 300.0, 'whole number'),
    ('gravity', [0.0, 9.81], 'must be a list of 3 numbers'),
])
def test_invalid_runtime_change_is_refused_and_publishing_goes_on(paused_plant, name, value,
                                                                   reason):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    probe, _ = paused_plant
    before = probe.client.get_parameters([name])
    # Sent as is (the llrr client would type-check 'heavy' itself): the plant must refuse.
    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    assert isinstance(request.parameters[0], ParameterMsg)
    response = probe.client._call(SetParameters, probe.client.service('~/set_parameters'),
                                  request)
    assert not response.results[0].successful
    assert reason in response.results[0].reason
    assert probe.client.get_parameters([name]) == before
    probe.states.clear()
    probe.spin(0.3)
    assert len(probe.states) >= 5, 'the plant stopped publishing'


def test_non_finite_and_huge_commands(paused_plant):
    probe, _ = paused_plant
    start_from_rest(probe, {'hip': 1e9, 'knee': -1e9, 'ankle': 0.0})
    probe.run_steps(20)
    np.testing.assert_array_equal(probe.telemetry['voltage'], [24.0, -24.0, 0.0])
    np.testing.assert_array_equal(probe.telemetry['saturated'], [1.0, 1.0, 0.0])
    probe.diagnostics.clear()
    for bad in (float('nan'), float('inf'), -float('inf')):
        probe.client.publish_voltages({'hip': bad})

    def rejected_count() -> int:
        for array in probe.diagnostics:
            for status in array.status:
                for kv in status.values:
                    if kv.key == 'rejected non-finite' and int(kv.value) >= 3:
                        return int(kv.value)
        return 0

    probe.client.spin_until(rejected_count, timeout=5.0, what='3 rejected commands reported')
    assert probe.telemetry['command'][0] == 1e9, 'a non-finite command replaced the held one'
    probe.run_steps(20)  # the states are checked finite as they arrive
    assert probe.telemetry['voltage'][0] == 24.0
    saturation = [s for a in probe.diagnostics for s in a.status if s.name.endswith('saturation')]
    assert saturation and 'hip' in saturation[-1].message


def test_voltages_sets_all_three_in_one_step_and_a_bad_message_changes_nothing(paused_plant):
    from std_msgs.msg import Float64MultiArray

    from llrr_msgs_py.qos import COMMAND_QOS

    probe, files = paused_plant
    publisher = probe.harness.node.create_publisher(Float64MultiArray, 'voltages', COMMAND_QOS)
    probe.client.spin_until(lambda: publisher.get_subscription_count() > 0, what='voltages')
    start_from_rest(probe, {'hip': 0.0, 'knee': 0.0, 'ankle': 0.0})
    publisher.publish(Float64MultiArray(data=[6.0, -4.0, 3.0]))
    probe.wait_command({'hip': 6.0, 'knee': -4.0, 'ankle': 3.0})
    assert_every_sample(*probe.run_steps(3 * PER_PUBLISH),
                        reference_run(file_params(files), [6.0, -4.0, 3.0], 3))

    def rejected() -> int:
        counts = [int(kv.value) for array in probe.diagnostics for status in array.status
                  for kv in status.values if kv.key == 'rejected non-finite']
        return counts[-1] if counts else -1

    probe.diagnostics.clear()
    probe.client.spin_until(lambda: rejected() >= 0, what='a watchdog diagnostic')
    before = rejected()
    for bad in ([1.0, 2.0], [1.0, float('nan'), 2.0]):
        publisher.publish(Float64MultiArray(data=bad))
    probe.client.spin_until(lambda: rejected() == before + 2, timeout=5.0,
                            what='2 rejected voltages messages reported')
    probe.run_steps(PER_PUBLISH)
    np.testing.assert_array_equal(probe.telemetry['command'], [6.0, -4.0, 3.0])


def test_paced_run_watchdog_per_joint_pause_resume_and_real_time_factor(tmp_path):
    """What timing cannot change: a paced plant never runs ahead of real_time_factor, the
    watchdog zeroes a command sent once and keeps one that is re-sent, pause freezes the
    simulated time. How closely it keeps the pace, and when the watchdog fires, depend on the
    machine's load: bench/bench_ros_plant_node.py measures the pacing, test_twin_runtime.py
    the watchdog's timing on a fake clock."""
    from llrr_sim.client import ClientError

    timeout = 0.3  # command_timeout
    log = tmp_path / 'plant.log'
    with running_plant(log, *params_args(*FIG5_FILES, command_timeout=timeout)) as probe:
        assert probe.sim_rate(2.0) < 1.05  # the upper bound holds however busy the machine
        probe.telemetry_log.clear()
        hip_at_rest = probe.latest().position[0]
        probe.client.publish_voltages({'knee': -3.0})  # once

        def rows():
            return [(t, r['command'][0], r['command'][1]) for t, r in probe.telemetry_log]

        def knee_zeroed():
            knee = [command for _, _, command in rows()]
            return -3.0 in knee and 0.0 in knee[knee.index(-3.0):]

        deadline = time.monotonic() + 60.0
        while not knee_zeroed() and time.monotonic() < deadline:
            probe.client.publish_voltages({'hip': 10.0})  # every 50 ms: never timed out
            probe.spin(0.05)
        assert knee_zeroed(), rows()
        # The hip was still fed when the knee, sent once, had timed out, and it moved up.
        knee = [(t, command) for t, _, command in rows()]
        on = next(k for k, (_, command) in enumerate(knee) if command == -3.0)
        knee_off = next(t for t, command in knee[on:] if command == 0.0)
        assert any(hip == 10.0 for t, hip, _ in rows() if t >= knee_off), rows()
        assert probe.latest().position[0] > hip_at_rest, 'the fed hip did not move'
        probe.client.spin_until(lambda: any(
            s.name.endswith('watchdog') and s.level == b'\x01' and 'knee' in s.message
            for a in probe.diagnostics for s in a.status), timeout=30.0,
            what='a watchdog warning for the knee')

        with pytest.raises(ClientError, match='not paused'):
            probe.client.step(10)
        answer = probe.client.trigger('~/pause')
        paused_at = float(answer.split('t = ')[1].split()[0])
        # States stamped up to the pause may still be on their way (at load, for longer than
        # any fixed wait); none stamped after it may come. A running plant would pass it
        # within these 0.5 s at any speed.
        probe.spin(0.5)
        assert probe.latest().time <= paused_at + 1e-9, (probe.latest().time, answer)
        probe.client.trigger('~/resume')
        probe.client.set_parameters({'real_time_factor': 0.5})
        assert probe.sim_rate(2.0) < 0.525

        probe.client.trigger('~/reset')
        probe.client.spin_until(lambda: probe.latest().time < 0.05, what='the reset state')
        assert np.all(np.abs(probe.latest().position) < 0.05)
    ready = [line for line in log.read_text().splitlines() if 'ready:' in line]
    assert len(ready) == 1, ready
    for fact in ('/llrr_plant', 'namespace /', '1000 Hz', '100 Hz', 'llrr.yaml',
                 'paper_fig5.yaml'):
        assert fact in ready[0]


def test_full_speed_publishes_the_simulated_time_on_clock(tmp_path):
    # How much faster than real time it runs depends on the machine (bench_model_plant.py).
    with running_plant(tmp_path / 'plant.log', *params_args(
            *FIG5_FILES, real_time_factor=0.0)) as probe:
        probe.client.spin_until(lambda: len(probe.clock) >= 2, what='two /clock messages')
        simulated = [sim for _, sim in probe.clock]
        assert simulated[-1] > simulated[0] and simulated == sorted(simulated)
        probe.client.spin_until(lambda: probe.latest() is not None and
                                probe.latest().time >= simulated[-1], what='a joint state')


def test_pre_serialized_states_are_the_bytes_of_the_messages_they_stand_for():
    """The plant publishes patched CDR templates: each must deserialize to the message built
    field by field (llrr_msgs_py.conversions). Bytes are not compared: CDR leaves its
    alignment padding unwritten, so two serializations of one message may differ there."""
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from llrr_msgs_py.conversions import (
        TELEMETRY_FIELDS,
        joint_arrays,
        joint_state,
        seconds,
        stamp,
        telemetry,
        telemetry_rows,
    )
    from llrr_msgs_py.serialized import ClockBytes, JointStateBytes, TelemetryBytes

    rng = np.random.default_rng(12)
    states, rows_cdr, clock = JointStateBytes(), TelemetryBytes(), ClockBytes()
    for time_s in (0.0, 0.001, 1.9999999995, 3599.25, float(rng.uniform(0, 1e5))):
        arrays = rng.normal(size=(3, 3)) * 10.0 ** rng.integers(-300, 300, size=(3, 3))
        packed = states.pack(time_s, *arrays)
        assert deserialize_message(packed, JointState) == joint_state(time_s, *arrays)
        back = joint_arrays(deserialize_message(packed, JointState))
        assert back.time == seconds(stamp(time_s))
        for got, sent in zip((back.position, back.velocity, back.effort), arrays, strict=True):
            np.testing.assert_array_equal(got, sent)
        rows = {f: rng.normal(size=3) for f in TELEMETRY_FIELDS}
        rows['stuck'] = rng.random(3) < 0.5  # flags go out as 0.0 / 1.0
        packed = rows_cdr.pack(rows)
        assert deserialize_message(packed, Float64MultiArray) == telemetry(rows)
        for field, values in telemetry_rows(deserialize_message(packed, Float64MultiArray)
                                            ).items():
            np.testing.assert_array_equal(values, np.asarray(rows[field], dtype=float))
        assert deserialize_message(clock.pack(time_s), Clock).clock == stamp(time_s)


def run_plant(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([script('llrr-plant'), *args], capture_output=True, text=True,
                          timeout=60, env=ros_env(fresh_domain()))


@pytest.mark.parametrize('args', [['--help'], ['--ros-args', '--help']])
def test_help_lists_every_parameter_without_starting_a_node(args):
    from llrr_sim.twin.config import PARAMETER_SPECS

    result = run_plant(*args)
    assert result.returncode == 0 and result.stderr == ''
    for spec in PARAMETER_SPECS:
        assert f'\n  {spec.name}: {spec.kind.value}' in result.stdout, spec.name
    assert 'hip.mass: double [kg], default 3.2, > 0' in result.stdout
    assert 'examples:' in result.stdout and 'docs/interface.md' in result.stdout


@pytest.mark.parametrize(('args', 'message'), [
    (['--params-file', 'missing.yaml'],
     'llrr-plant: error: cannot read params file missing.yaml: No such file or directory'),
    (['-p', 'hip.masss:=2.0'], "llrr-plant: error: unknown parameter 'hip.masss' from "
                               '-p hip.masss:=2.0 (did you mean hip.mass?)'),
    (['-p', 'hip.mass:=heavy'], "llrr-plant: error: parameter 'hip.mass' = 'heavy': "
                                'must be a number'),
    (['-p', 'hip.mass=2'], "llrr-plant: error: -p 'hip.mass=2': expected NAME:=VALUE"),
])
def test_bad_command_line_exits_2_with_one_line(args, message):
    result = run_plant('--ros-args', *args)
    assert (result.returncode, result.stderr.strip()) == (2, message)


def test_unknown_or_invalid_in_a_params_file_names_it_and_shared_sections_are_fine(tmp_path):
    typo = tmp_path / 'typo.yaml'
    typo.write_text('llrr_plant:\n  ros__parameters:\n    hip:\n      masss: 2.0\n')
    result = run_plant('--ros-args', '--params-file', str(typo))
    assert result.returncode == 2
    assert result.stderr.strip() == (
        f"llrr-plant: error: unknown parameter 'hip.masss' from params file {typo} "
        "(section 'llrr_plant') (did you mean hip.mass?)")
    bad = tmp_path / 'bad.yaml'
    bad.write_text('llrr_plant:\n  ros__parameters:\n    hip:\n      mass: -1.0\n')
    result = run_plant('--ros-args', *params_args(CONFIG / 'llrr.yaml', bad))
    assert result.returncode == 2
    assert result.stderr.strip() == "llrr-plant: error: parameter 'hip.mass' = -1.0: must be > 0"


def test_a_section_shared_with_other_nodes_only_warns(tmp_path):
    shared = tmp_path / 'shared.yaml'
    shared.write_text("/**:\n  ros__parameters:\n    bag_path: bags/x\n    use_sim_time: false\n"
                      "llrr_plant:\n  ros__parameters:\n    publish_rate: 50.0\n")
    log = tmp_path / 'plant.log'
    with node_process(plant_argv('--params-file', str(shared)), fresh_domain(), log=log) as proc:
        deadline = time.monotonic() + 30.0
        while 'ready:' not in log.read_text() and proc.poll() is None \
                and time.monotonic() < deadline:
            time.sleep(0.1)
        text = log.read_text()
    assert 'ready:' in text and 'publishing at 50 Hz' in text, text
    assert f"ignoring parameter 'bag_path' from params file {shared} (section '/**')" in text


#: rclpy's parameter services (rclpy.parameter_service.ParameterService).
PARAMETER_SERVICES = ('describe_parameters', 'get_parameter_types', 'get_parameters',
                      'list_parameters', 'set_parameters', 'set_parameters_atomically')


@pytest.mark.parametrize('module, node_class, ros_args', [
    ('plant_node', 'PlantNode', []), ('controller_node', 'ControllerNode', []),
    ('recorder_node', 'RecorderNode', ['-p', 'bag_path:={tmp}/bag']),
    ('shadow_node', 'ShadowNode', [])])
def test_the_parameter_services_are_created_last(tmp_path, module, node_class, ros_args):
    """``llrr`` takes a node showing ``~/get_parameters`` as up, and a service it then lacks
    for ``ABSENCE_SETTLE`` as missing (client.plant._Absence): rclpy's default creates them
    first, seconds before the plant (loading its kernels) created ``~/resume``, and
    ``llrr resume`` right after a start said ``no such service``."""
    import importlib

    import rclpy
    from rclpy.context import Context

    cls = getattr(importlib.import_module(f'llrr_sim.nodes.{module}'), node_class)
    context = Context()
    rclpy.init(context=context, domain_id=fresh_domain(),
               args=['--ros-args', *(a.format(tmp=tmp_path) for a in ros_args)])
    try:
        node = cls(context=context)
        created = [service.srv_name.rsplit('/', 1)[1] for service in node.services]
        node.destroy_node()
    finally:
        context.try_shutdown()
    own = [i for i, name in enumerate(created) if name not in PARAMETER_SERVICES]
    parameters = [i for i, name in enumerate(created) if name in PARAMETER_SERVICES]
    assert own and len(parameters) == len(PARAMETER_SERVICES), created
    assert min(parameters) > max(own), created
