"""``llrr view`` (the leg live in Foxglove or Lichtblick) and ``llrr animate`` (GIF or MP4).

Both draw the scene description of :mod:`llrr_sim.scene.leg`. ``llrr view`` serves it over
the Foxglove WebSocket protocol (the ``view`` extra): from a running twin by namespace, or
playing a bag or a CSV with a time slider. ``llrr animate`` writes a side view beside the
joint-angle traces. Docs: docs/view.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import ipaddress
import json
import shlex
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Final, TextIO

from llrr_msgs_py import names
from llrr_sim.argtypes import add_set_option, count, positive
from llrr_sim.parameters import InputError
from llrr_sim.processes import StopRequest

if TYPE_CHECKING:  # the scene loads numba: every llrr command would wait for it
    from llrr_sim.scene.foxglove_sink import FoxgloveSink
    from llrr_sim.scene.leg import Leg
    from llrr_sim.scene.run import Run

#: How to get what ``llrr view`` needs beyond the base install.
INSTALL_HINT: Final = "pip install 'llrr_sim[view]'"
#: Seconds between looks for a stop while playing (a slow --rate waits longer than this).
STOP_POLL: Final = 0.1
#: A trial report: its JSON file, or the folder holding it.
TRIAL_REPORT: Final = 'report.json'
VIEW_EPILOG: Final = """\
sources: none = the running twin in --namespace (its joint_states, motor_states, telemetry,
  the controller's ~/reference and ~/safety, the plant's parameters, followed live);
  a bag (folder or .mcap) or an llrr-simulate / llrr-exercise CSV = played, with a time
  slider in the viewer (--params/--set give the leg those runs were made with).
open ws://127.0.0.1:8765 in Foxglove or Lichtblick; the layout config/foxglove/llrr.json
  has the 3D panel and the plots (docs/view.md).
