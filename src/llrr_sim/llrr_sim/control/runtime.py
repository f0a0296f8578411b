"""When the controller runs a period, and on which clock (no ROS; an injected steady clock).

The controller runs on the joint states' clock: one control period per fresh joint state
whose stamp is at least a period after the last one controlled (a state is fresh when its
stamp is newer than the last: a paused plant repeats its last sample). Between states its
clock is the newest stamp plus the steady time since it came. When no state is fresh for
``sensor_timeout`` of steady time, a period runs anyway, once per control period, so the
stale-state fault latches and the leg is held; the first time a period is due that way, the
caller's loop first looks once more for waiting states (:meth:`PeriodClock.watch`).

``llrr-controller`` adapts this to ROS: its ``joint_states`` callback calls
:meth:`~PeriodClock.measured`, its spin loop :meth:`~PeriodClock.watch`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

#: A stamp within this share of a period of the next due one still runs it (rounding).
PERIOD_TOLERANCE = 1e-6


class PeriodClock:
    """The controller's clock and the periods due on it; ``clock`` gives steady seconds."""

    def __init__(self, clock: Callable[[], float]) -> None:
        """Start with nothing measured (:attr:`sample_time` is -inf)."""
        self._clock = clock
        self.sample_time = -math.inf   # stamp of the newest fresh state: the controller's clock
        self._arrival = -math.inf      # steady time it came
        self._controlled = -math.inf   # stamp of the last state a period was run for
        self._watched = -math.inf      # steady time of the last period run on stale states
        self._looked = False           # the caller has looked for waiting states since due

    def measured(self, stamp: float, period: float) -> bool | None:
        """Take a state stamped ``stamp``; return whether a period runs for it.

        :return: None if the state is not fresh (ignore it), else whether the control period
            (``period`` seconds) is due at ``stamp``.
        """
        if not stamp > self.sample_time:
            return None
        self.sample_time, self._arrival = stamp, self._clock()
        if stamp >= self._controlled + period * (1.0 - PERIOD_TOLERANCE):
            self._controlled = stamp
            return True
        return False

    def now(self) -> float:
        """Return the controller's clock: the newest stamp plus the steady time since."""
        return self.sample_time + (self._clock() - self._arrival)

    def watch(self, measuring: bool, sensor_timeout: float, period: float
              ) -> tuple[bool, float]:
        """Return whether a period runs now on stale states, and the seconds until next due.

        Due when no state was fresh for ``sensor_timeout`` and the last such period is a
        ``period`` ago. The first call that finds it due answers (False, 0): look once more
        for waiting states without waiting (a process that was not scheduled for that long
        may find fresh states queued, and they are not stale); the next answers (True,
        ``period``). Until the controller has a measurement (``measuring``), nothing can go
        stale: (False, inf).
        """
        if not measuring:
            return False, math.inf
        now = self._clock()
        due = max(self._arrival + sensor_timeout, self._watched + period)
        if now < due:
            return False, due - now
        if not self._looked:
            self._looked = True
            return False, 0.0
        self._looked = False
        self._watched = now
        return True, period
