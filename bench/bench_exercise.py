"""Benchmark: ``llrr-exercise`` at 1 kHz control against the open-loop simulator.

Scenario: ``config/llrr.yaml`` + ``config/cpm_knee.yaml`` (Table 2, gravity, stick-slip
friction, hard stops; the CPM knee exercise, 3 repetitions, about 38 s; control at 1 kHz
at 0.5 ms and at the file's 1 ms integration step). Measured in the same
run:

* closed loop: :func:`llrr_sim.control.closed_loop.run_exercise` (the refusal checks, the
  compiled controller + safety monitor + plant loop);
* ``llrr-exercise`` in-process with ``--output`` and ``--report`` (adds parsing the files and
  writing about 38 000 CSV rows; the plot is left out: matplotlib alone takes ~1 s);
* open loop: :func:`llrr_sim.model.simulator.simulate` of the same duration and step with
  constant voltages, output at 1 kHz (the baseline).

Wall times are the best of ``--repeats`` (the machine is shared); CPU times are given too.

``--ros`` (``--ros-only``: nothing else): also the CPU share of the ``llrr-controller`` node
at 1 kHz beside the plant node it controls (plant publishing at 1 kHz, real time; the knee
exercise started by ``~/start``), from /proc over ``--ros-seconds``, on the caller's
``ROS_DOMAIN_ID``, with the command topics it used (its ``/diagnostics``); then, in its
place, of the floor of its traffic (:func:`floor_node`: per joint state the same
pre-serialized writes, one on ``voltages`` or one per ``<joint>/voltage``, nothing else)
over as long. With ``--before SRC`` (a source tree holding ``llrr_sim/`` and
``llrr_msgs_py/``: ``git archive main src | tar -x -C /tmp/main``, then ``/tmp/main/src``),
the controller runs ``--pairs`` times from this tree and from that one, alternating, each
beside a fresh plant from this tree; the floor once, at the end. The load average is printed
with every measurement (the machine is shared).

Run: ``. .venv/bin/activate && python bench/bench_exercise.py [--repeats N] [--ros]``.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from llrr_sim import loader
from llrr_sim.control.closed_loop import run_exercise
from llrr_sim.exercise import cli
from llrr_sim.model.simulator import simulate

ROOT = Path(__file__).resolve().parents[1]
FILES = [str(ROOT / 'config/llrr.yaml'), str(ROOT / 'config/cpm_knee.yaml')]
TARGET = 200.0


def best_of(repeats: int, run: Callable[[], object]) -> tuple[float, float]:
    """Return the best wall time and the best CPU time of ``repeats`` runs."""
    wall, cpu = math.inf, math.inf
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        run()
        wall = min(wall, time.perf_counter() - start)
        cpu = min(cpu, time.process_time() - start_cpu)
    return wall, cpu


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def ros_cpu(seconds: float, before: Path | None = None, pairs: int = 1) -> None:
    """Print the CPU share of plant and controller nodes during an exercise, then the floor's.

    With ``before`` (a source tree holding ``llrr_sim/`` and ``llrr_msgs_py/``), each of
    ``pairs`` pairs runs the controller from this tree, then from that one (the plant from
    this tree both times), so that a change is judged against the code before it in one run.
    """
    import rclpy

    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.setdefault('ROS_DOMAIN_ID', '81')
    trees = {'controller': env}
    if before is not None:
        source = before.resolve()
        trees['before'] = dict(env, PYTHONPATH=os.pathsep.join(
            str(source / package) for package in ('llrr_sim', 'llrr_msgs_py')))
    rclpy.init(domain_id=int(env['ROS_DOMAIN_ID']))
    try:
        runs = [(label, tree_env) for _ in range(pairs) for label, tree_env in trees.items()]
        for k, (label, controller_env) in enumerate(runs):
            _controller_run(label, env, controller_env, seconds, floor=k == len(runs) - 1)
    finally:
        rclpy.shutdown()


def _start_plant(env: dict[str, str]) -> subprocess.Popen[bytes]:
    bindir = Path(sys.executable).parent
    return subprocess.Popen([str(bindir / 'llrr-plant'), '--ros-args', *_params(),
                             '-p', 'publish_rate:=1000.0', '-p', 'start_paused:=true'],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _params() -> list[str]:
    return [arg for path in FILES for arg in ('--params-file', path)]


def _stop(*processes: subprocess.Popen[bytes]) -> None:
    for proc in processes:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)


def _controller_run(label: str, env: dict[str, str], controller_env: dict[str, str],
                    seconds: float, *, floor: bool) -> None:
    """Measure a controller (``controller_env``) beside a fresh plant, then (``floor``) the
    floor of its traffic (:func:`floor_node`) in its place beside the same plant."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from llrr_msgs_py.qos import DESCRIPTION_QOS, DIAGNOSTICS_QOS

    plant = _start_plant(env)
    controller = subprocess.Popen(
        [sys.executable, '-c', 'import sys; from llrr_sim.nodes.controller_node import main; '
         'sys.exit(main())', '--ros-args', *_params()],
        env=controller_env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    node = rclpy.create_node('bench_exercise')
    safety: list[str] = []
    node.create_subscription(String, '/llrr_controller/safety',
                             lambda msg: safety.append(msg.data), DESCRIPTION_QOS)
    commands: list[str] = []  # the controller's command topics, from its diagnostics
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda msg: commands.extend(
        v.value for s in msg.status for v in s.values if v.key == 'command topics'),
        DIAGNOSTICS_QOS)
    try:
        def call(service: str) -> str:
            client = node.create_client(Trigger, service)
            if not client.wait_for_service(timeout_sec=60.0):
                raise RuntimeError(f'no {service}')
            future = client.call_async(Trigger.Request())
            rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
            result = future.result()
            node.destroy_client(client)
            return f'{service}: {result.message if result else "no answer"}'

        # The paused plant is stale for the controller, which holds the leg; then run.
        call('/llrr_controller/reset_fault')
        time.sleep(0.5)
        print(call('/llrr_plant/resume'))
        time.sleep(0.5)
        print(call('/llrr_controller/reset_fault'))
        print(call('/llrr_controller/start'))
        commands.clear()  # those of the measurement, read (the newest, queued) below
        _print_shares({'plant': plant, label: controller}, seconds)
        drained = time.monotonic() + 0.5
        while time.monotonic() < drained:  # the safety texts queued meanwhile, one a turn
            rclpy.spin_once(node, timeout_sec=0.05)
        print(f'{label} safety at the end: {safety[-1] if safety else "?"} (a fault '
              'would make these numbers those of holding)')
        used = sorted(set(commands))
        print(f'{label} commands on: {" then ".join(used) or "?"}')
        if floor:
            _stop(controller)
            controller = subprocess.Popen([sys.executable, __file__, '--floor-node', 'combined'
                                           if used == ['/voltages'] else 'per-joint'], env=env)
            time.sleep(3.0)  # discovery
            _print_shares({'plant': plant, 'floor': controller}, seconds)
    finally:
        node.destroy_node()
        _stop(controller, plant)


