"""``llrr faults``: a fault campaign's parsers, light to build (Dask loads when one runs).

``llrr faults CAMPAIGN.yaml -o DIR`` is short for ``llrr faults run CAMPAIGN.yaml -o DIR``
(:func:`llrr_sim.trials.cli.expand_shorthand`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Final, TextIO

from llrr_sim.argtypes import EXIT_USAGE
from llrr_sim.trials.cli import INSTALL_HINT, add_design_command
from llrr_sim.trials.report_cli import add_animate_option

EPILOG: Final = """\
llrr faults CAMPAIGN.yaml -o DIR is short for llrr faults run CAMPAIGN.yaml -o DIR.
A campaign (YAML, docs/safety.md "Fault campaign") lists params files of the robot, the
exercises and the patients, the faults (as fault files, without onsets), the onsets, and a
sampling (grid: every combination; lhs or sobol with runs and seed). Each run injects one
fault into one exercise of one patient and records detection, reaction, excursions, peaks,
final state and hazard; rows go to DIR/chunks/*.parquet, resumable as llrr trial's.
examples:
  llrr faults config/faults/checklist.yaml -o results/checklist --workers 2
  llrr faults report results/checklist -o results/checklist/report
"""
RUN_EPILOG: Final = """\
Runs in chunks of chunk_size runs, one Dask task each (a local cluster on 127.0.0.1 unless
--scheduler); the same command again after a stop runs only the chunks not yet written.
Exit status: 0 done, 2 wrong invocation (the campaign file), 1 failed, 130 interrupted.
"""
REPORT_EPILOG: Final = """\
Outcomes, worst first: refused (the exercise did not start), hazard (a bar broken: a hard
stop hit, the soft range passed by more than bars.soft_range, speed or interaction torque
beyond its cap by more than bars.over_cap, the leg dropping more than bars.drop), hazard,
no brake (the same, with a fault that takes a motor's torque and no brake: the robot
cannot meet the bar), late detection (a fault that would lead to a hazard undetected, not
detected within bars.detection), safe detected, safe undetected.
"""


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``faults`` command (actions ``run`` and ``report``) to ``llrr``."""
    actions = add_design_command(
        commands, 'faults', 'campaign',
        help='fault campaigns: faults x onsets x exercises x patients, on Dask',
        description='Inject faults into closed-loop exercises, one per run, over exercises, '
        'patients and onset times, on a Dask cluster; report the hazards and detection.',
        epilog=EPILOG, run_description='Run every case of CAMPAIGN.yaml and write one Parquet '
        'row per run.', run_epilog=RUN_EPILOG)
    report = actions.add_parser(
        'report', help='hazard matrix, detection latencies and worst cases of a campaign',
        description='Write report.md (the hazard matrix: fault kind x outcome, the worst case '
        'of each cell with the llrr-exercise command replaying it; what the robot cannot '
        'meet), report.json, PNGs (detection latencies, the worst case of each kind with '
        'the fault window shaded) and GIFs (the worst runs animated) into REPORT.',
        epilog=REPORT_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    report.add_argument('results', type=Path, metavar='RESULTS',
                        help='the folder llrr faults -o wrote')
    report.add_argument('-o', '--output', type=Path, required=True, metavar='REPORT',
                        help='folder for the report (created if needed)')
    add_animate_option(report)
    report.set_defaults(func=_report)


def _report(args: argparse.Namespace, out: TextIO) -> int:
    try:
        from llrr_sim.trials.campaign_report import ReportError, write_report
        from llrr_sim.trials.report_markdown import counted
    except ImportError as error:
        return _fail(f'needs the trials extra ({error.name} is missing): {INSTALL_HINT}')
    try:
        report = write_report(args.results, args.output, args.animate)
    except ReportError as error:
        return _fail(str(error), status=EXIT_USAGE)
    except OSError as error:
        return _fail(f'{error.filename or args.output}: {error.strerror or error}')
    print(f'llrr faults report: {report.runs} runs, {report.hazards} with a hazard '
          f'({report.cannot_meet} the robot cannot meet); wrote {report.markdown} and '
          f'{counted(len(report.plots), "plot")} and '
          f'{counted(len(report.animations), "GIF")}', file=out)
    return 0


def _fail(message: str, status: int = 1) -> int:
    print(f'llrr faults: error: {" ".join(message.split())}', file=sys.stderr)
    return status
