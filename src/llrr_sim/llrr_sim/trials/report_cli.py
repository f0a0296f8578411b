"""``llrr trial report``: the parser, light to build; the report is imported when it runs.

``llrr`` builds every command's parser at start-up, so this module imports no pandas, scipy
or matplotlib (:mod:`llrr_sim.trials.report` does).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Final, TextIO

from llrr_sim.argtypes import count_or_none
from llrr_sim.trials.report_markdown import DEFAULT_ANIMATIONS, DEFAULT_BAR_DEG

PROG: Final = 'llrr trial report'
DESCRIPTION: Final = (
    "Report a study's results: pass rates by patient group, the worst runs with the "
    'llrr-exercise command replaying each, PNG plots and sensitivity indices (Sobol for a '
    'saltelli design); writes report.md, report.json and the PNGs into REPORT.')
EPILOG: Final = (
    'pass: completed, no safety event, every joint rms error within the bar (the study\'s '
    f'report.rms_bar, default {DEFAULT_BAR_DEG:g} deg). See docs/trials.md.')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``llrr trial report`` to ``parser``."""
    parser.add_argument('results', type=Path, metavar='RESULTS',
                        help='the folder llrr trial -o wrote')
    parser.add_argument('-o', '--output', type=Path, required=True, metavar='REPORT',
                        help='folder for the report (created if needed)')
    parser.add_argument('--rms-bar', metavar='ANGLE',
                        help='override the bar: rad, or "2 deg"')
    add_animate_option(parser)


def add_animate_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--animate N`` (``args.animate``), as the trial and the fault report take it."""
    parser.add_argument('--animate', type=count_or_none, default=DEFAULT_ANIMATIONS,
                        metavar='N', help='rerun the N worst runs and write each as a GIF of '
                        'a few seconds beside the report (default %(default)s; 0: none)')


def register(actions: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``report`` action to ``llrr trial``."""
    parser = actions.add_parser('report', help='pass rates, worst runs, plots and '
                                'sensitivity of a results folder', description=DESCRIPTION,
                                epilog=EPILOG)
    add_arguments(parser)
    parser.set_defaults(func=_run)


def _run(args: argparse.Namespace, out: TextIO) -> int:
    """Write the report ``args`` ask for; print one summary line to ``out``; return the status.

    Errors are one line on stderr (status 2 wrong input, 1 the report cannot be written).
    """
    from llrr_sim.trials.report import ReportError, write_report
    from llrr_sim.trials.report_markdown import counted, percent

    bar = None if args.rms_bar is None else (
        float(args.rms_bar) if _is_number(args.rms_bar) else args.rms_bar)
    try:
        report = write_report(args.results, args.output, bar, args.animate)
    except ReportError as error:
        return _fail(str(error), 2)
    except OSError as error:
        return _fail(f'{error.filename or args.output}: {error.strerror or error}', 1)
    print(f'{report.runs} runs, pass rate {percent(report.pass_rate)}; wrote '
          f'{report.markdown}, {report.data.name}, {counted(len(report.plots), "plot")} and '
          f'{counted(len(report.animations), "GIF")}', file=out)
    return 0


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _fail(message: str, code: int) -> int:
    print(f'{PROG}: error: {" ".join(message.split())}', file=sys.stderr)
    return code
