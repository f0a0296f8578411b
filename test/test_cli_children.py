"""The child processes of ``llrr fleet``, ``llrr demo`` and ``llrr excite --play``.

Plain Python children stand in for the nodes: they say when their SIGINT handler is in
place, and exit with a status of their own on SIGINT, so the statuses show which signal
ended each (a killed child has status -9).
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

import pytest

from llrr_sim.cli import children as children_module
from llrr_sim.cli.children import Children, RecorderLog, script, stop

#: Exits with status 3 on SIGINT (6 if it ignores SIGINT and times out), after saying 'up'.
CHILD = '''
import signal, sys, time
if sys.argv[1] == 'ignore':
    signal.signal(signal.SIGINT, signal.SIG_IGN)
else:
    signal.signal(signal.SIGINT, lambda *_: sys.exit(3))
print('up', flush=True)
time.sleep(float(sys.argv[2]))
sys.exit(6)
'''


def _start(children: Children, log: Path, how: str = 'exit', seconds: float = 30.0):
    with log.open('ab') as out:
        proc = children.start([sys.executable, '-c', CHILD, how, str(seconds)], out)
    return proc


def _wait_up(log: Path, count: int) -> None:
    # A bound only against a hang: a Python start-up took seconds at load 10-14.
    deadline = time.monotonic() + 120.0
    while log.read_text().count('up') < count:
        assert time.monotonic() < deadline, log.read_text()
        time.sleep(0.02)


def test_leaving_the_block_stops_every_child_with_sigint(tmp_path):
    log = tmp_path / 'children.log'
    log.touch()
    with Children() as children:
        first, second = _start(children, log), _start(children, log)
        _wait_up(log, 2)
        assert children.exited() is None
    assert (first.returncode, second.returncode) == (3, 3)
    assert children.stop() == [3, 3]  # stopping again only reports


def test_a_child_that_ignores_sigint_is_killed_after_the_timeout(tmp_path, monkeypatch):
    monkeypatch.setattr(children_module, 'STOP_TIMEOUT', 0.5)
    log = tmp_path / 'children.log'
    log.touch()
    children = Children()
    stubborn, quick = _start(children, log, 'ignore'), _start(children, log, 'exit', 0.0)
    _wait_up(log, 2)
    deadline = time.monotonic() + 120.0
    while children.exited() is not quick:  # status 6: it ended on its own
        assert time.monotonic() < deadline
        time.sleep(0.02)
    # Killed after the timeout (how soon is timing: not asserted), the other one not touched.
    assert children.stop() == [-signal.SIGKILL, 6]
    assert stop(stubborn) == -signal.SIGKILL


def test_a_missing_script_is_the_callers_error():
    class Missing(RuntimeError):
        pass

    with pytest.raises(Missing, match='no-such-llrr-script is not installed beside'):
        script('no-such-llrr-script', Missing)
    assert Path(script(Path(sys.executable).name, Missing)) == Path(sys.executable)


def test_recorder_log_tells_each_topic_once_its_first_message_line_is_complete(tmp_path):
    """The lines the recorder logs (``first message on <topic>``), as they reach the file:
    in pieces, between the plant's lines, and with a topic whose name starts like ours."""
    path = tmp_path / 'demo.log'
    path.write_text('')
    with path.open('a') as log, path.open() as reading:
        recorded = RecorderLog(reading, ['/joint_states', '/telemetry'])

        def append(text: str) -> list[str]:
            log.write(text)
            log.flush()
            return recorded.missing()

        assert append('[INFO] [1.0] [llrr_plant]: ready: /llrr_plant\n') == \
            ['/joint_states', '/telemetry']
        assert append('[INFO] [1.1] [llrr_recorder]: first message on /joint_states_filtered\n'
                      '[INFO] [1.2] [llrr_recorder]: first message on /teleme') == \
            ['/joint_states', '/telemetry']
        assert append('try\n[INFO] [1.3] [llrr_recorder]: first message on /joint_st') == \
            ['/joint_states']
        assert append('ates\n') == []
        assert append('anything\n') == []
