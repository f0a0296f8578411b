"""``llrr-exercise``: run an exercise in closed loop against the model, no ROS.

The controller and safety monitor are the ones the ``llrr-controller`` node runs. Exit
status: 0 the exercise completed; 3 it was refused before it started (the reason on
stderr, nothing written); 4 a safety fault stopped it (results written); 2 wrong input;
1 the run or writing its results failed. Every failure is one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Final

import numpy as np

from llrr_sim.argtypes import (
    EXIT_FAILED,
    EXIT_USAGE,
    OneLineParser,
    add_set_option,
    check_writable,
    positive,
)
from llrr_sim.control.closed_loop import Disturbance, ExerciseRun, run_exercise
from llrr_sim.control.safety import MotionRefused
from llrr_sim.exercise.output import figure, report, write_csv
from llrr_sim.faults.spec import Fault, FaultError, load_faults, parse_entry
from llrr_sim.loader import LOAD_ERRORS, ExerciseSettings, load, parse_assignment
from llrr_sim.parameters import InputError
from llrr_sim.scene import animation
from llrr_sim.scene.leg import load_leg
from llrr_sim.scene.run import from_exercise
from llrr_sim.simulate.plot import save_png
from llrr_sim.simulate.profile import read_profile

PROG: Final = 'llrr-exercise'
EXIT_REFUSED: Final = 3
EXIT_FAULT: Final = 4
# LOAD_ERRORS are also what profiles and output checks raise (InputError).
USER_ERRORS: Final = (*LOAD_ERRORS, FaultError)

DESCRIPTION: Final = ('Run a continuous-passive-motion exercise in closed loop against the '
                      'LLRR model (controller, safety monitor, plant; no ROS); write a CSV '
                      'log, a JSON report and a PNG plot.')
EPILOG: Final = """\
parameters: the llrr_plant sections of the files give the plant (as llrr-simulate), the
  llrr_controller sections give exercise.*, controller.* and safety.*; files are merged
  in order, then --set overrides apply, values are YAML:
  --set exercise.repetitions=1 --set controller.feedforward=none --set gravity=[0,0,0]
faults: --fault FILE.yaml (one fault, a list, or faults: [...]) or --fault ENTRY, an
  entry being kind,key=value,... or one YAML mapping {kind: ..., ...} (repeatable;
  docs/safety.md, Faults, lists the kinds):
  --fault clonus,joint=knee,onset=2,end=5,amplitude=4,frequency=6
  --fault power_loss,onset=1.5,brake=40
disturbance CSV: header time,hip,knee,ankle (s, N m, external joint torque); times start
  at 0 and increase strictly; each row holds until the next (zero-order hold).
output CSV: time, then <joint>_reference,_position,_velocity,_voltage,_current for hip,
  knee, ankle (s, rad, rad, rad/s, V, A), one row per control period.
report JSON: joints.<joint>.{rms_error, max_error (rad), peak_current (A), peak_voltage
  (V)}, completed, repetitions, safety_events [{time, kind, joint, value}],
  supply_energy (J), duration (s), rejected_inputs, feedforward.
exit status: 0 completed, 3 refused before the start, 4 stopped by a safety fault,
  2 wrong input, 1 the run or writing its output failed.
example:
  llrr-exercise --params config/llrr.yaml config/cpm_knee.yaml --output run.csv \\
      --report report.json --plot run.png
