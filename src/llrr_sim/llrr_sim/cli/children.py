"""The node processes an ``llrr`` command starts, and how it stops them.

``llrr fleet``, ``llrr demo`` and ``llrr excite --play`` run nodes as child processes (each
its own DDS participant). They inherit our environment (the network defaults included),
stop with SIGINT as a node stops at Ctrl-C, so that a recorder closes its bag, and are
killed if they do not within :data:`STOP_TIMEOUT`.

A recorder child's log says when its bag holds a topic's first message
(:class:`RecorderLog`): ``llrr demo`` and ``llrr excite --play`` send their first command
only then. That the recorder subscribes a topic (in the ROS graph) is not enough: discovery
is asymmetric, and under load the recorder's subscription matched the plant's publisher
after the first command had gone out.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Final, TextIO

from llrr_sim.processes import first_message_line

#: Seconds a node gets to stop after SIGINT before it is killed.
STOP_TIMEOUT: Final = 15.0
#: Environment of a child whose log :class:`RecorderLog` reads: line by line and uncoloured
#: (with ``RCUTILS_LOGGING_USE_STDOUT=1`` it would otherwise be block-buffered).
LINE_BUFFERED_LOG: Final = {'RCUTILS_LOGGING_BUFFERED_STREAM': '1',
                            'RCUTILS_COLORIZED_OUTPUT': '0'}

Process = subprocess.Popen[bytes]


class ChildError(RuntimeError):
    """A node process we started failed (exited early or uncleanly); the message says which."""


def script(name: str, error: type[Exception]) -> str:
    """Return the path of the console script ``name`` installed beside this interpreter.

    :raises error: if it is not there.
    """
    path = Path(sys.executable).with_name(name)
    if not path.exists():
        raise error(f'{name} is not installed beside {sys.executable}')
    return str(path)


def stop(proc: Process) -> int:
    """Stop ``proc`` with SIGINT (SIGKILL after :data:`STOP_TIMEOUT`); return its status.

    SIGINT goes only to a running process (the terminal's Ctrl-C may have ended it already).
    """
    return _wait(proc) if _interrupt(proc) else int(proc.returncode)


def _interrupt(proc: Process) -> bool:
    if proc.poll() is not None:
        return False
    proc.send_signal(signal.SIGINT)
    return True


def _wait(proc: Process) -> int:
    try:
        return proc.wait(timeout=STOP_TIMEOUT)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


class Children:
    """Node processes started together and stopped together, as a context manager.

    Leaving the ``with`` block (normally, on an error or on Ctrl-C) sends SIGINT to every
    child still running, then waits for each (killing it after :data:`STOP_TIMEOUT`).
    """

    def __init__(self) -> None:
        self.processes: list[Process] = []

    def start(self, argv: Sequence[str], log: IO[bytes] | None = None, *,
              own_session: bool = False, env: Mapping[str, str] | None = None) -> Process:
        """Start ``argv``, its output into ``log`` (else ours); return the process.

        :param own_session: run it in a session (and process group) of its own, so that a
            Ctrl-C at the terminal reaches only us and we choose when it stops.
        :param env: environment variables set for it on top of ours.
        """
        proc = subprocess.Popen(list(argv), stdout=log,
                                stderr=None if log is None else subprocess.STDOUT,
                                start_new_session=own_session,
                                env=None if env is None else {**os.environ, **env})
        self.processes.append(proc)
        return proc

    def exited(self) -> Process | None:
        """Return the first child that has exited, or None while all run."""
        return next((proc for proc in self.processes if proc.poll() is not None), None)

    def stop(self) -> list[int]:
        """Stop every child (SIGINT to all, then wait for each); return their statuses."""
        interrupted = [_interrupt(proc) for proc in self.processes]
        return [_wait(proc) if sent else int(proc.returncode)
                for proc, sent in zip(self.processes, interrupted, strict=True)]

    def __enter__(self) -> Children:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.stop()


class RecorderLog:
    """Which topics a recorder's bag holds a first message of, read from its log as it grows.

    The recorder logs ``first message on <topic>`` once that message is in its bag
    (:func:`~llrr_sim.processes.first_message_line`). The log may hold other
    processes' lines too (``llrr demo`` gives plant and recorder one log).
    """

    def __init__(self, log: TextIO, topics: Sequence[str]) -> None:
        """Watch ``log`` (open for reading, at its start) for the first message of ``topics``."""
        self._log = log
        self._waiting = {first_message_line(t): t for t in topics}
        self._partial = ''

    def missing(self) -> list[str]:
        """Read what was appended since the last call; return the topics not recorded yet."""
        if self._waiting:
            *lines, self._partial = (self._partial + self._log.read()).split('\n')
            for line in lines:
                for ending in [e for e in self._waiting if line.rstrip().endswith(e)]:
                    del self._waiting[ending]
        return list(self._waiting.values())
