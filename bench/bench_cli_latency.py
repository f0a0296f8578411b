"""Wall time of everyday commands against one running plant: ``llrr param get/set``, a 2 s
``llrr pub``, and how long the recorder takes to stop after SIGINT while the plant publishes.

Each tree given with ``--tree`` (a checkout's ``src`` folders on ``PYTHONPATH``, e.g. main's
next to this branch's) runs the commands in turn in the same run, so the load is shared;
the plant always comes from this tree. Prints the median of ``--repeats`` runs per command
and tree, and each tree's ratios: set / get and pub / its 2 s pulse.

    python bench/bench_cli_latency.py --tree /work/main --repeats 5
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PULSE = 2.0


def environment(tree: Path | None) -> dict[str, str]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               RCUTILS_LOGGING_BUFFERED_STREAM='1')  # the recorder's log line by line
    if tree is not None:
        env['PYTHONPATH'] = f'{tree}/src/llrr_sim:{tree}/src/llrr_msgs_py'
    return env


def timed(argv: list[str], env: dict[str, str]) -> float:
    started = time.monotonic()
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
    return time.monotonic() - started


def recorder_stop(env: dict[str, str], folder: Path, index: int) -> float:
    """Start a recorder, let it record, SIGINT it; return the seconds until it exits."""
    log = folder / f'rec{index}.log'
    with log.open('wb') as out:
        proc = subprocess.Popen(
            [sys.executable, '-m', 'llrr_sim.nodes.recorder_node', '--ros-args', '-p',
             f'bag_path:={folder / f"bag{index}"}', '-p', "topics:=['joint_states']"],
            env=env, stdout=out, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 60
        while 'first message on' not in log.read_text():
            if time.monotonic() > deadline:
                raise SystemExit(f'the recorder recorded nothing: {log.read_text()}')
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        started = time.monotonic()
        proc.wait(timeout=60)
    return time.monotonic() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--tree', type=Path, action='append', default=[],
                        help='another checkout to compare (its src on PYTHONPATH)')
    parser.add_argument('--repeats', type=int, default=5)
    args = parser.parse_args()
    trees: list[Path | None] = [None, *args.tree]
    cli = [sys.executable, '-m', 'llrr_sim.cli.main']
    plant_env = environment(None)
    with tempfile.TemporaryDirectory() as folder, subprocess.Popen(
            [sys.executable, '-m', 'llrr_sim.nodes.plant_node', '--ros-args', '--params-file',
             str(ROOT / 'config' / 'llrr.yaml')], env=plant_env, cwd=ROOT,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) as plant:
        try:
            timed([*cli, '--timeout', '120', 'param', 'get', 'hip.mass'], plant_env)  # up
            times: dict[tuple[str, str], list[float]] = {}
            for _ in range(args.repeats):
                for tree in trees:
                    env, name = environment(tree), str(tree or 'this tree')
                    for what, argv in (
                            ('param get', [*cli, 'param', 'get', 'hip.mass']),
                            ('param set', [*cli, 'param', 'set', 'hip.mass', '2.5']),
                            ('pub 2 s', [*cli, 'pub', 'hip', '0', '--duration', str(PULSE)])):
                        times.setdefault((name, what), []).append(timed(argv, env))
                    times.setdefault((name, 'recorder stop'), []).append(
                        recorder_stop(env, Path(folder), sum(map(len, times.values()))))
        finally:
            plant.send_signal(signal.SIGINT)
    load = os.getloadavg()[0]
    print(f'load {load:.1f}; median of {args.repeats} (min-max), s')
    for (name, what), values in times.items():
        print(f'{name:>16} {what:>14}: {statistics.median(values):5.2f} '
              f'({min(values):.2f}-{max(values):.2f})')
    for tree in trees:
        name = str(tree or 'this tree')
        median = {w: statistics.median(v) for (n, w), v in times.items() if n == name}
        print(f'{name:>16} set/get {median["param set"] / median["param get"]:.2f}, '
              f'pub/{PULSE:g} s {median["pub 2 s"] / PULSE:.2f}')


if __name__ == '__main__':
    main()
