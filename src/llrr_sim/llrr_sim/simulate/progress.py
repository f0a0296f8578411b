"""Progress of a long run on a text stream (stderr), as one line rewritten in place."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TextIO


class ProgressLine:
    """Report simulated time against the total, at most every ``interval`` wall seconds.

    Nothing is shown during the first ``delay`` wall seconds, so short runs stay quiet.
    """

    def __init__(self, stream: TextIO, duration: float, *, delay: float = 0.0,
                 interval: float = 0.25, clock: Callable[[], float] = time.monotonic) -> None:
        """Report to ``stream`` on a run of ``duration`` simulated seconds."""
        self._stream = stream
        self._duration = duration
        self._interval = interval
        self._clock = clock
        self._started = clock()
        self._next_show = self._started + delay
        self._shown = False

    def __call__(self, simulated_time: float) -> None:
        """Show ``simulated_time`` unless it is too early to rewrite the line."""
        now = self._clock()
        if now < self._next_show:
            return
        self._next_show = now + self._interval
        self._show(simulated_time, now)

    def finish(self) -> None:
        """Show the completed run and end the line, if anything was shown."""
        if self._shown:
            self._show(self._duration, self._clock())
            self._stream.write('\n')
            self._stream.flush()

    def _show(self, simulated_time: float, now: float) -> None:
        share = min(simulated_time / self._duration, 1.0) if self._duration > 0 else 1.0
        self._stream.write(f'\rllrr-simulate: {100.0 * share:5.1f}%  '
                           f'{simulated_time:.3f} of {self._duration:g} s simulated  '
                           f'({now - self._started:.1f} s wall)')
        self._stream.flush()
        self._shown = True
