"""``llrr trial``: the parsers, light to build; Dask and pyarrow are imported when a study runs.

``llrr trial STUDY.yaml -o DIR`` is short for ``llrr trial run STUDY.yaml -o DIR``
(:func:`expand_shorthand`).
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Final, TextIO

from llrr_sim.argtypes import EXIT_INTERRUPTED, EXIT_USAGE, count
from llrr_sim.trials.report_cli import register as register_report

ACTIONS: Final = ('run', 'report')
INSTALL_HINT: Final = "pip install 'llrr_sim[trials]' (./dev setup does it)"
EPILOG: Final = """\
llrr trial STUDY.yaml -o DIR is short for llrr trial run STUDY.yaml -o DIR.
A study (YAML, docs/trials.md) fixes params files and --set values, gives each varied
parameter a distribution or a list of values, and a sampling (grid, lhs, sobol, saltelli)
with its number of runs and seed. Rows: DIR/chunks/*.parquet, one per run.
example:
  llrr trial config/trials/example.yaml -o results/example
"""
RUN_EPILOG: Final = """\
The study runs in chunks of chunk_size runs, one Dask task each; each finished chunk is
written as DIR/chunks/chunk-NNNNNN.parquet. Run the same command again after a stop: the
chunks already written are skipped. DIR refuses another study. Same study, same rows, bit
for bit, whatever the number of workers. A --scheduler cluster's workers need llrr_sim
with the trials extra installed; the params files are read here and sent to them.
Exit status: 0 done, 2 wrong invocation (the study file), 1 failed, 130 interrupted.
examples:
  llrr trial run config/trials/example.yaml -o results/example --workers 2
  dask scheduler --host 10.0.0.5 &  # and on each machine: dask worker tcp://10.0.0.5:8786
  llrr trial run study.yaml -o results/study --scheduler tcp://10.0.0.5:8786
"""


#: The commands whose ``run`` action may be left out: a study's and a fault campaign's.
SHORTHAND_COMMANDS: Final = ('trial', 'faults')


def expand_shorthand(argv: Sequence[str]) -> list[str]:
    """Return ``argv`` with ``run`` put after ``trial`` (or ``faults``) when no action follows.

    Only the first of those words counts: the command (``llrr trial x.yaml -o faults``).
    """
    words = list(argv)
    found = [words.index(command) for command in SHORTHAND_COMMANDS if command in words]
    if found:
        at = min(found) + 1
        if at < len(words) and words[at] not in ACTIONS and not words[at].startswith('-'):
            words.insert(at, 'run')
    return words


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``trial`` command (actions ``run`` and ``report``) to ``llrr``."""
    actions = add_design_command(
        commands, 'trial', 'study',
        help='virtual trials: one exercise over a sampled population, on Dask',
        description='Run a study of many closed-loop exercises (patients, robots and '
        'controller settings sampled from distributions) on a Dask cluster, and report on it.',
        epilog=EPILOG, run_description='Run every exercise of STUDY.yaml on a Dask cluster '
        '(default: a local one, one worker process per core) and write one Parquet row per '
        'run.', run_epilog=RUN_EPILOG)
    register_report(actions)


def add_design_command(commands: argparse._SubParsersAction[argparse.ArgumentParser],
                       command: str, design: str, *, help: str, description: str,
                       epilog: str, run_description: str, run_epilog: str
                       ) -> argparse._SubParsersAction[argparse.ArgumentParser]:
    """Add ``llrr trial`` (``design`` 'study') or ``llrr faults`` ('campaign') and its ``run``.

    ``run`` takes the ``design`` file (``STUDY.yaml``, ``CAMPAIGN.yaml``), ``-o DIR``,
    ``--scheduler`` and ``--workers``, and runs :func:`run_design`.

    :return: the command's actions, for its ``report``.
    """
    parser = commands.add_parser(command, help=help, description=description, epilog=epilog,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    actions = parser.add_subparsers(dest=f'{command}_command', required=True, metavar='ACTION')
    run = actions.add_parser(
        'run', help=f'run a {design} into a results folder (resumes a stopped one)',
        description=run_description, epilog=run_epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument(design, type=Path, metavar=f'{design.upper()}.yaml',
                     help=f'the {design} file')
    run.add_argument('-o', '--output', type=Path, required=True, metavar='DIR',
                     help=f'results folder (created; the same one resumes the {design})')
    run.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                     help='use this running Dask cluster instead of a local one')
    run.add_argument('--workers', type=count, metavar='N',
                     help='worker processes of the local cluster (default: one per core)')
    run.set_defaults(func=lambda args, out: run_design(args, out, campaign=design != 'study'))
    return actions


def run_design(args: argparse.Namespace, out: TextIO, *, campaign: bool) -> int:
    """Run the study (or, with ``campaign``, the fault campaign) of ``args``; return the status.

    ``llrr trial run`` and ``llrr faults run`` alike: one engine, one results folder, the
    same errors in one line (2 the file, 1 the run, 130 interrupted).
    """
    prog = 'llrr faults' if campaign else 'llrr trial'
    if args.scheduler and args.workers:
        return _fail('--workers is for the local cluster; a --scheduler cluster has its own',
                     status=EXIT_USAGE, prog=prog)
    try:
        from distributed.scheduler import KilledWorker

        from llrr_sim.trials.campaign import CAMPAIGN_JOB, CampaignError, load_campaign
        from llrr_sim.trials.engine import STUDY_JOB, run_study
        from llrr_sim.trials.spec import SpecError, load_study
        from llrr_sim.trials.store import StoreError, finished_chunks
    except ImportError as error:
        return _fail(f'needs the trials extra ({error.name} is missing): {INSTALL_HINT}',
                     prog=prog)
    try:
        design = load_campaign(args.campaign) if campaign else load_study(args.study)
    except (SpecError, CampaignError) as error:
        return _fail(str(error), status=EXIT_USAGE, prog=prog)
    try:
        summary = run_study(design, args.output, scheduler=args.scheduler,
                            workers=args.workers, progress=sys.stderr,
                            job=CAMPAIGN_JOB if campaign else STUDY_JOB)
    except StoreError as error:
        return _fail(str(error), prog=prog)
    except KilledWorker as error:
        return _fail(f'a chunk killed every worker that ran it ({error}); the chunks written '
                     'are kept, run the same command to resume', prog=prog)
    except OSError as error:
        return _fail(f'{error.filename or args.scheduler or "cluster"}: '
                     f'{error.strerror or error}', prog=prog)
    except KeyboardInterrupt:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # stopping: another would kill us (-2)
        done = len(finished_chunks(args.output, design))
        return _fail(f'interrupted with {done} of {design.chunks} chunks written; run the '
                     'same command to resume', status=EXIT_INTERRUPTED, prog=prog)
    print(f'{prog}: {summary.runs} runs in {summary.chunks} chunks '
          f'({summary.skipped} were done before) in {summary.wall_time:.1f} s; results in '
          f'{args.output} ({prog} report {args.output} -o {args.output}/report)', file=out)
    return 0


def _fail(message: str, status: int = 1, prog: str = 'llrr trial') -> int:
    print(f'{prog}: error: {" ".join(message.split())}', file=sys.stderr)
    return status
