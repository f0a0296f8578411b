"""``llrr-simulate``: run the plant offline on motor voltages; write CSV, .npz or Parquet.

Exit status: 0 on success, 2 when an input is wrong (an argument, a params file, a
parameter value, a voltage or a profile), 1 when the run or writing its results fails.
Every failure is one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Final, TextIO

import numpy as np

from llrr_sim.argtypes import (
    EXIT_FAILED,
    EXIT_USAGE,
    OneLineParser,
    add_set_option,
    check_writable,
    positive,
)
from llrr_sim.loader import LOAD_ERRORS, PlantSettings, load_plant, parse_assignment
from llrr_sim.model.params import JOINT_NAMES, to_flat
from llrr_sim.model.simulator import Trajectory, simulate
from llrr_sim.model.warmup import COMPILE_NOTE, noting_compiles
from llrr_sim.parameters import InputError
from llrr_sim.simulate.output import FORMATS, RunInfo, output_writer, write_csv
from llrr_sim.simulate.profile import VoltageProfile, parse_voltage_steps, read_profile
from llrr_sim.simulate.progress import ProgressLine

PROG: Final = 'llrr-simulate'
# The samples are held in memory (about 300 bytes each) before they are written; beyond
# this a run is a mistake (a rate meant in kHz) rather than a plan.
MAX_SAMPLES: Final = 2_000_000
# A run longer than this (wall seconds) shows progress on a terminal.
PROGRESS_DELAY: Final = 0.5
USER_ERRORS: Final = LOAD_ERRORS  # also what profiles and output checks raise (InputError)

DESCRIPTION: Final = ('Run the LLRR plant offline on motor voltages; write its outputs as CSV, '
                      'NumPy .npz or Parquet, and optionally a PNG plot.')
EPILOG: Final = """\
parameters: the flat names of the plant node (hip.mass, knee.static_friction, gravity,
  supply_voltage, limits_enabled, <joint>.initial_position, integration_step, ...);
  files are merged in order, then --set overrides apply; values are YAML
  (--set gravity=[0.0,0.0,0.0] --set limits_enabled=false --set hip.mass=2.0).
voltage profile CSV: header time,hip,knee,ankle (s, V); times start at 0 and increase
  strictly; each row's voltages are held until the next row's time (zero-order hold), the
  last row until the end of the run.
outputs: time, then <joint>_position,_velocity,_current,_effort for hip, knee, ankle
  (s, rad, rad/s, A, N m), one row per sample at t = k/rate from 0 to the duration.
  The --output suffix chooses the format (no suffix: CSV):
  .csv      text, each number in the shortest form that reads back to the same float;
  .npz      NumPy (np.load), one float64 array per column, plus columns, integration_step,
            rate, duration, input, command, params and units (JSON); much faster to write;
  .parquet  the same columns, the run's metadata in the schema (needs pyarrow).
exit status: 0 ok, 2 wrong input, 1 the run or writing its output failed.
"""


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``llrr-simulate``."""
    parser = OneLineParser(prog=PROG, description=DESCRIPTION, epilog=EPILOG,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--params', nargs='+', default=[], metavar='FILE',
                        help='ROS 2 params files of the plant node, later ones override '
                             '(default: the paper\'s Table 2)')
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--voltage', nargs='+', metavar='JOINT=VOLTS',
                        help='constant motor voltages from t = 0, e.g. hip=10 (others 0 V)')
    source.add_argument('--profile', metavar='CSV', help='voltage profile file')
    parser.add_argument('--duration', type=positive, required=True, metavar='SECONDS',
                        help='simulated time')
    parser.add_argument('--rate', type=positive, default=1000.0, metavar='HZ',
                        help='output samples per second (default: 1000)')
    add_set_option(parser)
    parser.add_argument('--output', metavar='FILE',
                        help=f'output file, {"/".join(FORMATS)} by its suffix '
                             '(default: CSV on standard output)')
    parser.add_argument('--plot', metavar='PNG', help='also plot the run to this PNG file')
    parser.add_argument('--progress', action='store_true',
                        help='show progress on stderr even when it is not a terminal')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``llrr-simulate`` with ``argv`` (default: the command line); return the exit code."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as done:  # --help, or a usage error already printed in one line
        return done.code if isinstance(done.code, int) else 0
    try:
        run(args, stdout=sys.stdout, stderr=sys.stderr,
            command=sys.argv[1:] if argv is None else argv)
    except USER_ERRORS as error:
        return _fail(str(error), EXIT_USAGE)
    except BrokenPipeError:
        # The reader of standard output went away (| head); stop quietly.
        sys.stdout = open(os.devnull, 'w')  # noqa: SIM115
        return EXIT_FAILED
    except OSError as error:
        return _fail(f'{error.filename or "standard output"}: {error.strerror}', EXIT_FAILED)
    except MemoryError:
        return _fail('out of memory: shorten --duration or lower --rate', EXIT_FAILED)
    except KeyboardInterrupt:
        return _fail('interrupted', 130)
    return 0