"""


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``llrr-exercise``."""
    parser = OneLineParser(prog=PROG, description=DESCRIPTION, epilog=EPILOG,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--params', nargs='+', default=[], metavar='FILE',
                        help='ROS 2 params files (plant and controller), later ones override')
    add_set_option(parser)
    parser.add_argument('--disturbance', metavar='CSV',
                        help='external joint torques over time (a spasm, a hand)')
    parser.add_argument('--fault', action='append', default=[], metavar='FILE|ENTRY',
                        dest='faults',
                        help='inject faults: a YAML file (.yaml/.yml) or kind,key=value,... '
                             '(repeatable)')
    parser.add_argument('--duration', type=positive, metavar='SECONDS',
                        help='simulated time (default: the exercise plus 0.5 s)')
    parser.add_argument('--output', metavar='CSV', help='write the log as CSV')
    parser.add_argument('--report', metavar='JSON', help='write the report as JSON')
    parser.add_argument('--plot', metavar='PNG', help='plot the run to this PNG file')
    parser.add_argument('--animate', metavar='GIF',
                        help='animate the leg to this .gif (or .mp4 with ffmpeg): llrr animate')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``llrr-exercise`` with ``argv`` (default: the command line); return the exit code."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as done:  # --help, or a usage error already printed in one line
        return done.code if isinstance(done.code, int) else 0
    try:
        run = execute(args)
    except MotionRefused as refusal:
        return _fail(f'exercise refused: {refusal}', EXIT_REFUSED)
    except USER_ERRORS as error:
        return _fail(str(error), EXIT_USAGE)
    except OSError as error:
        return _fail(f'{error.filename or "output"}: {error.strerror}', EXIT_FAILED)
    except KeyboardInterrupt:
        return _fail('interrupted', 130)
    if run.fault is not None:
        fault = run.fault
        print(f'{PROG}: safety fault: {fault.kind} on {fault.joint} ({fault.value:.4g}) at '
              f't = {fault.time:.3f} s; the leg was held', file=sys.stderr)
        return EXIT_FAULT
    return 0


def execute(args: argparse.Namespace) -> ExerciseRun:
    """Run the exercise ``args`` describe and write the outputs; return the run.

    :raises MotionRefused: if the exercise may not start (nothing is written).
    :raises LOAD_ERRORS: for wrong input (InputError among them), before any work.
    :raises OSError: if an output cannot be written.
    """
    overrides = [parse_assignment(item) for item in args.overrides]
    settings = load(args.params, overrides)
    disturbance = _disturbance(args.disturbance) if args.disturbance else None
    faults = read_faults(args.faults)
    if args.animate and Path(args.animate).suffix not in animation.SUFFIXES:
        raise InputError(f'--animate {args.animate}: must end in .gif or .mp4')
    for target in (args.output, args.report, args.plot, args.animate):
        if target:
            check_writable(Path(target))
    for warning in settings.warnings:
        print(f'{PROG}: warning: {warning}', file=sys.stderr)
    run = run_exercise(settings.plant.params, settings.control,
                       settings.plant.integration_step, disturbance, duration=args.duration,
                       faults=faults)
    _write(args, run, settings, faults)
    if args.animate:
        leg = load_leg(args.params, overrides)
        animation.animate(from_exercise(run, leg, disturbance, PROG, faults), args.animate)
    summary = report(run)
    worst = max(summary['joints'].values(), key=lambda metrics: metrics['max_error'])
    print(f'{PROG}: {"completed" if run.completed else "not completed"}, '
          f'{run.repetitions} repetitions, max error {math.degrees(worst["max_error"]):.3f} deg, '
          f'{len(run.events)} safety events', file=sys.stderr)
    return run


def _disturbance(path: str) -> Disturbance:
    profile = read_profile(path, kind='disturbance')
    return Disturbance(np.array(profile.times), np.array(profile.volts))


def read_faults(items: Sequence[str]) -> tuple[Fault, ...]:
    """Return the faults of ``--fault`` items: fault files (.yaml) and one-line entries."""
    faults: list[Fault] = []
    for item in items:
        if Path(item).suffix in ('.yaml', '.yml'):
            faults.extend(load_faults(item))
        else:
            faults.append(parse_entry(item))
    return tuple(faults)


def _write(args: argparse.Namespace, run: ExerciseRun, settings: ExerciseSettings,
           faults: Sequence[Fault]) -> None:
    if args.output:
        with open(args.output, 'w', encoding='utf-8', newline='') as stream:
            write_csv(run, stream)
    if args.report:
        extra = {'feedforward': settings.control.controller.feedforward}
        Path(args.report).write_text(json.dumps(report(run, extra), indent=2) + '\n',
                                     encoding='utf-8')
    if args.plot:
        title = (f'{PROG}: {" + ".join(Path(p).name for p in args.params) or "defaults"}, '
                 f'feedforward {settings.control.controller.feedforward}')
        save_png(figure(run, title, settings.plant.params, settings.control.safety,
                        faults), args.plot)


def _fail(message: str, code: int) -> int:
    one_line = ' '.join(line.strip() for line in message.splitlines() if line.strip())
    print(f'{PROG}: error: {one_line}', file=sys.stderr)
    return code


if __name__ == '__main__':
    sys.exit(main())
