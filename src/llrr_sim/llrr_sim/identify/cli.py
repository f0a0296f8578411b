"""``llrr identify`` and ``llrr excite``: thin front ends of the identification layer."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

import numpy as np

from llrr_sim.argtypes import positive
from llrr_sim.identify.errors import IdentifyError
from llrr_sim.identify.options import (
    DEFAULT_RESYNC_PERIOD,
    DEFAULT_WINDOW,
    ExcitationSpec,
    FitOptions,
)

#: ``player(profile_csv, bag, args, out)`` plays a profile on the running plant into a bag:
#: a ROS client, so the ``llrr`` layer above gives it (:mod:`llrr_sim.cli.excite_play`).
Player = Callable[[Path, Path, argparse.Namespace, TextIO], None]


def register(commands: argparse._SubParsersAction,  # type: ignore[type-arg]
             player: Player) -> None:
    """Add ``identify`` and ``excite`` to the ``llrr`` sub-commands; ``player`` for --play."""
    spec, fit = ExcitationSpec(), FitOptions()
    identify = commands.add_parser(
        'identify', help='fit the twin to bags of the robot (docs/identification.md)',
        description='Fit the twin\'s parameters to recorded joint states and motor currents: '
        'linear least squares on the inverse-dynamics regressor, then a simulation-error fit '
        'of the hybrid model on multiple-shooting segments. Writes a params file that '
        'overlays --params, with each value\'s standard uncertainty.')
    identify.add_argument('bags', nargs='+', type=Path, metavar='BAG', help='training bags')
    identify.add_argument('--params', nargs='+', default=[], metavar='FILE',
                          help='base params files (default: Table 2)')
    identify.add_argument('--free', help='comma-separated names to fit (default: everything '
                          'the bags can identify), e.g. knee.coulomb_friction,knee.mass')
    identify.add_argument('--validate', type=Path, metavar='BAG', help='validation bag')
    identify.add_argument('-o', '--output', type=Path, required=True,
                          help='params file to write (e.g. config/identified.yaml)')
    identify.add_argument('--report', type=Path, help='PNG: measured vs twin and residuals')
    identify.add_argument('--segment', type=positive, default=fit.segment,
                          help='multiple-shooting segment length, s (default %(default)s)')
    identify.add_argument('--integration-step', type=positive, default=fit.integration_step,
                          help='integration step of the fit, s (default %(default)s)')
    identify.add_argument('--evaluations', type=int, default=fit.final_evaluations,
                          help='evaluations of the fit on all segments after the coarse fit '
                          '(default %(default)s; the output says whether it converged)')
    identify.add_argument('--resync-period', type=positive, default=DEFAULT_RESYNC_PERIOD,
                          help='the shadow\'s resync period the thresholds are derived for, s '
                          '(default %(default)s)')
    identify.add_argument('--window', type=positive, default=DEFAULT_WINDOW,
                          help='the shadow\'s residual window, s (default %(default)s)')
    identify.set_defaults(func=run_identify)

    excite = commands.add_parser(
        'excite', help='design a multisine excitation; write its voltage profile CSV, or '
        'play it on the running plant into a bag',
        description='Design per-joint multisine motions inside the soft range of motion '
        '(with stick and break-away phases) and write the open-loop voltage profile '
        '(time,hip,knee,ankle, as llrr-simulate --profile reads it). With --play, send it '
        'open loop to the running plant or robot driver (as llrr pub --profile does; no plant '
        'is started) while an llrr-recorder subprocess records --bag, then send 0 V (also on '
        'Ctrl-C) and stop the recorder; the bag loads in llrr identify as it is. Start the '
        'plant at rest in its initial pose (llrr reset), which the profile starts from.')
    excite.add_argument('-o', '--output', type=Path,
                        help='profile CSV (required without --play; with it default '
                        '<bag>.csv)')
    excite.add_argument('--play', action='store_true',
                        help='play the profile on the running plant and record --bag; fails '
                        'if no plant subscribes the voltage topics within --timeout')
    excite.add_argument('--bag', type=Path,
                        help='with --play: bag directory to create (default bags/excite-<time>)')
    excite.add_argument('--profile', type=Path, metavar='CSV',
                        help='with --play: play this profile (one written with -o, or a part '
                        'of it) instead of designing one')
    excite.add_argument('--rate', type=positive, default=20.0,
                        help='with --play: re-send rate, Hz, as llrr pub (default %(default)s)')
    excite.add_argument('--params', nargs='+', default=[], metavar='FILE',
                        help='params files of the nominal model (default: Table 2)')
    excite.add_argument('--duration', type=positive, default=spec.duration,
                        help='seconds (default %(default)s)')
    excite.add_argument('--band', type=positive, nargs=2, default=list(spec.band),
                        metavar=('LOW', 'HIGH'), help='Hz (default %(default)s)')
    excite.add_argument('--max-speed', type=positive, default=spec.max_speed,
                        help='rad/s (default %(default)s)')
    excite.add_argument('--max-voltage', type=positive, default=spec.max_voltage,
                        help='V (default %(default)s)')
    excite.add_argument('--rom-margin', type=float, default=spec.rom_margin,
                        help='soft range = hard stops shrunk by this, rad (default: the '
                        'control layer\'s safety.rom_margin, %(default).4f)')
    excite.add_argument('--seed', type=int, default=spec.seed, help='phases seed')
    excite.set_defaults(func=run_excite, player=player)


def _base(files: list[str]) -> tuple[object, float]:
    from llrr_sim.loader import LOAD_ERRORS, load_plant

    try:
        settings = load_plant(files)
    except LOAD_ERRORS as error:
        raise IdentifyError(str(error)) from None
    return settings.params, settings.integration_step


def run_excite(args: argparse.Namespace, out: TextIO) -> None:
    """Design the excitation, check it on the nominal model, write the CSV; play it (--play)."""
    from llrr_sim.identify.excite import (
        check_motion,
        design,
        minimum_sample_rate,
        profile,
        run_excitation,
        write_profile,
    )
    from llrr_sim.model.params import PlantParams

    output, bag = _excite_paths(args)
    nominal, step = _base(args.params)
    assert isinstance(nominal, PlantParams)
    spec = ExcitationSpec(duration=args.duration, band=tuple(args.band),
                          max_speed=args.max_speed, max_voltage=args.max_voltage,
                          rom_margin=args.rom_margin, seed=args.seed)
    args.minimum_rate = minimum_sample_rate(nominal, spec.command_rate)
    if bag is not None and args.profile is not None:
        args.player(args.profile, bag, args, out)
        return
    excitation = design(nominal, spec)
    rows = profile(nominal, excitation, step)
    run = run_excitation(nominal, nominal, excitation, rate=spec.command_rate, step=step,
                         closed_loop=False)
    for problem in check_motion(run, excitation):
        print(f'llrr excite: warning: on the nominal model {problem}', file=sys.stderr)
    write_profile(output, rows)  # an OSError is a failure (status 1), its file named
    print(f'{output}: {len(rows)} rows over {rows[-1, 0]:.1f} s, |U| <= '
          f'{np.abs(rows[:, 1:]).max():.1f} V; open loop'
          + ('' if bag else f' (llrr pub --profile {output})'), file=out, flush=True)
    if bag is not None:
        args.player(output, bag, args, out)


def _excite_paths(args: argparse.Namespace) -> tuple[Path, Path | None]:
    """Return the profile CSV and, with ``--play``, the bag to record."""
    if not args.play:
        if args.output is None:
            raise IdentifyError('give -o PROFILE.csv, or --play to play it into a bag')
        if args.bag is not None or args.profile is not None:
            raise IdentifyError('--bag and --profile go with --play')
        return args.output, None
    from datetime import UTC, datetime

    stamp = datetime.now(UTC).strftime('%Y%m%d-%H%M%S')
    bag: Path = args.bag or Path('bags') / f'excite-{stamp}'
    if bag.exists():
        raise IdentifyError(f'{bag} exists already; choose another --bag')
    bag.parent.mkdir(parents=True, exist_ok=True)
    return args.output or bag.with_name(bag.name + '.csv'), bag


def run_identify(args: argparse.Namespace, out: TextIO) -> None:
    """Load, fit, validate, write the params file and the report."""
    from llrr_sim.identify.fit import (
        Prediction,
        Problem,
        Segments,
        channel_stats,
        identify,
        noise_floor,
    )
    from llrr_sim.identify.output import estimate_table, params_document, stats_table, write_report
    from llrr_sim.identify.recording import load_recording
    from llrr_sim.identify.shadow import thresholds
    from llrr_sim.model.params import PlantParams

    base, _ = _base(args.params)
    assert isinstance(base, PlantParams)
    free = None if args.free is None else [n.strip() for n in args.free.split(',') if n.strip()]
    if args.evaluations < 1:
        raise IdentifyError(f'--evaluations {args.evaluations}: at least 1')
    options = FitOptions(segment=args.segment, integration_step=args.integration_step,
                         final_evaluations=args.evaluations)
    training = [load_recording(bag) for bag in args.bags]
    validation = load_recording(args.validate) if args.validate else None
    for recording in [*training, *([validation] if validation else [])]:
        print(f'{recording.name}: {recording.duration:.1f} s at {1 / recording.period:.0f} Hz, '
              f'voltages: {recording.voltage_source}', file=out)
    result, problem = identify(training, base, free, options,
                               log=lambda line: print(line, file=out))
    print('\n'.join(estimate_table(result)), file=out)
    if result.command_delay is not None:  # the validation takes the commands as the fit did
        options = dataclasses.replace(options, command_delay=result.command_delay[0])
    for warning in result.warnings:
        print(f'llrr identify: warning: {warning}', file=sys.stderr)
    def predicted(segments: Segments, noise_position: np.ndarray,
                  noise_current: np.ndarray | None) -> list[Prediction]:
        twin = Problem(result.params, [], segments, noise_position, noise_current)
        return segments.predictions(twin.corrected_states(np.zeros(0)))

    panels = [('training', predicted(problem.segments, result.noise_position,
                                     result.noise_current))]
    print('\n'.join(stats_table('training', channel_stats(panels[0][1]),
                                result.noise_position, result.noise_current)), file=out)
    if validation is not None:
        segments = Segments([validation], options, validation.current is not None)
        noise_current = None if validation.current is None else noise_floor(validation.current)
        checked = predicted(segments, noise_floor(validation.position), noise_current)
        panels.append(('validation', checked))
        print('\n'.join(stats_table('validation', channel_stats(checked),
                                    noise_floor(validation.position), noise_current)),
              file=out)
    limits = thresholds(training, result.params, options.integration_step,
                        args.resync_period, args.window)
    args.output.write_text(params_document(
        result, limits, base_files=args.params, bags=[str(b) for b in args.bags],
        integration_step=options.integration_step, resync_period=args.resync_period,
        window=args.window), encoding='utf-8')  # an OSError is a failure (status 1)
    if args.report is not None:
        write_report(args.report, panels)
    print(f'wrote {args.output}' + (f' and {args.report}' if args.report else '') +
          f' ({result.simulated_seconds:.0f} simulated s in {result.evaluations} runs)',
          file=out)
