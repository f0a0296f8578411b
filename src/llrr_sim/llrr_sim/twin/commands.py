"""Voltage commands: zero-order hold, per-joint watchdog, non-finite rejection (no ROS).

What a valid voltage is (finite) and what the motors get (clamped to the supply) is the
model's rule, :func:`~llrr_sim.model.simulator.clamp_to_supply`. The hold applies it once per
command, on receipt (and again for a new supply voltage), keeps the last valid command when
a new one is refused, and gives the runtime both: the voltages commanded (:meth:`held`) and
what the motors get (:attr:`applied`), which the simulator takes as they are.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import Enum
from typing import Final

import numpy as np
from numpy.typing import NDArray

from llrr_sim.model.params import JOINT_NAMES
from llrr_sim.model.simulator import clamp_to_supply

_NEVER: Final = -(2**62)
_FOREVER: Final = 2**62


class Verdict(Enum):
    """What :meth:`CommandHold.receive` did with a value."""

    ACCEPTED = 'accepted'
    REJECTED = 'rejected'          # not finite: ignored, the held value stays
    OVER_SUPPLY = 'over_supply'    # held; the motors get it clamped to +-supply_voltage


class CommandHold:
    """The last valid voltage per joint, zeroed when older than the timeout (times in ns)."""

    def __init__(self, timeout_ns: int, supply_voltage: float) -> None:
        """``timeout_ns``: how long a command is held (0 = never time out)."""
        self._timeout_ns = timeout_ns
        self._supply = supply_voltage
        self._volts = np.zeros(len(JOINT_NAMES))
        self._motor, self._clamped = clamp_to_supply(self._volts, supply_voltage)
        self._received = np.full(len(JOINT_NAMES), _NEVER, dtype=np.int64)
        # held() is called at every tick; its result only changes when a command arrives,
        # the timeout changes or the oldest held command expires.
        self._held = np.zeros(len(JOINT_NAMES))
        self.applied: tuple[NDArray[np.float64], NDArray[np.bool_]] = (self._motor,
                                                                       self._clamped)
        """What the motors get from :meth:`held`'s commands, and whether each was clamped."""
        self._held_until = _NEVER

    @property
    def timeout_ns(self) -> int:
        """How long a command is held, ns (0 = never time out)."""
        return self._timeout_ns

    @timeout_ns.setter
    def timeout_ns(self, value: int) -> None:
        self._timeout_ns = value
        self._held_until = _NEVER

    @property
    def supply_voltage(self) -> float:
        """The supply the held commands are clamped to, V."""
        return self._supply

    @supply_voltage.setter
    def supply_voltage(self, value: float) -> None:
        self._supply = value
        self._motor, self._clamped = clamp_to_supply(self._volts, value)
        self._held_until = _NEVER

    def receive(self, joint: int, volts: float, now_ns: int) -> Verdict:
        """Hold ``volts`` for joint index ``joint``, received at ``now_ns``."""
        candidate = self._volts.copy()
        candidate[joint] = volts
        return self._take(candidate, joint, now_ns)

    def receive_all(self, volts: Sequence[float], now_ns: int) -> Verdict:
        """Hold one voltage per joint (:data:`JOINT_NAMES` order), all received at ``now_ns``.

        All or nothing: unless ``volts`` is one finite number per joint, nothing changes.
        """
        try:
            candidate = np.array(volts, dtype=float)  # a copy: the caller keeps its buffer
        except (TypeError, ValueError):
            return Verdict.REJECTED
        return self._take(candidate, slice(None), now_ns)

    def _take(self, candidate: NDArray[np.float64], joints: int | slice, now_ns: int
              ) -> Verdict:
        """Hold ``candidate`` as the voltages, fed at ``joints``, if the model's rule allows."""
        try:
            motor, clamped = clamp_to_supply(candidate, self._supply)
        except ValueError:
            return Verdict.REJECTED
        self._volts, self._motor, self._clamped = candidate, motor, clamped
        self._received[joints] = now_ns
        self._held_until = _NEVER
        return Verdict.OVER_SUPPLY if clamped[joints].any() else Verdict.ACCEPTED

    def timed_out(self, now_ns: int) -> NDArray[np.bool_]:
        """Return, per joint, whether no command arrived within the timeout (or ever)."""
        never: NDArray[np.bool_] = self._received == _NEVER
        if self._timeout_ns == 0:
            return never
        late: NDArray[np.bool_] = now_ns - self._received > self._timeout_ns
        return never | late

    def cut(self, now_ns: int) -> NDArray[np.bool_]:
        """Return, per joint, whether the watchdog zeroed a nonzero voltage (a fault).

        A joint whose last command was 0 V (``llrr pub`` ends with one), or that was never
        commanded, holds 0 V either way: not a fault.
        """
        cut: NDArray[np.bool_] = self.timed_out(now_ns) & (self._volts != 0.0)
        return cut

    def held(self, now_ns: int) -> NDArray[np.float64]:
        """Return the voltages to apply from ``now_ns`` on: held values, 0 where timed out.

        The array returned is reused until the held values change: do not modify it.
        """
        if now_ns < self._held_until:
            return self._held
        timed_out = self.timed_out(now_ns)
        self._held = np.where(timed_out, 0.0, self._volts)
        self.applied = (np.where(timed_out, 0.0, self._motor), self._clamped & ~timed_out)
        if self._timeout_ns == 0 or timed_out.all():
            self._held_until = _FOREVER
        else:
            # Held until the oldest live command is older than the timeout, as timed_out says.
            self._held_until = int(self._received[~timed_out].min()) + self._timeout_ns + 1
        return self._held
