"""``llrr``: drive the twin from a shell on a pip install (no ros2cli needed).

Every sub-command is a function ``(args, out) -> None`` (or an exit status) raising an error
with a one-line message; :func:`main` prints it as ``llrr COMMAND: error: ...`` and exits
with status 2 for a wrong invocation (:func:`_usage_errors`), 1 for a failure while running
(:func:`_failures`); the rule is :mod:`llrr_sim.argtypes`'s, the same in every console script.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final, NoReturn, TextIO

from llrr_msgs_py.names import PLANT_NODE
from llrr_sim.argtypes import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    OneLineParser,
    UsageError,
    one_line,
    positive,
)
from llrr_sim.processes import exit_at_once
from llrr_sim.trials.cli import expand_shorthand


def _play_excitation(profile_csv: Path, bag: Path, args: argparse.Namespace,
                     out: TextIO) -> None:
    from llrr_sim.cli.excite_play import play  # rclpy: loaded for --play only

    play(profile_csv, bag, args, out)


def _demo(args: argparse.Namespace, out: TextIO) -> None:
    from llrr_sim.cli.demo import run_demo

    result = run_demo(args, out)
    llrr = retype_command(sys.argv[0], shutil.which('llrr'))
    print(f'bag:  {result.bag}\nplot: {result.plot}\n'
          f'({llrr} bag info {result.bag}; {llrr} bag export {result.bag})', file=out)


def retype_command(invoked: str, on_path: str | None) -> str:
    """Return how to type this ``llrr`` again: its name if the PATH finds it, else its path.

    ``./dev demo`` runs ``.venv/bin/llrr`` from a shell whose PATH has no venv: a hint that
    says ``llrr bag info`` would be the new user's first "command not found".
    """
    here = Path(invoked)
    if here.name != 'llrr' or (on_path and Path(on_path).resolve() == here.resolve()):
        return 'llrr'
    return os.path.relpath(here)


def build_parser() -> argparse.ArgumentParser:
    """Return the parser of the ``llrr`` command (usage errors: one line, status 2)."""
    parser = OneLineParser(
        prog='llrr', description='Drive the LLRR digital twin over ROS 2 topics and services '
        '(uses ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE).',
        epilog='exit status: 0 done (also Ctrl-C on pub, echo, diagnostics), 2 wrong '
        'invocation (arguments, files, parameter names or values), 1 failed while running, '
        '130 interrupted.')
    from llrr_sim.cli import actions, controller, fleet, watch  # rclpy: 0.6 s

    _add_plant_options(parser, defaults=True)
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    actions.register(commands)
    watch.register(commands)
    controller.register(commands)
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
    from llrr_sim.cli.patient import register as register_patient
    from llrr_sim.cli.view import register as register_view
    from llrr_sim.identify.cli import register as register_identify
    from llrr_sim.trials.campaign_cli import register as register_faults
    from llrr_sim.trials.cli import register as register_trial

    register_patient(commands)
    register_identify(commands, player=_play_excitation)
    register_trial(commands)
    register_faults(commands)
    register_view(commands)
    fleet.register(commands)
    for command in _PLANT_COMMANDS:
        _add_plant_options(commands.choices[command], defaults=False)
    return parser


# The commands that talk to a running plant: they take its options after their own name as
# well (``llrr echo -n /llrr_0``, as ``ros2 topic echo`` users type), not only before it.
_PLANT_COMMANDS = ('pub', 'echo', 'param', 'reset', 'pause', 'resume', 'step', 'excite',
                   'controller', 'call', 'view')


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


def _usage_errors() -> tuple[type[BaseException], ...]:
    """Return the errors that mean a wrong invocation (status 2), found before anything runs."""
    from llrr_sim.client import ParameterRefused
    from llrr_sim.identify.errors import IdentifyError
    from llrr_sim.model.errors import ParameterError
    from llrr_sim.parameters import InputError
    from llrr_sim.paramfile import ParamsFileError

    return (UsageError, ParameterRefused, ParamsFileError, ParameterError, InputError,
            IdentifyError)


def _failures() -> tuple[type[BaseException], ...]:
    """Return the errors of a right invocation that failed while running (status 1)."""
    from llrr_sim.bag.errors import BagError
    from llrr_sim.cli.children import ChildError
    from llrr_sim.cli.demo import DemoError
    from llrr_sim.cli.fleet import FleetError
    from llrr_sim.cli.view import ViewError
    from llrr_sim.client import ClientError

    return (ClientError, ChildError, DemoError, FleetError, ViewError, BagError, OSError)


#: The commands that run until Ctrl-C: it is their normal end (status 0).
_UNTIL_INTERRUPTED: Final = ('pub', 'echo', 'diagnostics')


def main(argv: Sequence[str] | None = None, out: TextIO | None = None) -> int:
    """Run ``llrr``; return the exit status (0 ok, 2 wrong invocation, 1 failed, 130 Ctrl-C)."""
    words = expand_shorthand(sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser().parse_args(words)
    except KeyboardInterrupt:  # while rclpy loads
        return _interrupted('llrr')
    stream = out or sys.stdout
    prog = f'llrr {args.command}'
    try:
        status: Any = args.func(args, stream) if args.command != 'bag' else args.func(args)
    except KeyboardInterrupt:
        return 0 if args.command in _UNTIL_INTERRUPTED else _interrupted(prog)
    except _usage_errors() as error:
        print(f'{prog}: error: {one_line(str(error))}', file=sys.stderr)
        return EXIT_USAGE
    except _failures() as error:
        print(f'{prog}: error: {one_line(_describe(error))}', file=sys.stderr)
        return EXIT_FAILED
    except Exception as error:  # a bug: still one line, the traceback on request
        if os.environ.get('LLRR_DEBUG'):
            raise
        print(f'{prog}: internal error: {type(error).__name__}: {error} '
              '(LLRR_DEBUG=1 shows the traceback)', file=sys.stderr)
        return EXIT_FAILED
    return int(status or 0)


def _interrupted(prog: str) -> int:
    """Say so in one line; a second Ctrl-C while we exit would print a traceback instead."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    print(f'{prog}: interrupted', file=sys.stderr)
    return EXIT_INTERRUPTED


def _describe(error: BaseException) -> str:
    if isinstance(error, OSError) and error.strerror:
        return f'{error.filename}: {error.strerror}' if error.filename else error.strerror
    return str(error)


def run() -> NoReturn:
    """Run the ``llrr`` console script: exit with :func:`main`'s status, at once after Ctrl-C."""
    status = main()
    if status == EXIT_INTERRUPTED:
        exit_at_once(status)
    sys.exit(status)


if __name__ == '__main__':
    run()
