"""scripts/check_docs.py: which shell lines of the docs it runs, and how (no line is run here).

Running them is `./dev docs` (in .ci/run after ./dev test); this checks, fast, that every
documented command is either run or skipped for a stated reason, and that no foreground line
starts a node that never ends.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_SPEC = importlib.util.spec_from_file_location('check_docs', ROOT / 'scripts/check_docs.py')
assert _SPEC is not None and _SPEC.loader is not None
check_docs = importlib.util.module_from_spec(_SPEC)
sys.modules['check_docs'] = check_docs
_SPEC.loader.exec_module(check_docs)

#: Commands that run until Ctrl-C unless told otherwise.
SERVERS = re.compile(
    r'^(llrr-plant|llrr-recorder|llrr-shadow|llrr-controller|llrr fleet|llrr view)\b')
BOUNDED = re.compile(r'max_duration:=|--duration|--help')


def all_lines():
    return [line for path in check_docs.doc_files(ROOT)
            for block in check_docs.shell_blocks(path, ROOT) for line in block]


def test_blocks_join_continuations_and_keep_their_line_numbers(tmp_path):
    doc = tmp_path / 'doc.md'
    doc.write_text('text\n```bash\nllrr a \\\n    --b c   # note\n# comment\n\nllrr d &\n```\n'
                   '```yaml\nllrr: e\n```\n```bash\nros2 topic echo /x\n```\n')
    blocks = list(check_docs.shell_blocks(doc, tmp_path))
    assert [[(x.number, x.text) for x in b] for b in blocks] == [
        [(3, 'llrr a --b c   # note'), (7, 'llrr d &')], [(13, 'ros2 topic echo /x')]]
    assert blocks[1][0].skip and 'system ROS 2' in blocks[1][0].skip
    assert blocks[0][0].skip is None


def test_the_docs_have_lines_to_run_and_every_skip_says_why():
    lines = all_lines()
    run = [x for x in lines if not x.skip]
    assert len(run) > 50
    assert any(x.text.startswith('llrr trial config/trials/example.yaml') for x in run)
    allowed = ('worked study', 'other machines')  # the only llrr lines not run
    for line in lines:
        assert not line.text.startswith('llrr') or line.skip is None or any(
            reason in line.skip for reason in allowed), line


@pytest.mark.parametrize('line', [x for x in all_lines() if not x.skip
                                  and SERVERS.match(x.text)], ids=str)
def test_a_node_started_in_the_foreground_ends_by_itself(line):
    background = check_docs._BACKGROUND.search(line.text) is not None
    assert background or BOUNDED.search(line.text), (
        f'{line}: a node that runs until Ctrl-C; end the line with & (and stop it with '
        'kill -INT %N) or give it a bound (--duration, max_duration)')


def test_inputs_the_docs_name_are_shipped():
    for line in all_lines():
        if line.skip:
            continue
        shipped = r'(?:^|\s|=|\[|,)((?:config|docs)/[\w./-]+\.(?:yaml|csv))'
        for name in re.findall(shipped, line.text):
            assert (ROOT / name).is_file(), (line, name)


def test_ci_runs_the_docs_after_the_tests():
    steps = [line.split('#')[0].strip() for line in
             (ROOT / '.ci' / 'run').read_text(encoding='utf-8').splitlines()
             if line.startswith('./dev ')]
    assert steps == ['./dev demo', './dev test', './dev docs']


def test_the_jobs_it_starts_take_sigint_even_if_it_was_started_ignoring_it(capsys):
    """A background job of a script (CI) ignores SIGINT, and so would every ``llrr view &``
    it starts: their ``kill -INT %1`` then waited 30 s and failed."""
    import signal

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        assert check_docs.main(['--list']) == 0
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, previous)
