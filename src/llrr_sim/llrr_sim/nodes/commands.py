"""Voltage commands with zero-order hold, watchdog and non-finite rejection (no ROS)."""

from __future__ import annotations

import math
from enum import Enum

import numpy as np
from numpy.typing import NDArray

from llrr_msgs_py.names import JOINT_NAMES


class Verdict(Enum):
    """What :meth:`CommandHold.receive` did with a value."""

    ACCEPTED = 'accepted'
    REJECTED = 'rejected'          # NaN or Inf: ignored, the held value stays
    OVER_SUPPLY = 'over_supply'    # accepted; the model clamps it to +-supply_voltage


class CommandHold:
    """The last finite voltage per joint, zeroed when it is older than the timeout."""

    def __init__(self, timeout: float, supply_voltage: float) -> None:
        """``timeout`` in seconds of wall time (0 = never time out)."""
        self._timeout = timeout
        self.supply_voltage = supply_voltage
        self._volts = np.zeros(len(JOINT_NAMES))
        self._received = np.full(len(JOINT_NAMES), -math.inf)
        # held() is called at every tick; its result only changes when a command arrives,
        # the timeout changes or the next held command expires.
        self._held = np.zeros(len(JOINT_NAMES))
        self._held_until = -math.inf

    @property
    def timeout(self) -> float:
        """Seconds of wall time a command is held (0 = never time out)."""
        return self._timeout

    @timeout.setter
    def timeout(self, value: float) -> None:
        self._timeout = value
        self._held_until = -math.inf

    def receive(self, joint: int, volts: float, now: float) -> Verdict:
        """Hold ``volts`` for joint index ``joint`` received at wall time ``now`` (seconds)."""
        if not math.isfinite(volts):
            return Verdict.REJECTED
        self._volts[joint] = volts
        self._received[joint] = now
        self._held_until = -math.inf
        return Verdict.OVER_SUPPLY if abs(volts) > self.supply_voltage else Verdict.ACCEPTED

    def timed_out(self, now: float) -> NDArray[np.bool_]:
        """Return, per joint, whether no command arrived within the timeout (or ever)."""
        never = self._received == -math.inf
        if self._timeout == 0.0:
            return never
        return never | (now - self._received > self._timeout)

    def held(self, now: float) -> NDArray[np.float64]:
        """Return the voltages to apply from ``now`` on: held values, 0 where timed out.

        The array returned is reused until the held values change: do not modify it.
        """
        if now < self._held_until:
            return self._held
        timed_out = self.timed_out(now)
        self._held = np.where(timed_out, 0.0, self._volts)
        if self._timeout == 0.0 or timed_out.all():
            self._held_until = math.inf
        else:
            # Held until the oldest live command is older than the timeout, as timed_out says.
            self._held_until = float(self._received[~timed_out].min()) + self._timeout
        return self._held
