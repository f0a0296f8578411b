#!/usr/bin/env python3
"""Run the shell lines of README.md and docs/*.md in order, in a fresh clone, as written.

Every line of every ```bash block runs with ``bash -c`` in a clone of this repository's
committed HEAD (the venv's editable install runs the working tree's code on the clone's
files: config/, docs/, the shipped inputs). A line that ends in ``&`` starts in the
background, as in a shell; ``kill -INT %N`` stops the block's N-th such job, and at the end
of its block every job still running gets SIGINT (Ctrl-C), then SIGKILL after
:data:`STOP_TIMEOUT`. A foreground line that has not ended after :data:`LINE_TIMEOUT` fails:
the docs must show commands that end (``--duration``, ``--count``, ``max_duration``).

Lines that need what a pip-only install has not (a system ROS 2, other machines) or that
would change this machine (installs, the README's own ``./dev`` commands, the environment)
are skipped, each for the reason :data:`SKIPS` gives; the list is printed first.

DDS stays on this machine: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the caller's
``ROS_DOMAIN_ID`` (required); run it as ``./dev docs`` for a private network namespace.
Exit status: 0 every line passed, 1 a line failed, 2 usage, 130 Ctrl-C.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

ROOT: Final = Path(__file__).resolve().parents[1]
LINE_TIMEOUT: Final = 1200.0  # the README's llrr identify alone took 5 min at load 15 on 2 cores
STOP_TIMEOUT: Final = 30.0
#: (pattern of a line, why the checker does not run it); the first match wins.
SKIPS: Final = (
    (r'^(ros2|colcon|rviz2)\b', 'needs a system ROS 2 (ros2cli, a colcon workspace)'),
    (r'^source (/opt/ros|install/)', 'needs a system ROS 2 (ros2cli, a colcon workspace)'),
    (r'^pip install', 'installs packages; the checker uses the venv ./dev setup made'),
    (r'^\./dev (demo|test)\b', "the README's two commands: .ci/run runs them itself"),
    (r'^(\.|source) \.venv/bin/activate|^export ',
     'sets the environment; the checker sets PATH and the DDS variables itself'),
    (r'^dask (scheduler|worker) |--scheduler tcp://10\.', 'needs a cluster of other machines'),
    (r'^\.\.\.', 'a placeholder for the reader'),
    (r'^llrr trial( report)? (config/trials/adult_population\.yaml|results/adult)',
     'the worked study: 11 264 exercises, about 10 min on 2 cores'),
)
_BACKGROUND: Final = re.compile(r'(?<!&)&\s*(#.*)?$')
_KILL: Final = re.compile(r'^kill -INT %(\d+)$')


@dataclass(frozen=True)
class Line:
    """One shell line of a doc (continuations joined), where it is, and what to do with it."""

    source: str
    number: int
    text: str

    @property
    def skip(self) -> str | None:
        """Return why this line is not run, or ``None``."""
        return next((why for pattern, why in SKIPS if re.search(pattern, self.text)), None)

    def __str__(self) -> str:
        return f'{self.source}:{self.number}: {self.text}'


def doc_files(root: Path) -> list[Path]:
    """Return README.md, then docs/*.md by name: the order a reader follows."""
    return [root / 'README.md', *sorted((root / 'docs').glob('*.md'))]


def shell_blocks(path: Path, root: Path) -> Iterator[list[Line]]:
    """Yield the lines of each ```bash block of ``path``, continuations joined."""
    block: list[Line] | None = None
    pending, start = '', 0
    for number, raw in enumerate(path.read_text(encoding='utf-8').splitlines(), 1):
        fence = raw.strip()
        if block is None:
            if fence in ('```bash', '```sh'):
                block = []
            continue
        if fence == '```':
            yield block
            block = None
            continue
        text = raw.strip()
        if not pending:
            start = number
        if text.endswith('\\'):
            pending += text[:-1].rstrip() + ' '
            continue
        text, pending = pending + text, ''
        if text and not text.startswith('#'):
            block.append(Line(str(path.relative_to(root)), start, text))


class Block:
    """The background jobs of one block, numbered from 1 as a shell numbers them."""

    def __init__(self, workdir: Path, environ: dict[str, str]) -> None:
        self.workdir, self.environ = workdir, environ
        self.jobs: list[tuple[Line, subprocess.Popen[bytes]]] = []
        self.logs: list[Path] = []
        self.stopped: set[int] = set()

    def start(self, line: Line, command: str, log: Path) -> None:
        with log.open('ab') as out:
            process = subprocess.Popen(['bash', '-c', command], cwd=self.workdir,
                                       env=self.environ, stdout=out, stderr=subprocess.STDOUT,
                                       start_new_session=True)
        self.jobs.append((line, process))
        self.logs.append(log)

    def stop(self, job: int) -> int | None:
        """Send job ``job`` (1-based) SIGINT and wait; return its status (None: killed)."""
        _, process = self.jobs[job - 1]
        self.stopped.add(job)
        if process.poll() is not None:
            return process.returncode
        os.killpg(process.pid, signal.SIGINT)
        try:
            return process.wait(STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
            return None

    def stop_all(self) -> list[tuple[Line, int | None]]:
        """Stop every job no ``kill -INT %N`` line stopped (those reported their own)."""
        left = [k for k in range(1, len(self.jobs) + 1) if k not in self.stopped]
        return [(self.jobs[k - 1][0], self.stop(k)) for k in left]


def run_line(line: Line, block: Block, log: Path) -> str | None:
    """Run one line; return what went wrong, or ``None``."""
    command = _BACKGROUND.sub('', line.text).rstrip()
    kills = [_KILL.match(part.strip()) for part in line.text.split('#')[0].split(';')]
    if all(kills):
        for kill in kills:
            job = int(kill.group(1)) if kill else 0
            if not 1 <= job <= len(block.jobs):
                return f'no background job %{job} in this block'
            status = block.stop(job)
            if status not in (0, 130):
                shutil.copyfile(block.logs[job - 1], log)  # the job's output, shown below
                return (f'job %{job} did not stop within {STOP_TIMEOUT:.0f} s of Ctrl-C'
                        if status is None else f'job %{job} stopped with status {status}')
        return None
    if command != line.text:
        block.start(line, command, log)
        return None
    with log.open('ab') as out:
        try:
            done = subprocess.run(['bash', '-c', command], cwd=block.workdir, env=block.environ,
                                  stdout=out, stderr=subprocess.STDOUT, timeout=LINE_TIMEOUT,
                                  check=False)
        except subprocess.TimeoutExpired:
            return f'did not end within {LINE_TIMEOUT:.0f} s: show a form that ends'
    gone = [f'%{k} ({job.text.split()[0]}) exited {p.returncode}'
            for k, (job, p) in enumerate(block.jobs, 1) if p.poll() not in (None, 0, 130)]
    if done.returncode != 0:
        return f'exit status {done.returncode}' + (f'; {", ".join(gone)}' if gone else '')
    return None


def environment(venv: Path) -> dict[str, str]:
    """Return the lines' environment: the venv first on PATH, DDS on this machine only."""
    environ = dict(os.environ)
    environ.update(PATH=f'{venv / "bin"}{os.pathsep}{environ.get("PATH", "")}',
                   VIRTUAL_ENV=str(venv), AMENT_PREFIX_PATH=str(venv),
                   ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', MPLBACKEND='Agg')
    return environ


def clone(root: Path, target: Path) -> Path:
    """Clone the committed HEAD of ``root`` into ``target``; return the clone."""
    subprocess.run(['git', 'clone', '--quiet', '--no-hardlinks', str(root), str(target)],
                   check=True)
    return target


def tail(log: Path, lines: int = 15) -> str:
    if not log.exists():
        return '    | (no output)'
    text = log.read_text(encoding='utf-8', errors='replace').splitlines()
    return '\n'.join(f'    | {t}' for t in text[-lines:])


def check(lines_by_block: Sequence[list[Line]], workdir: Path, environ: dict[str, str],
          logs: Path) -> list[tuple[Line, str]]:
    """Run every block in order; return the failed lines with what went wrong."""
    failures: list[tuple[Line, str]] = []
    for index, lines in enumerate(lines_by_block):
        block = Block(workdir, environ)
        try:
            for line in lines:
                if line.skip:
                    continue
                log = logs / f'{index:03d}-{line.number:04d}.log'
                started = time.monotonic()
                problem = run_line(line, block, log)
                took = time.monotonic() - started
                print(f'{"FAIL" if problem else "ok  "} {took:6.1f} s  {line}', flush=True)
                if problem:
                    failures.append((line, problem))
                    print(f'    {problem}\n{tail(log)}', flush=True)
        finally:
            for job, status in block.stop_all():
                if status not in (0, 130):
                    why = ('background job did not stop within '
                           f'{STOP_TIMEOUT:.0f} s of Ctrl-C' if status is None
                           else f'background job stopped with status {status}')
                    failures.append((job, why))
                    print(f'FAIL (background) {job}: {why}', flush=True)
    return failures


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.split('\n\n')[0] if __doc__ else None,
        epilog='Needs ROS_DOMAIN_ID (a domain of your own); ./dev docs sets one and runs '
        'this in a private network namespace.')
    parser.add_argument('--list', action='store_true',
                        help='print each line and whether it runs; run nothing')
    parser.add_argument('--keep', action='store_true', help='keep the clone and the logs')
    parser.add_argument('--venv', type=Path, default=ROOT / '.venv',
                        help='the venv with llrr installed (default: .venv)')
    parser.add_argument('--only', nargs='+', metavar='DOC',
                        help='run only these files (README.md, docs/bags.md, ...), in order')
    args = parser.parse_args(argv)
    # Started as a background job (`.ci/run ... &`, nohup), this process ignores SIGINT,
    # and an ignored signal stays ignored across exec: a documented `llrr view ... &` then
    # ignored the `kill -INT %1` after it. A handler (unlike SIG_IGN) is reset by exec.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    files = doc_files(ROOT) if not args.only else [ROOT / name for name in args.only]
    missing = [str(path) for path in files if not path.is_file()]
    if missing:
        print(f'check_docs: error: no such file: {", ".join(missing)}', file=sys.stderr)
        return 2
    blocks = [b for path in files for b in shell_blocks(path, ROOT) if b]
    skipped = [line for b in blocks for line in b if line.skip]
    print(f'check_docs: {sum(map(len, blocks)) - len(skipped)} lines to run, '
          f'{len(skipped)} skipped:')
    for line in skipped:
        print(f'  skip ({line.skip}): {line}')
    if args.list:
        for line in (x for b in blocks for x in b if not x.skip):
            print(f'  run: {line}')
        return 0
    if 'ROS_DOMAIN_ID' not in os.environ:
        print('check_docs: error: set ROS_DOMAIN_ID to a domain of your own (or use ./dev '
              'docs)', file=sys.stderr)
        return 2
    scratch = Path(tempfile.mkdtemp(prefix='llrr-docs-'))
    try:
        workdir = clone(ROOT, scratch / 'llrr')
        logs = scratch / 'logs'
        logs.mkdir()
        failures = check(blocks, workdir, environment(args.venv.resolve()), logs)
    except KeyboardInterrupt:  # the block's jobs were stopped on the way out
        print('check_docs: interrupted', file=sys.stderr)
        return 130
    finally:
        if args.keep:
            print(f'check_docs: clone and logs kept in {scratch}')
        else:
            shutil.rmtree(scratch, ignore_errors=True)
    print(f'check_docs: {len(failures)} failed' + ''.join(f'\n  {line}: {why}'
                                                        for line, why in failures))
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main())
