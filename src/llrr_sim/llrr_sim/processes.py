"""What the twin's processes tell each other besides ROS: a stop by signal, the recorder's log.

ROS-free, so ``llrr`` (which starts nodes as child processes) and the nodes share it without
``llrr`` importing node internals.
"""

from __future__ import annotations

import signal
from types import FrameType
from typing import Final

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


def first_message_line(topic: str) -> str:
    """Return the line the recorder logs when ``topic`` enters the bag with its first message.

    ``llrr excite --play`` waits for it: the bag then holds a message of ``topic``.
    """
    return f'first message on {topic}'
