"""Pacing of a fixed-step simulation against the wall clock (no ROS, no model).

The simulation owes ``floor(elapsed_wall * real_time_factor / step)`` steps since the last
anchor; a late tick is caught up with more steps of the same size, so simulated time never
drifts from the wall clock. The anchor moves only on reset, resume and rate changes.
"""

from __future__ import annotations


class Pacer:
    """Counts the integration steps owed at a given wall-clock time."""

    def __init__(self, integration_step: float, real_time_factor: float, now_ns: int,
                 steps: int) -> None:
        """Anchor at wall time ``now_ns`` (nanoseconds) with ``steps`` taken so far."""
        self._step_ns = integration_step * 1e9
        self._factor = real_time_factor
        self._anchor_ns = now_ns
        self._anchor_steps = steps

    def rebase(self, now_ns: int, steps: int, real_time_factor: float | None = None) -> None:
        """Re-anchor (after pause, reset or a new real-time factor): nothing owed now."""
        if real_time_factor is not None:
            self._factor = real_time_factor
        self._anchor_ns = now_ns
        self._anchor_steps = steps

    def owed(self, now_ns: int, steps: int) -> int:
        """Return the steps to take now so that ``steps`` catches up with the wall clock.

        With a real-time factor of 0 nothing is owed: the caller runs as fast as it can.
        """
        target = self._anchor_steps + int((now_ns - self._anchor_ns) * self._factor
                                          // self._step_ns)
        return max(0, target - steps)

    def lag(self, now_ns: int, steps: int) -> float:
        """Return how far simulated time lags behind the paced target, in seconds."""
        if self._factor == 0.0:
            return 0.0
        ideal = (now_ns - self._anchor_ns) * self._factor / self._step_ns + self._anchor_steps
        return (ideal - steps) * self._step_ns * 1e-9