"""
ANIMATE_EPILOG: Final = """\
RUN: a bag (folder or .mcap), an llrr-simulate or llrr-exercise CSV, or a trial report
  (llrr trial report's folder or its report.json: --worst K reruns its K-th worst run).
frames: one per --speed/--fps s of the run, from its start to its end; a GIF needs
  nothing else, an MP4 needs ffmpeg on the PATH.
example:
  llrr-exercise --params config/llrr.yaml config/cpm_knee.yaml --output run.csv --report r.json
  llrr animate run.csv --params config/llrr.yaml config/cpm_knee.yaml --report r.json -o leg.gif
"""


class ViewError(RuntimeError):
    """``llrr view`` cannot run here (a missing optional dependency): status 1."""


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``view`` and ``animate`` to the ``llrr`` commands."""
    view = commands.add_parser(
        'view', help='serve the leg live in 3D (Foxglove WebSocket) from a twin, bag or CSV',
        description='Serve the leg in the robot as a live 3D scene over the Foxglove '
        'WebSocket protocol, with plot channels.', epilog=VIEW_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    view.add_argument('source', nargs='?', help='bag or CSV to play (default: the live twin)')
    view.add_argument('--host', default='127.0.0.1', help='address to listen on (default '
                      '%(default)s: this machine only)')
    view.add_argument('--port', type=port_number, default=8765,
                      help='port (default %(default)s; 0: a free one, printed)')
    view.add_argument('--rate', type=positive, default=60.0,
                      help='display rate in Hz: states in between are skipped (default '
                      '%(default)s)')
    view.add_argument('--speed', type=positive, default=1.0,
                      help='playing a bag or CSV: times real time (default %(default)s)')
    view.add_argument('--loop', action='store_true', help='playing: start over at the end')
    view.add_argument('--controller', default=names.CONTROLLER_NODE,
                      help='live: the controller node (default %(default)s)')
    _add_run_options(view)
    view.set_defaults(func=serve)

    animate = commands.add_parser(
        'animate', help='write a run as an animated GIF or MP4: the leg beside its angles',
        description='Animate a run: the side view of the leg in the robot (ghost reference, '
        'range-of-motion arcs, external torques, safety events) beside the joint angles.',
        epilog=ANIMATE_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    animate.add_argument('run', help='bag, CSV or trial report')
    animate.add_argument('-o', '--output', required=True, help='leg.gif or leg.mp4')
    animate.add_argument('--fps', type=count, default=20,
                         help='frames per second of the animation (default %(default)s)')
    animate.add_argument('--speed', type=positive, default=1.0,
                         help='run seconds per animation second (default %(default)s)')
    animate.add_argument('--title', help='title above the traces (default: the run\'s name)')
    animate.add_argument('--worst', type=int, default=1, metavar='K',
                         help='trial report: animate its K-th worst run (default 1)')
    _add_run_options(animate)
    animate.set_defaults(func=animate_run)


def _add_run_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--params', nargs='+', default=[], metavar='FILE',
                        help="params files of the run (the leg's sizes, ranges of motion)")
    add_set_option(parser)
    parser.add_argument('--report', metavar='JSON',
                        help="llrr-exercise's report: its safety events are marked")
    parser.add_argument('--disturbance', metavar='CSV',
                        help='the external torques the run had (time,hip,knee,ankle; N m)')


def _leg(args: argparse.Namespace) -> Leg:
    from llrr_sim.loader import LOAD_ERRORS, parse_assignment
    from llrr_sim.scene.leg import load_leg

    try:
        return load_leg(args.params, [parse_assignment(item) for item in args.overrides])
    except LOAD_ERRORS as error:
        raise InputError(str(error)) from None


def port_number(text: str) -> int:
    """Return ``text`` as a TCP port (0: any free one), or refuse it in one line."""
    if not text.isdigit() or int(text) > 65535:
        raise argparse.ArgumentTypeError(f'{text!r} is not a port number (0-65535)')
    return int(text)


def _read(args: argparse.Namespace, path: str) -> Run:
    from llrr_sim.control.closed_loop import Disturbance
    from llrr_sim.scene.run import read_events, read_run
    from llrr_sim.simulate.profile import read_profile

    disturbance = None
    if args.disturbance:
        profile = read_profile(args.disturbance, kind='disturbance')
        import numpy as np

        disturbance = Disturbance(np.array(profile.times), np.array(profile.volts))
    events = read_events(args.report) if args.report else ()
    return read_run(path, _leg(args), disturbance, events)


def _trial_run(report: Path, worst: int) -> Run:
    """Rerun the ``worst``-th worst run of a trial report as its ``llrr-exercise`` command."""
    from llrr_sim.control.safety import MotionRefused
    from llrr_sim.exercise.cli import USER_ERRORS, build_parser, read_faults
    from llrr_sim.loader import parse_assignment
    from llrr_sim.scene.rerun import exercise_run
    from llrr_sim.scene.run import RunError

    try:
        runs = json.loads(report.read_text(encoding='utf-8'))['worst']
    except (OSError, ValueError, KeyError) as error:
        raise RunError(f'{report}: not a trial report ({error})') from None
    if not 1 <= worst <= len(runs):
        raise RunError(f'--worst {worst}: the report lists {len(runs)} worst runs')
    entry = runs[worst - 1]
    options = build_parser().parse_args(shlex.split(entry['command'])[1:])  # llrr-exercise
    try:
        return exercise_run(options.params, [parse_assignment(item) for item in options.overrides],
                            faults=read_faults(options.faults),
                            title=f'trial run {entry["run"]}: {entry["outcome"]}')
    except (*USER_ERRORS, MotionRefused) as error:
        raise RunError(f'{report}: run {entry["run"]}: {error}') from None


def animate_run(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr animate``: write the animation of ``args.run`` to ``args.output``."""
    from llrr_sim.scene.animation import SUFFIXES, animate

    if Path(args.output).suffix not in SUFFIXES:
        raise InputError(f'-o {args.output}: the output must end in .gif or .mp4')
    source = Path(args.run)
    report = source / TRIAL_REPORT if source.is_dir() else source
    if report.name == TRIAL_REPORT and report.is_file():
        run = _trial_run(report, args.worst)
    else:
        run = _read(args, args.run)
    if args.title:
        run = dataclasses.replace(run, title=args.title)
    target = animate(run, args.output, args.fps, args.speed)
    print(f'{target}: {run.duration:.2f} s of run at {args.speed:g}x, {args.fps} fps',
          file=out)


def open_to_network(host: str) -> bool:
    """Return whether listening on ``host`` lets other machines connect (not loopback)."""
    if host == 'localhost':
        return False
    try:
        return not ipaddress.ip_address(host).is_loopback
    except ValueError:
        return True  # a name: it may resolve to anything


def serve(args: argparse.Namespace, out: TextIO) -> int:
    """``llrr view``: serve the scene until SIGINT (Ctrl-C, ``kill -INT``) or SIGTERM; 0.

    Its own handler, as the nodes have (:class:`~llrr_sim.processes.StopRequest`): started
    in the background by a script (``llrr view ... &``), a process inherits SIGINT ignored,
    and Python then never raises KeyboardInterrupt.

    :raises ViewError: without the ``view`` extra.
    """
    try:
        from llrr_sim.scene.foxglove_sink import FoxgloveSink
    except ImportError as error:
        raise ViewError(f'needs the view extra ({error.name} is missing): {INSTALL_HINT}'
                        ) from None
    stop = StopRequest()
    from llrr_sim.scene.live import LiveView, Player

    if open_to_network(args.host):
        print(f'llrr view: warning: listening on {args.host}: other machines on the network '
              'can connect and see the twin', file=sys.stderr)
    player = None
    if args.source:
        run = _read(args, args.source)
        player = Player(run, args.speed, args.loop)
    try:
        sink = FoxgloveSink(args.host, args.port, playback=player)
    except RuntimeError as error:
        raise InputError(f'cannot listen on {args.host}:{args.port}: {error}') from None
    print(f'llrr view: ws://{args.host}:{sink.port} (Foxglove or Lichtblick: open '
          'connection; layout config/foxglove/llrr.json)', file=out, flush=True)
    try:
        if player is None:
            # The node's own StopRequest from here on (1: rcl could not start).
            return 0 if stop() else _serve_twin(args, sink)
        view = LiveView(player.run.leg, sink, args.rate)
        while not stop():
            wait_ns = player.tick(time.monotonic_ns(), view)
            time.sleep(min(wait_ns / 1e9, STOP_POLL))
        return 0
    finally:
        sink.stop()


def _serve_twin(args: argparse.Namespace, sink: FoxgloveSink) -> int:
    from llrr_sim.nodes.view_node import run_view

    return run_view(sink, args.rate, namespace=args.namespace, plant_node=args.node,
                    controller_node=args.controller)
