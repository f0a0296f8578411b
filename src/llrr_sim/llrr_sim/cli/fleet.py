"""``llrr fleet``: N twins on one machine, each in its own namespace and process.

Twin ``i`` runs ``llrr-plant`` in namespace ``/<prefix><i>`` (``/llrr_0``, ``/llrr_1``, ...)
with the shared params files, then its own (``--twin-params``: one file per twin, or one
pattern holding ``{i}``), then the ``--set`` overrides. One process per twin: each gets its
own DDS participant and its own interpreter, so one slow twin does not hold up the others'
pacing. Ctrl-C (or SIGTERM) stops them all with SIGINT and waits for each to finish; the
status is 0 when every twin stopped cleanly. Talk to a twin with ``llrr -n /llrr_1 ...``.
``--dds-profile`` gives the twins the Fast DDS profile for 1 kHz (``config/fastdds_1khz.xml``:
a sixth less CPU for four twins at 1 kHz; docs/interface.md), and only under Fast DDS.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final, TextIO

from llrr_sim.argtypes import UsageError, count, positive
from llrr_sim.cli.children import Children
from llrr_sim.parameters import InputError, split_assignment
from llrr_sim.processes import StopRequest

#: How often the fleet looks for a twin that exited on its own, s.
_POLL_PERIOD: Final = 0.2
#: The profile ``--dds-profile`` gives without a file, and the variable Fast DDS reads it from.
DDS_PROFILE: Final = Path('config/fastdds_1khz.xml')
_PROFILE_VARIABLE: Final = 'FASTRTPS_DEFAULT_PROFILES_FILE'


class FleetError(RuntimeError):
    """A twin failed or did not stop cleanly; the message says which."""


#: Parameters rclpy declares on every node: a ``--set`` may give them.
ROS_OWN_PARAMETERS: Final = frozenset({'use_sim_time'})


@dataclass(frozen=True)
class Twin:
    """What one twin of the fleet runs."""

    namespace: str
    params_files: tuple[Path, ...]
    argv: tuple[str, ...]


def plan(count: int | None, prefix: str, params: Sequence[Path], twin_params: Sequence[str],
         overrides: Sequence[str]) -> list[Twin]:
    """Return the twins to start, checking every params file before anything starts.

    :param count: number of twins; None takes one per ``twin_params`` file.
    :raises UsageError: for a missing params file, a bad count or a bad override.
    """
    pattern = len(twin_params) == 1 and '{i}' in twin_params[0]
    if count is None:
        if not twin_params or pattern:
            raise UsageError('give the number of twins, or one --twin-params file per twin')
        count = len(twin_params)
    if twin_params and not pattern and len(twin_params) != count:
        raise UsageError(f'{count} twins but {len(twin_params)} --twin-params files (give one '
                         "per twin, or one pattern with {i})")
    assignments = check_overrides(overrides)
    twins = []
    for index in range(count):
        own = [twin_params[0].format(i=index)] if pattern else list(twin_params[index:index + 1])
        files = (*params, *map(Path, own))
        missing = [str(p) for p in files if not p.is_file()]
        if missing:
            raise UsageError(f'params file not found: {", ".join(missing)}')
        namespace = f'/{prefix}{index}'
        argv = ('--ros-args', '-r', f'__ns:={namespace}',
                *(a for p in files for a in ('--params-file', str(p))),
                *(a for o in assignments for a in ('-p', o)))
        twins.append(Twin(namespace, files, argv))
    return twins


def check_overrides(overrides: Sequence[str]) -> list[str]:
    """Check every ``--set`` against the plant's parameters, before any twin starts.

    Either spelling, ``NAME:=VALUE`` (ROS) or ``NAME=VALUE``; the value is typed as YAML
    types it, without importing the model (a fleet's start waits for nothing else).

    :return: the overrides as ``NAME:=VALUE``, for the twins' ``-p``.
    :raises UsageError: naming every override that is malformed, unknown (with a
        did-you-mean) or of the wrong type, in one line.
    """
    from llrr_sim.model.errors import ParameterError
    from llrr_sim.parameters import parse_value
    from llrr_sim.schema import did_you_mean
    from llrr_sim.twin.config import PARAMETER_SPECS

    specs = {spec.name: spec for spec in PARAMETER_SPECS}
    problems, assignments = [], []
    for override in overrides:
        try:
            name, raw = split_assignment(override)
        except InputError as error:
            problems.append(str(error))
            continue
        assignments.append(f'{name}:={raw}')
        if name in ROS_OWN_PARAMETERS:
            continue
        if name not in specs:
            problems.append(f'unknown parameter {name}'
                            + (did_you_mean(name, specs) or ' (llrr-plant --help lists them)'))
            continue
        try:
            specs[name].check(parse_value(raw, name))
        except (InputError, ParameterError) as error:
            problems.append(str(error))
    if problems:
        raise UsageError(f'--set: {"; ".join(problems)}')
    return assignments


def dds_environment(profile: Path | None, environ: Mapping[str, str] = os.environ
                    ) -> tuple[dict[str, str], str | None]:
    """Return the twins' environment for Fast DDS ``profile`` (None: none), and a note.

    The profile is Fast DDS's: under another RMW (``RMW_IMPLEMENTATION``; unset is Jazzy's
    default, Fast DDS) it is left out and the note says so.

    :raises UsageError: if the profile file does not exist.
    """
    if profile is None:
        return {}, None
    if not profile.is_file():
        raise UsageError(f'--dds-profile: file not found: {profile}')
    rmw = environ.get('RMW_IMPLEMENTATION') or 'rmw_fastrtps_cpp'
    if not rmw.startswith('rmw_fastrtps'):
        return {}, f'--dds-profile left out: it is a Fast DDS profile and the RMW is {rmw}'
    return {_PROFILE_VARIABLE: str(profile.resolve())}, None


def run_fleet(args: argparse.Namespace, out: TextIO) -> int:
    """Start the twins, wait for Ctrl-C (or ``--duration``), stop them all; return the status.

    :raises UsageError: if the plan is invalid.
    :raises FleetError: if a twin exits on its own or does not stop cleanly.
    """
    twins = plan(args.count, args.prefix, args.params, args.twin_params, args.set)
    env, note = dds_environment(args.dds_profile)
    if note:
        print(f'llrr fleet: {note}', file=out, flush=True)

    stop = StopRequest()
    command = [sys.executable, '-m', 'llrr_sim.nodes.plant_node']
    failed: str | None = None
    with Children() as children:
        for twin in twins:
            proc = children.start([*command, *twin.argv], env=env)
            print(f'llrr fleet: {twin.namespace} (pid {proc.pid}): '
                  + ' '.join(map(str, twin.params_files)), file=out, flush=True)
        print(f'llrr fleet: {len(twins)} twins; llrr -n {twins[0].namespace} echo; '
              'Ctrl-C stops them all', file=out, flush=True)
        end = None if args.duration is None else time.monotonic() + args.duration
        while not stop.requested and (end is None or time.monotonic() < end):
            gone = children.exited()
            if gone is not None:
                failed = (f'{twins[children.processes.index(gone)].namespace} exited with '
                          f'status {gone.returncode}')
                break
            time.sleep(_POLL_PERIOD)
        statuses = children.stop()
    if failed:
        raise FleetError(f'{failed}; stopped the others')
    unclean = [t.namespace for t, s in zip(twins, statuses, strict=True) if s != 0]
    if unclean:
        raise FleetError(f'did not stop cleanly: {", ".join(unclean)}')
    print(f'llrr fleet: stopped {len(twins)} twins', file=out)
    return 0


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``fleet`` command to the ``llrr`` parser."""
    fleet = commands.add_parser(
        'fleet', help='start N twins, each in its own namespace (/llrr_0, ...) and process',
        description='Twin i runs llrr-plant in namespace /<prefix><i> (/llrr_0, /llrr_1, '
                    '...), its own process, with the --params files, then its own '
                    '--twin-params file, then the --set values. Ctrl-C stops them all; the '
                    'status is 0 when every twin stopped cleanly. Reach a twin with '
                    'llrr -n /llrr_1 ... (echo, pub, param, step; a recorder: llrr-recorder '
                    '--ros-args -r __ns:=/llrr_1).',
        epilog='examples: llrr fleet 4 --set publish_rate:=1000.0 | '
               "llrr fleet --twin-params patients/a.yaml patients/b.yaml | "
               "llrr fleet 3 --twin-params 'patients/p{i}.yaml'; then llrr -n /llrr_1 echo")
    fleet.add_argument('count', nargs='?', type=count,
                       help='number of twins (default: one per --twin-params file)')
    fleet.add_argument('--params', nargs='+', type=Path, default=[Path('config/llrr.yaml')],
                       metavar='FILE', help='params files every twin reads, in order '
                       '(default: config/llrr.yaml)')
    fleet.add_argument('--twin-params', nargs='+', default=[], metavar='FILE',
                       help="each twin's own params file, read after --params: one per twin, "
                       "or one pattern where {i} is the twin's index")
    fleet.add_argument('--set', nargs='+', default=[], metavar='NAME:=VALUE',
                       help='parameters for every twin, last (e.g. publish_rate:=1000.0; '
                            'NAME=VALUE works too)')
    fleet.add_argument('--prefix', default='llrr_',
                       help='namespace prefix; twin i is /<prefix><i> (default %(default)s)')
    fleet.add_argument('--dds-profile', nargs='?', type=Path, const=DDS_PROFILE, metavar='XML',
                       help='run the twins with this Fast DDS XML profile (default '
                       f'{DDS_PROFILE}: less CPU at 1 kHz); left out under another RMW')
    fleet.add_argument('--duration', type=positive, metavar='SECONDS',
                       help='stop the fleet after this long (default: at Ctrl-C)')
    fleet.set_defaults(func=run_fleet)




