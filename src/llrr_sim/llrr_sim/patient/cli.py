"""``llrr patient``: the parser, light to build; the report is imported when it runs."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TextIO


def _run(args: argparse.Namespace, out: TextIO) -> int:
    from llrr_sim.patient.report import run

    return run(args, out)


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``patient`` command to the ``llrr`` parser."""
    parser = commands.add_parser(
        'patient', help="report the configured patient's leg and what the motors must give",
        description='Segment table, composite links, passive moments at a posture, and the '
        'torque and voltage each motor needs to hold and move the leg through each exercise '
        '(offline, no ROS).')
    parser.add_argument('--params', nargs='+', default=[], metavar='FILE',
                        help='params files, merged in order (e.g. config/llrr.yaml '
                        'config/patient_median.yaml); default: Table 2 and the default patient')
    parser.add_argument('--posture', nargs=3, type=float, metavar=('HIP', 'KNEE', 'ANKLE'),
                        help='posture for the passive moments, rad in the paper frames '
                        '(default: the initial positions)')
    parser.add_argument('--exercise', nargs='+', default=[], metavar='FILE',
                        help='exercise params files (exercise.start_posture, end_posture, '
                        'max_speed, e.g. config/cpm_knee.yaml); default: four examples '
                        '(knee, seated knee, hip + knee, ankle; docs/patient.md)')
    parser.add_argument('--json', action='store_true', help='print the figures as JSON')
    parser.add_argument('--plot', type=Path, metavar='PNG',
                        help='write the passive moment curves to this PNG')
    parser.set_defaults(func=_run)