def run(args: argparse.Namespace, *, stdout: TextIO, stderr: TextIO,
        command: Sequence[str] = ()) -> Trajectory:
    """Simulate as ``args`` ask, write the results; return the trajectory.

    ``command`` (the arguments) is recorded in the binary outputs.

    :raises LOAD_ERRORS: for wrong input (InputError among them), before any work.
    :raises OSError: if an output cannot be written.
    """
    settings = load_plant(args.params, [parse_assignment(item) for item in args.overrides])
    voltage = read_profile(args.profile) if args.profile else parse_voltage_steps(args.voltage)
    _check_samples(args.duration, args.rate)
    writer = output_writer(Path(args.output)) if args.output else None
    for target in (args.output, args.plot):
        if target:
            check_writable(Path(target))
    for warning in (*settings.warnings, *_saturation_warnings(voltage, settings),
                    *_grid_warnings(args.rate, settings.integration_step)):
        print(f'{PROG}: warning: {warning}', file=stderr)

    progress = None
    if args.progress or stderr.isatty():
        progress = ProgressLine(stderr, args.duration,
                                delay=0.0 if args.progress else PROGRESS_DELAY)
    # A constant input as an array spares one profile look-up per integration step.
    source = voltage.volts[0] if len(voltage.times) == 1 else voltage
    with noting_compiles(lambda: print(f'{PROG}: {COMPILE_NOTE} ...', file=stderr,
                                       flush=True)):
        trajectory = simulate(settings.params, source, args.duration, args.rate,
                              integration_step=settings.integration_step, progress=progress)
    if progress:
        progress.finish()

    if writer:
        info = RunInfo(integration_step=settings.integration_step, rate=args.rate,
                       duration=args.duration, input=_describe(args.profile, voltage),
                       command=shlex.join([PROG, *command]), params=to_flat(settings.params))
        try:
            writer(trajectory, Path(args.output), info)
        except OSError as error:
            # A failed flush on close carries no file name; pyarrow's errors no strerror.
            raise OSError(error.errno, error.strerror or str(error), args.output) from None
    else:
        write_csv(trajectory, stdout)
        stdout.flush()
    if args.plot:
        from llrr_sim.simulate import plot  # matplotlib: half a second, only for a plot

        name = Path(args.profile).name if args.profile else None
        title = f'{PROG}: {_describe(name, voltage)}, {args.duration:g} s'
        limit = settings.params.supply_voltage  # the model clamps the input to the supply
        applied = np.clip(voltage.at(trajectory.time), -limit, limit)
        plot.save_png(plot.trajectory_figure(trajectory, title, inputs={'voltage': applied}),
                      args.plot)
    return trajectory


def _check_samples(duration: float, rate: float) -> None:
    samples = math.floor(duration * rate) + 1
    if samples > MAX_SAMPLES:
        raise InputError(f'--duration {duration:g} s at --rate {rate:g} Hz gives {samples} '
                         f'samples, more than {MAX_SAMPLES}; lower --rate')


def _saturation_warnings(voltage: VoltageProfile, settings: PlantSettings) -> list[str]:
    limit = settings.params.supply_voltage
    peaks = np.max(np.abs(voltage.volts), axis=0)
    return [f'{joint} voltage {peak:g} V exceeds supply_voltage {limit:g} V; clamped'
            for joint, peak in zip(JOINT_NAMES, peaks, strict=True) if peak > limit]


def _grid_warnings(rate: float, step: float) -> list[str]:
    steps_per_sample = 1.0 / (rate * step)
    if abs(steps_per_sample - round(steps_per_sample)) <= 1e-9 * steps_per_sample:
        return []
    return [f'--rate {rate:g} Hz is not a whole number of integration steps '
            f'({step:g} s); sample times are rounded to the step grid (see the time column)']


def _describe(profile_path: str | None, voltage: VoltageProfile) -> str:
    if profile_path:
        return f'voltage profile {profile_path}'
    volts = voltage(0.0)
    return ', '.join(f'{joint} {v:g} V' for joint, v in zip(JOINT_NAMES, volts, strict=True))


def _fail(message: str, code: int) -> int:
    # Some messages (YAML parser errors) span lines; the contract is one line.
    one_line = ' '.join(line.strip() for line in message.splitlines() if line.strip())
    print(f'{PROG}: error: {one_line}', file=sys.stderr)
    return code


if __name__ == '__main__':
    sys.exit(main())
