"""``llrr patient``: the parser, light to build; the loader and the report load when it runs.

The plant and the patient come from the one loader (:func:`llrr_sim.loader.load_plant`), the
exercises from the controller sections of exercise files (:func:`llrr_sim.loader.load`), as
for ``llrr-exercise`` and the controller node.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Final, TextIO

from llrr_sim.argtypes import EXIT_USAGE

if TYPE_CHECKING:
    from llrr_sim.patient.demand import Exercise

EXERCISE_NAMES: Final = ('exercise.start_posture', 'exercise.end_posture', 'exercise.max_speed')


def _exercise(path: str) -> Exercise:
    from llrr_sim import loader
    from llrr_sim.parameters import InputError
    from llrr_sim.patient.demand import Exercise

    given = {name for name, _ in loader.known_values([path])}
    missing = [name for name in EXERCISE_NAMES if name not in given]
    if missing:
        raise InputError(f'exercise file {path}: missing {", ".join(missing)}')
    exercise = loader.load([path]).control.exercise
    return Exercise(Path(path).stem, exercise.start_posture, exercise.end_posture,
                    exercise.max_speed)


def _run(args: argparse.Namespace, out: TextIO) -> int:
    """Run ``llrr patient``: a wrong file, argument or value is one line and status 2."""
    from llrr_sim import loader
    from llrr_sim.patient.report import (
        EXAMPLE_EXERCISES,
        build_report,
        format_report,
        passive_figure,
    )

    try:
        plant = loader.load_plant(args.params)
        exercises = ([_exercise(path) for path in args.exercise] if args.exercise
                     else list(EXAMPLE_EXERCISES))
        strapped = dataclasses.replace(plant.patient, enabled=True)
        posture = args.posture if args.posture is not None else [j.initial_position
                                                                 for j in plant.robot.joints]
        report = build_report(plant.robot, strapped, posture, exercises)
    except loader.LOAD_ERRORS as error:
        print(f'llrr patient: error: {error}', file=sys.stderr)
        return EXIT_USAGE
    report['patient']['enabled_in_config'] = plant.patient.enabled
    if args.plot:
        passive_figure().savefig(args.plot, dpi=110)
    print(json.dumps(report, indent=2) if args.json else format_report(report), file=out)
    return 0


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