def _print_shares(processes: dict[str, subprocess.Popen[bytes]], seconds: float) -> None:
    start = {name: _cpu_seconds(proc.pid) for name, proc in processes.items()}
    wall = time.monotonic()
    time.sleep(seconds)
    wall = time.monotonic() - wall
    print(f'load average {os.getloadavg()[0]:.1f} (2 cores)')
    for name, proc in processes.items():
        share = (_cpu_seconds(proc.pid) - start[name]) / wall
        print(f'{name:<11} CPU {100 * share:5.1f} % of one core over {wall:.1f} s')


def floor_node(combined: bool) -> None:
    """Run the floor of the controller's traffic until SIGINT: its voltages per state.

    Per ``joint_states`` message (raw) it publishes pre-serialized 0 V, on ``voltages``
    (``combined``) or on each ``<joint>/voltage``, from the EventsExecutor's ``spin_once``:
    no ``motor_states``, no control law, no monitor topics. What the controller node costs
    above it is its own.
    """
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    from llrr_msgs_py import names
    from llrr_msgs_py.qos import COMMAND_QOS, STATE_QOS
    from llrr_msgs_py.serialized import Float64Bytes, VoltagesBytes

    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(True))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('bench_floor')
    if combined:
        zero = VoltagesBytes().pack(np.zeros(len(names.JOINT_NAMES)))
        publishers = [node.create_publisher(Float64MultiArray, names.VOLTAGES, COMMAND_QOS)]
    else:
        zero = Float64Bytes().pack(0.0)
        publishers = [node.create_publisher(Float64, names.voltage_topic(joint), COMMAND_QOS)
                      for joint in names.JOINT_NAMES]
    print(f'floor: commands on {", ".join(p.topic_name for p in publishers)}', flush=True)

    def answer(_data: bytes) -> None:
        for publisher in publishers:
            publisher.publish(zero)

    node.create_subscription(JointState, names.JOINT_STATES, answer, STATE_QOS, raw=True)
    executor = EventsExecutor()
    executor.add_node(node)
    while not stop:
        executor.spin_once(timeout_sec=0.1)
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument('--ros', action='store_true', help='also the two nodes\' CPU')
    parser.add_argument('--ros-seconds', type=float, default=10.0)
    parser.add_argument('--ros-only', action='store_true', help='only the two nodes\' CPU')
    parser.add_argument('--before', type=Path, metavar='SRC',
                        help='with --ros/--ros-only: also the controller from this source tree '
                             '(holding llrr_sim/ and llrr_msgs_py/, e.g. git archive main src), '
                             'alternating with this one')
    parser.add_argument('--pairs', type=int, default=1,
                        help='with --before: controller runs per tree, alternating (default 1)')
    parser.add_argument('--floor-node', choices=('combined', 'per-joint'),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.floor_node:
        floor_node(args.floor_node == 'combined')
        return
    if args.ros_only:
        ros_cpu(args.ros_seconds, args.before, args.pairs)
        return
    print(f'{"step":>7} {"what":<34} {"wall ms":>9} {"x real time":>12} {"CPU ms":>8} '
          f'{"x (CPU)":>8}')
    with tempfile.TemporaryDirectory() as folder:
        for step in (0.0005, 0.001):
            settings = loader.load(FILES, [('integration_step', step)])
            plant, control = settings.plant.params, settings.control
            duration = float(run_exercise(plant, control, step).time[-1])  # also compiles
            simulate(plant, np.zeros(3), 1.0, 1000.0, step)
            argv = ['--params', *FILES, '--set', f'integration_step={step}',
                    '--output', f'{folder}/run.csv', '--report', f'{folder}/report.json']
            runs = {
                'closed loop (run_exercise)': lambda: run_exercise(plant, control, step),  # noqa: B023
                'llrr-exercise --output --report': lambda: cli.main(argv),  # noqa: B023
                'open loop simulate (baseline)': lambda: simulate(  # noqa: B023
                    plant, np.array((1.0, -1.0, 0.5)), duration, 1000.0, step),  # noqa: B023
            }
            for name, run in runs.items():
                wall, cpu = best_of(args.repeats, run)
                print(f'{step * 1e3:>5.1f}ms {name:<34} {wall * 1e3:>9.1f} '
                      f'{duration / wall:>12.0f} {cpu * 1e3:>8.1f} {duration / cpu:>8.0f}')
    print(f'simulated {duration:.2f} s per run; target: closed loop >= {TARGET:.0f}x real time')
    if args.ros:
        ros_cpu(args.ros_seconds, args.before, args.pairs)


if __name__ == '__main__':
    main()
