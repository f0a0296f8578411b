"""What the twin's processes tell each other besides ROS: a stop by signal, the recorder's log.

ROS-free, so ``llrr`` (which starts nodes as child processes) and the nodes share it without
``llrr`` importing node internals.
"""

from __future__ import annotations

import os
import signal
import sys
from types import FrameType
from typing import Final, NoReturn

#: The signals that stop a node process.
STOP_SIGNALS: Final = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """Set by SIGINT/SIGTERM; a node's spin loop ends at its next turn, so shutdown is orderly.

    Nodes call ``rclpy.init(..., signal_handler_options=SignalHandlerOptions.NO)`` and use
    this instead: rclpy's own handler shuts the context down while the executor may be
    building a wait set, which raised RCLError instead of ExternalShutdownException, and a
    recorder must still drain and finish its bag after the signal.

    Once set, the process ignores both signals: a stop is under way. A terminal's Ctrl-C
    reaches a node and the ``llrr`` command that started it (``llrr fleet``), which then
    sends its own SIGINT; Python puts a signal its code handles back to the default when it
    finalizes, so that second SIGINT, arriving while the stopped node exited, killed it
    (status -2: ``did not stop cleanly``). An ignored one stays ignored to the end.
    """

    def __init__(self) -> None:
        self.requested = False
        for number in STOP_SIGNALS:
            signal.signal(number, self._set)

    def _set(self, _number: int, _frame: FrameType | None) -> None:
        self.requested = True
        for number in STOP_SIGNALS:
            signal.signal(number, signal.SIG_IGN)

    def __call__(self) -> bool:
        """Return whether a stop was requested."""
        return self.requested


def exit_at_once(status: int) -> NoReturn:
    """End the process with ``status`` now, stdio flushed, without interpreter finalization.

    For a command that has handled a Ctrl-C and cleaned up (its SIGINT ignored from then on):
    a terminal's key repeat, or a test that sends SIGINT every 0.2 s until the command ends,
    still killed 2 of 45 ``llrr trial`` runs under load during finalization (status -2 where
    130 was returned), although SIGINT was still ignored when ``atexit`` ran; both times the
    first interrupt had landed inside scipy's ``exec`` of a string during an import. Nothing
    is left to finalize by then, and no signal can reach a process that has exited.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


def first_message_line(topic: str) -> str:
    """Return the line the recorder logs when ``topic`` enters the bag with its first message.

    ``llrr excite --play`` waits for it: the bag then holds a message of ``topic``.
    """
    return f'first message on {topic}'
