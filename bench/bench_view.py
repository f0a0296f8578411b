"""CPU of ``llrr view`` beside a 1 kHz plant, against the plant's own, measured in one run.

    python bench/bench_view.py [--duration 60] [--rate 60] [--channels /llrr/transforms ...]

Starts ``llrr-plant`` (config/llrr.yaml + config/patient_median.yaml, publish_rate 1000 Hz,
real time) and ``llrr view`` on it in a namespace of their own, on the caller's
ROS_DOMAIN_ID (LOCALHOST), the view on a free loopback port; a WebSocket client in this
process subscribes to every channel the view advertises (a viewer connected, so every
message is encoded and sent; ``--channels`` for some only: the view then reads only the
topics those show). From the first transforms it receives, after a 5 s warm-up,
it reads both processes' CPU time from
/proc over ``--duration`` s and prints each as a share of one core, the view's against the
plant's, the view's share per thread name (Python, DDS, the WebSocket server: where its
time goes), and the rate of each channel the client received (the transforms at the
display rate, not at 1 kHz). Not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import struct
import subprocess
import sys
import threading
import time
from collections import Counter, defaultdict
from pathlib import Path

from bench_plant_startup import cpu_seconds
from websockets.sync.client import connect

ROOT = Path(__file__).resolve().parents[1]
NAMESPACE = '/bench_view'
WARMUP = 5.0
#: Seconds the view may take to send its first transforms (a cold numba cache: minutes).
STARTUP = 600.0
TRANSFORMS = '/llrr/transforms'


def script(name: str) -> str:
    return str(Path(sys.executable).with_name(name))


def view_url(log: Path, view: subprocess.Popen[bytes], timeout: float = 120.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if view.poll() is not None:
            raise SystemExit(f'llrr view exited: {log.read_text()}')
        found = re.search(r'ws://[\d.]+:(\d+)', log.read_text())
        if found:
            return f'ws://127.0.0.1:{found[1]}'
        time.sleep(0.2)
    raise SystemExit('llrr view printed no address')


def thread_seconds(pid: int) -> dict[tuple[int, str], float]:
    """Return the CPU time of each thread of ``pid`` (s), by (thread id, thread name)."""
    out = {}
    for task in Path(f'/proc/{pid}/task').iterdir():
        try:
            stat = (task / 'stat').read_text()
        except OSError:  # ended meanwhile
            continue
        name = stat[stat.index('(') + 1:stat.rindex(')')]
        fields = stat.rsplit(')', 1)[1].split()
        out[int(task.name), name] = (int(fields[11]) + int(fields[12])) / os.sysconf(
            'SC_CLK_TCK')
    return out


def by_name(before: dict[tuple[int, str], float], after: dict[tuple[int, str], float]
            ) -> dict[str, float]:
    """Return the CPU time spent between two :func:`thread_seconds` readings, by name."""
    spent: defaultdict[str, float] = defaultdict(float)
    for key, seconds in after.items():
        spent[key[1]] += seconds - before.get(key, 0.0)
    return dict(spent)


def subscribe(url: str, wanted: list[str] | None, counts: Counter[str],
              stop: threading.Event) -> None:
    """Subscribe to the channels ``wanted`` (None: all), count what arrives until ``stop``."""
    with connect(url, subprotocols=['foxglove.sdk.v1'], max_size=None) as socket:
        channels: dict[int, str] = {}
        while len(channels) < 6:
            message = json.loads(socket.recv(timeout=30))
            if message['op'] == 'advertise':
                channels.update({c['id']: c['topic'] for c in message['channels']})
        chosen = [(channel, topic) for channel, topic in channels.items()
                  if wanted is None or topic in wanted]
        topics = {k: topic for k, (_, topic) in enumerate(chosen)}
        socket.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': k, 'channelId': channel} for k, (channel, _) in enumerate(chosen)]}))
        while not stop.is_set():
            try:
                frame = socket.recv(timeout=0.5)
            except TimeoutError:
                continue
            if isinstance(frame, bytes) and frame[0] == 0x01:
                counts[topics[struct.unpack_from('<I', frame, 1)[0]]] += 1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=60.0)
    parser.add_argument('--rate', type=float, default=60.0, help='the view\'s display rate')
    parser.add_argument('--channels', nargs='+', metavar='TOPIC',
                        help=f'subscribe to these channels only (default: all; it needs '
                             f'{TRANSFORMS}, from whose first message the bench measures)')
    args = parser.parse_args()
    if args.channels is not None and TRANSFORMS not in args.channels:
        parser.error(f'--channels needs {TRANSFORMS}')
    config = ROOT / 'config'
    plant_argv = [script('llrr-plant'), '--ros-args', '-r', f'__ns:={NAMESPACE}',
                  '--params-file', str(config / 'llrr.yaml'),
                  '--params-file', str(config / 'patient_median.yaml'),
                  '-p', 'publish_rate:=1000.0']
    log = Path('/tmp') / f'bench_view_{time.time_ns()}.log'
    with log.open('wb') as out:
        plant = subprocess.Popen(plant_argv, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
        launched = time.monotonic()
        view = subprocess.Popen([script('llrr'), 'view', '-n', NAMESPACE, '--port', '0',
                                 '--rate', str(args.rate)], stdout=out, stderr=out)
        counts: Counter[str] = Counter()
        stop = threading.Event()
        try:
            client = threading.Thread(target=subscribe,
                                      args=(view_url(log, view), args.channels, counts, stop),
                                      daemon=True)
            client.start()
            # From the first transforms on (the leg's parameters arrived, the kinematics
            # loaded: a first run compiles them, which is no cost of viewing), then warm.
            while counts[TRANSFORMS] == 0:
                if view.poll() is not None or time.monotonic() - launched > STARTUP:
                    raise SystemExit(f'llrr view sent no transforms: {log.read_text()}')
                time.sleep(0.2)
            time.sleep(WARMUP)
            start = {p.pid: cpu_seconds(p.pid) for p in (plant, view)}
            threads = thread_seconds(view.pid)
            received = Counter(counts)
            began = time.monotonic()
            time.sleep(args.duration)
            wall = time.monotonic() - began
            used = {p.pid: cpu_seconds(p.pid) - start[p.pid] for p in (plant, view)}
            per_thread = by_name(threads, thread_seconds(view.pid))
            rates = {topic: (counts[topic] - received[topic]) / wall for topic in counts}
        finally:
            stop.set()
            for process in (view, plant):
                process.send_signal(2)
                process.wait(timeout=20)
    plant_share, view_share = used[plant.pid] / wall, used[view.pid] / wall
    with open('/proc/loadavg', encoding='ascii') as stream:
        load = stream.read().split()[:3]
    print(f'over {wall:.1f} s (load average {" ".join(load)}):')
    print(f'  llrr-plant at 1 kHz   {100 * plant_share:5.1f} % of a core')
    print(f'  llrr view at {args.rate:g} Hz   {100 * view_share:5.1f} % of a core '
          f'({view_share / plant_share:.2f}x the plant)')
    for name, seconds in sorted(per_thread.items(), key=lambda item: -item[1]):
        if seconds > 0:
            print(f'    thread {name:18s} {100 * seconds / wall:5.2f} %')
    for topic in sorted(rates):
        print(f'  received {topic:22s} {rates[topic]:6.1f} /s')


if __name__ == '__main__':
    main()
