"""``llrr bag info|plot|export|recover``: the bag tools of the ``llrr`` command.

Every tool takes a bag directory or one ``.mcap`` file of it, as ``ros2 bag info`` does. The
generic tools live in :mod:`llrr_sim.bag`; ``plot`` and the telemetry columns of ``export``
are the twin's (:mod:`llrr_sim.analysis`), imported only when used.

:func:`register` adds the ``bag`` command to the ``llrr`` parser; each sub-command stores its
handler as ``func`` (``args.func(args)`` returns the exit status). :func:`main` runs the bag
tools on their own (``python -m llrr_sim.cli.bag info BAG``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from llrr_sim.bag.errors import BagError


def _run(action: Callable[[argparse.Namespace], None]) -> Callable[[argparse.Namespace], int]:
    def handler(args: argparse.Namespace) -> int:
        try:
            action(args)
        except BagError as error:
            print(f'llrr bag {args.bag_command}: error: {error}', file=sys.stderr)
            return 1
        return 0

    return handler


def _info(args: argparse.Namespace) -> None:
    from llrr_sim.bag.info import describe

    print(describe(args.bag))


def _beside(bag: Path, name: str) -> Path:
    """Default output path: ``BAG/<name>``, or ``<file stem>_<name>`` beside a ``.mcap`` file."""
    from llrr_sim.bag.reader import is_mcap_file

    return bag.with_name(f'{bag.stem}_{name}') if is_mcap_file(bag) else bag / name


def _plot(args: argparse.Namespace) -> None:
    from llrr_sim.analysis.plot import plot_bag

    print(plot_bag(args.bag, args.output or _beside(args.bag, 'plot.png')))


def _export(args: argparse.Namespace) -> None:
    from llrr_sim.analysis.twin import twin_columns
    from llrr_sim.bag.export import export_csv

    for path in export_csv(args.bag, args.output or _beside(args.bag, 'csv'),
                           args.topics or None, transform=twin_columns):
        print(path)


def _recover(args: argparse.Namespace) -> None:
    from llrr_sim.bag.recover import recover

    report = recover(args.bag)
    if report.rewritten:
        print(f'recovered {report.messages_recovered} messages in '
              f'{", ".join(report.rewritten)}; bag now holds {report.info.message_count} '
              f'messages on {len(report.info.topics)} topics')
    else:
        print(f'{args.bag}: all files complete; metadata.yaml holds '
              f'{report.info.message_count} messages')


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``bag`` with its sub-commands to the ``llrr`` command's ``subparsers``."""
    bag = subparsers.add_parser('bag', help='inspect, plot, export and recover rosbag2 bags',
                                description='Tools for rosbag2 MCAP bags.')
    tools = bag.add_subparsers(dest='bag_command', required=True, metavar='COMMAND')
    commands = {
        'info': (_info, 'topics, types, counts and duration (like ros2 bag info)'),
        'plot': (_plot, 'PNG of positions, velocities, currents and voltages'),
        'export': (_export, 'one CSV file per topic (telemetry as <field>.<joint> columns)'),
        'recover': (_recover, 'repair the bag of a killed recorder (index, metadata.yaml)'),
    }
    for name, (action, text) in commands.items():
        tool = tools.add_parser(name, help=text, description=text[0].upper() + text[1:] + '.')
        tool.add_argument('bag', type=Path, metavar='BAG',
                          help='bag directory, or one .mcap file of it')
        if name == 'plot':
            tool.add_argument('-o', '--output', type=Path,
                              help='PNG file to write (default: BAG/plot.png; for a .mcap '
                                   'file FILE_plot.png beside it)')
        if name == 'export':
            tool.add_argument('-o', '--output', type=Path,
                              help='directory for the CSV files (default: BAG/csv; for a '
                                   '.mcap file FILE_csv beside it)')
            tool.add_argument('-t', '--topics', nargs='+', help='topics to export (default all)')
        tool.set_defaults(func=_run(action))


def main(argv: Sequence[str] | None = None) -> int:
    """Run one bag tool: ``main(['info', 'bags/run1'])``; return the exit status."""
    parser = argparse.ArgumentParser(prog='llrr')
    register(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(['bag', *(sys.argv[1:] if argv is None else argv)])
    status: int = args.func(args)
    return status


if __name__ == '__main__':
    sys.exit(main())
