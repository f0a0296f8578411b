"""``llrr``: drive the twin from a shell on a pip install (no ros2cli needed).

Every sub-command is a function ``(args, out) -> None`` raising one of the errors in
:data:`_USER_ERRORS` with a one-line message; :func:`main` prints it and exits with status 1.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from llrr_msgs_py import names
from llrr_msgs_py.names import JOINT_NAMES, JOINT_STATES, MOTOR_STATES, PLANT_NODE, TELEMETRY
from llrr_sim.argtypes import count, positive
from llrr_sim.cli import actions, fleet
from llrr_sim.trials.cli import expand_shorthand


def _play_excitation(profile_csv: Path, bag: Path, args: argparse.Namespace,
                     out: TextIO) -> None:
    from llrr_sim.cli.excite_play import play  # rclpy: loaded for --play only

    play(profile_csv, bag, args, out)


def _demo(args: argparse.Namespace, out: TextIO) -> None:
    from llrr_sim.cli.demo import run_demo

    result = run_demo(args, out)
    print(f'bag:  {result.bag}\nplot: {result.plot}\n'
          f'(llrr bag info {result.bag}; llrr bag export {result.bag})', file=out)


def build_parser() -> argparse.ArgumentParser:
    """Return the parser of the ``llrr`` command."""
    parser = argparse.ArgumentParser(
        prog='llrr', description='Drive the LLRR digital twin over ROS 2 topics and services '
        '(uses ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE).')
    _add_plant_options(parser, defaults=True)
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    pub = commands.add_parser('pub', help='hold a voltage on one joint, or play a CSV profile')
    pub.add_argument('joint', nargs='?', choices=JOINT_NAMES)
    pub.add_argument('volts', nargs='?', type=float)
    pub.add_argument('--profile', type=Path, help='CSV time,hip,knee,ankle (as llrr-simulate)')
    pub.add_argument('--rate', type=positive, default=20.0,
                     help='re-send rate in Hz, keeps the watchdog fed (default %(default)s)')
    pub.add_argument('--duration', type=positive,
                     help='seconds to publish (default: until Ctrl-C; profile: its length)')
    pub.add_argument('--wait-matching', '-w', type=count, default=1, metavar='N',
                     help='before the first command, wait until discovery has settled and '
                     'every subscription of the voltage topics seen then has matched; N: '
                     'demand at least N each (an error after --timeout) '
                     '(default %(default)s: the plant; docs/bags.md)')
    pub.add_argument('--end', choices=('zero', 'watchdog'), default='zero',
                     help="at the end and on Ctrl-C: 'zero' sends 0 V (the pulse lasts "
                     "--duration), 'watchdog' sends nothing (the plant zeroes the joint "
                     "after its command_timeout) (default %(default)s)")
    pub.set_defaults(func=actions.publish)

    echo = commands.add_parser('echo', help='print joint states (one line per message)')
    echo.add_argument('--count', type=count, help='stop after N messages')
    echo.add_argument('--topic', default=JOINT_STATES,
                      choices=(JOINT_STATES, MOTOR_STATES, TELEMETRY))
    echo.set_defaults(func=actions.echo)

    param = commands.add_parser('param', help='set, get or list parameters of the plant (or '
                                'of the node --node names: llrr --node llrr_replay param ...)')
    param_commands = param.add_subparsers(dest='param_command', required=True,
                                          metavar='ACTION')
    param_set = param_commands.add_parser('set', help='NAME VALUE (YAML: 5, true, [0, 0, 0])')
    param_set.add_argument('name')
    param_set.add_argument('value')
    param_set.set_defaults(func=actions.param_set)
    param_get = param_commands.add_parser('get', help='NAME...')
    param_get.add_argument('names', nargs='+')
    param_get.set_defaults(func=actions.param_get)
    param_list = param_commands.add_parser('list', help='the names of every parameter')
    param_list.set_defaults(func=actions.param_list)

    for command, service, text in (
            ('reset', names.RESET_SERVICE, 'back to the initial state, t = 0'),
            ('pause', names.PAUSE_SERVICE, 'stop simulated time'),
            ('resume', names.RESUME_SERVICE, 'run paced again')):
        commands.add_parser(command, help=text).set_defaults(func=actions.trigger(service))
    step = commands.add_parser('step', help='advance the paused plant by N integration steps')
    step.add_argument('count', type=count)
    step.set_defaults(func=actions.step)

    demo = commands.add_parser('demo', help="run the paper's voltage-step experiment into a "
                               'bag under bags/ and plot it')
    demo.add_argument('--duration', type=positive, default=3.0,
                      help='simulated seconds (default %(default)s)')
    demo.add_argument('--volts', type=float, default=10.0,
                      help='hip voltage step (default %(default)s)')
    demo.add_argument('--params', nargs='+', default=list(_demo_params()),
                      help='params files (default: config/llrr.yaml config/paper_fig5.yaml)')
    demo.add_argument('--bag', help='bag directory to create (default bags/demo-<time>)')
    demo.set_defaults(func=_demo)
    _register_bag_tools(commands)
    from llrr_sim.cli.view import register as register_view
    from llrr_sim.identify.cli import register as register_identify
    from llrr_sim.patient.cli import register as register_patient
    from llrr_sim.trials.cli import register as register_trial

    register_patient(commands)
    register_identify(commands, player=_play_excitation)
    register_trial(commands)
    register_view(commands)
    fleet.register(commands)
    for command in _PLANT_COMMANDS:
        _add_plant_options(commands.choices[command], defaults=False)
    return parser


# The commands that talk to a running plant: they take its options after their own name as
# well (``llrr echo -n /llrr_0``, as ``ros2 topic echo`` users type), not only before it.
_PLANT_COMMANDS = ('pub', 'echo', 'param', 'reset', 'pause', 'resume', 'step', 'excite', 'view')


def _add_plant_options(parser: argparse.ArgumentParser, defaults: bool) -> None:
    """Add ``--node``, ``--namespace``/``-n`` and ``--timeout`` to ``parser``.

    Only the top-level parser sets defaults: a sub-command's copy sets a value only when it is
    given, so the option works on either side of the command's name.
    """
    def default(value: object) -> object:
        return value if defaults else argparse.SUPPRESS

    parser.add_argument('--node', default=default(PLANT_NODE),
                        help=f'plant node name (default {PLANT_NODE})')
    parser.add_argument('--namespace', '-n', default=default('/'),
                        help='namespace of the plant and its topics (default /)')
    parser.add_argument('--timeout', type=positive, default=default(10.0),
                        help='seconds to wait for the plant (default 10.0)')


def _demo_params() -> tuple[str, ...]:
    from llrr_sim.cli.demo import DEFAULT_PARAMS

    return DEFAULT_PARAMS


def _register_bag_tools(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    try:
        from llrr_sim.cli.bag import register
    except ImportError:  # the bag tools are optional for the rest of the command
        return
    register(commands)


def _user_errors() -> tuple[type[BaseException], ...]:
    from llrr_sim.bag.errors import BagError
    from llrr_sim.cli.demo import DemoError
    from llrr_sim.client import ClientError
    from llrr_sim.identify.errors import IdentifyError
    from llrr_sim.model.errors import ParameterError
    from llrr_sim.parameters import InputError

    return (ClientError, DemoError, fleet.FleetError, BagError, ParameterError, InputError,
            OSError, IdentifyError)


def main(argv: Sequence[str] | None = None, out: TextIO | None = None) -> int:
    """Run ``llrr``; return the exit status (0 ok, 1 failed, 130 interrupted; usage: 2)."""
    args = build_parser().parse_args(expand_shorthand(sys.argv[1:] if argv is None else argv))
    stream = out or sys.stdout
    try:
        status: Any = args.func(args, stream) if args.command != 'bag' else args.func(args)
    except KeyboardInterrupt:
        return 0 if args.command in ('pub', 'echo') else 130
    except _user_errors() as error:
        print(f'llrr {args.command}: error: {error}', file=sys.stderr)
        return 1
    except Exception as error:  # a bug: still one line, the traceback on request
        if os.environ.get('LLRR_DEBUG'):
            raise
        print(f'llrr {args.command}: internal error: {type(error).__name__}: {error} '
              '(LLRR_DEBUG=1 shows the traceback)', file=sys.stderr)
        return 1
    return int(status or 0)


if __name__ == '__main__':
    sys.exit(main())
