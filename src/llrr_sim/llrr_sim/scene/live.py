"""What ``llrr view`` sends and when: the newest state at the display rate, no ROS.

:class:`LiveView` holds the newest values a source gave it (joint angles, currents,
voltages, reference, external torque, safety state, the leg's parameters) and, on
:meth:`LiveView.tick` with a clock reading in integer nanoseconds, sends them to a
:class:`Sink` at most once per display period: the frames and the plot values every
period with a new state, the scene's entities only when they change (and again every
:data:`ENTITY_REFRESH`, so a viewer that connects late gets them). A source at 1 kHz is
thereby decimated to the display rate: the states in between are never drawn.

:class:`Player` plays a recorded :class:`~llrr_sim.scene.run.Run` through a
:class:`LiveView` at a speed factor, pausable and seekable (the viewer's time slider).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Final, Protocol

from llrr_sim.scene.leg import (
    Entity,
    Frame,
    Leg,
    Posture,
    SafetyState,
    Values,
    entities_key,
    scene_entities,
    scene_frames,
)
from llrr_sim.scene.run import Run

NS_PER_S: Final = 1_000_000_000
#: What a sink shows, each of which a viewer may or may not be subscribed to
#: (:meth:`Sink.subscribed`): the frames, the entities, and each plot.
OUTPUTS: Final = ('frames', 'entities', 'angles', 'voltages', 'currents', 'tracking_error')
#: Each input of a :class:`LiveView` besides the joint state, and the outputs showing it: no
#: viewer subscribed to one of them, the source need not give it (:meth:`LiveView.demand`).
SHOWN_IN: Final = {'currents': frozenset({'currents'}), 'voltages': frozenset({'voltages'}),
                   'torque': frozenset({'entities'}),
                   'reference': frozenset({'frames', 'entities', 'tracking_error'})}
DEFAULT_DISPLAY_RATE: Final = 60.0
#: Entities go out again after this long without a change (ns): late viewers get them.
ENTITY_REFRESH: Final = NS_PER_S


@dataclass(frozen=True)
class PlotValues:
    """The plot channels' values of one update (degrees, V, A; ``None``: not known)."""

    angles: Values
    voltages: Values | None
    currents: Values | None
    tracking_error: Values | None


class Sink(Protocol):
    """Where a :class:`LiveView` sends its updates (the Foxglove server, or a test)."""

    def frames(self, frames: tuple[Frame, ...], stamp_ns: int) -> None:
        """Send the frame transforms of one moment."""

    def entities(self, entities: tuple[Entity, ...], stamp_ns: int) -> None:
        """Send the scene's entities (replacing the previous ones)."""

    def plots(self, values: PlotValues, stamp_ns: int) -> None:
        """Send the plot channels' values."""

    def subscribed(self) -> frozenset[str]:
        """Return the :data:`OUTPUTS` some viewer is subscribed to now."""


class LiveView:
    """The newest values of a source, sent to ``sink`` at ``display_rate`` (Hz) at most."""

    def __init__(self, leg: Leg, sink: Sink, display_rate: float = DEFAULT_DISPLAY_RATE
                 ) -> None:
        """Start with ``leg`` and nothing to show until the first state.

        :raises ValueError: if ``display_rate`` is not a finite number > 0.
        """
        if not (math.isfinite(display_rate) and display_rate > 0):
            raise ValueError(f'display rate {display_rate}: must be a finite number > 0 Hz')
        self.period_ns = NS_PER_S / display_rate  # fractional: the grid keeps the rate
        self._leg = leg
        self._sink = sink
        self._stamp_ns: int | None = None   # stamp of the newest state
        self._sent_stamp_ns: int | None = None
        self._position: Values = (0.0, 0.0, 0.0)
        self._reference: Values | None = None
        self._torque: Values | None = None
        self._voltages: Values | None = None
        self._currents: Values | None = None
        self._safety: SafetyState | None = None  # until a controller tells it
        self._next_ns: float | None = None  # clock reading when the next update may go out
        self._entities_sent: tuple[Any, ...] | None = None
        self._entities_ns = 0
        self._shown: frozenset[str] | None = None  # the sink's outputs at the last demand
        self._wanted: frozenset[str] = frozenset()

    @property
    def leg(self) -> Leg:
        """The leg drawn (its parameters)."""
        return self._leg

    def set_leg(self, leg: Leg) -> None:
        """Draw ``leg`` from the next update on (a parameter changed)."""
        self._leg = leg
        self._entities_sent = None
        self._sent_stamp_ns = None  # its frames changed even if the angles did not

    def state(self, stamp_ns: int, position: Values) -> None:
        """Take the newest joint angles (rad) and their stamp."""
        self._stamp_ns, self._position = stamp_ns, position

    def currents(self, values: Values | None) -> None:
        """Take the newest motor currents (A)."""
        self._currents = values

    def voltages(self, values: Values | None) -> None:
        """Take the newest motor voltages (V)."""
        self._voltages = values

    def reference(self, values: Values | None) -> None:
        """Take the controller's newest reference posture (rad); ``None`` hides the ghost."""
        self._reference = values

    def torque(self, values: Values | None) -> None:
        """Take the newest external joint torques (N m)."""
        self._torque = values

    def safety(self, state: SafetyState | None) -> None:
        """Take the safety monitor's state (``None``: no monitor, no text)."""
        self._safety = state

    def demand(self) -> frozenset[str]:
        """Return the inputs of :data:`SHOWN_IN` some viewer is shown now; forget the others.

        A live source gives only these (it subscribes their topics while they are wanted:
        three 1 kHz topics cost the view's process a few percent of a core even when their
        values are never sent). Those no longer shown are forgotten, so a viewer that
        subscribes again gets none of their stale values, only the next ones.
        """
        shown = self._sink.subscribed()
        if shown == self._shown:  # as at the last update (most often the same object)
            return self._wanted
        wanted = frozenset(name for name, outputs in SHOWN_IN.items() if outputs & shown)
        forget = {'currents': self.currents, 'voltages': self.voltages, 'torque': self.torque,
                  'reference': self.reference}
        for name in SHOWN_IN.keys() - wanted:
            forget[name](None)
        self._shown, self._wanted = shown, wanted
        return wanted

    def posture(self) -> Posture:
        """Return what would be drawn now."""
        return Posture(self._position, self._reference, self._torque, self._safety)

    def tick(self, now_ns: int) -> float:
        """Send what is due at clock reading ``now_ns``; return ns until the next is due."""
        if self._next_ns is not None and now_ns < self._next_ns:
            return self._next_ns - now_ns
        fresh = self._stamp_ns is not None and self._stamp_ns != self._sent_stamp_ns
        posture = self.posture()
        key = entities_key(posture)
        stale = now_ns - self._entities_ns >= ENTITY_REFRESH
        if self._stamp_ns is None or not (fresh or key != self._entities_sent or stale):
            return self.period_ns
        stamp = self._stamp_ns
        if key != self._entities_sent or stale:
            self._sink.entities(scene_entities(self._leg, posture), stamp)
            self._entities_sent, self._entities_ns = key, now_ns
        if fresh:
            self._sink.frames(scene_frames(self._leg, posture), stamp)
            self._sink.plots(self._plot_values(), stamp)
            self._sent_stamp_ns = stamp
        # On the display rate's grid while ticks keep up (a 1 kHz source's ticks are 1 ms
        # apart: now + period would lose a period's fraction each time); after a gap, anew.
        due = self._next_ns
        on_grid = due is not None and now_ns - due < self.period_ns
        self._next_ns = (due if on_grid and due is not None else now_ns) + self.period_ns
        return self._next_ns - now_ns

    def _plot_values(self) -> PlotValues:
        # On Python floats: a live source gives them, and on a cold cache each numpy call
        # cost tens of microseconds.
        position = self._position
        error = None if self._reference is None else tuple(
            math.degrees(r - p) for r, p in zip(self._reference, position, strict=True))
        return PlotValues(tuple(math.degrees(p) for p in position), self._voltages,
                          self._currents, error)


class Player:
    """Plays ``run`` from its start, ``speed`` times real time, into a :class:`LiveView`.

    Time on the run is ``run.start`` plus the clock's advance times the speed while
    playing; :meth:`seek`, :meth:`pause`, :meth:`play` and :attr:`speed` are the viewer's
    playback controls. At the end it stops there (:attr:`ended`), or starts over with
    ``loop``.
    """

    def __init__(self, run: Run, speed: float = 1.0, loop: bool = False) -> None:
        """Stand at the run's start, playing."""
        self.run, self.speed, self.loop = run, speed, loop
        self.playing = True
        self._time = run.start
        self._last_ns: int | None = None

    @property
    def time(self) -> float:
        """The run time being shown, s."""
        return self._time

    @property
    def ended(self) -> bool:
        """Whether it stands at the run's end."""
        return self._time >= self.run.start + self.run.duration

    def seek(self, t: float) -> None:
        """Show run time ``t`` next (clamped to the run)."""
        self._time = min(max(t, self.run.start), self.run.start + self.run.duration)

    def pause(self) -> None:
        """Hold the time shown."""
        self.playing = False

    def play(self) -> None:
        """Go on from the time shown (from the start, if it stood at the end)."""
        if self.ended:
            self._time = self.run.start
        self.playing = True

    def tick(self, now_ns: int, view: LiveView) -> float:
        """Advance to clock reading ``now_ns``, feed ``view`` and let it send; return its wait."""
        if self._last_ns is not None and self.playing:
            self._time += (now_ns - self._last_ns) / NS_PER_S * self.speed
            end = self.run.start + self.run.duration
            if self._time > end:
                self._time = self.run.start + (self._time - end) % max(
                    self.run.duration, 1e-9) if self.loop else end
        self._last_ns = now_ns
        run, k = self.run, self.run.index(self._time)
        posture = run.posture(self._time)
        view.state(round(float(run.time[k]) * NS_PER_S), posture.position)
        view.reference(posture.reference)
        view.torque(posture.torque)
        view.safety(posture.safety)
        view.voltages(None if run.voltage is None else run.voltage[k])
        view.currents(None if run.current is None else run.current[k])
        return view.tick(now_ns)


_FAULT_TEXT: Final = re.compile(r'^[\w ]+: (\S+) on (\w+):')


def safety_from_text(text: str) -> SafetyState:
    """Return the safety state a controller's ``~/safety`` text tells.

    ``'holding: tracking_error on knee: 0.1047 at t = 2.310 s'`` is a fault on the knee;
    a bare mode (``'following'``, ``'holding: exercise completed'``) is none.
    """
    match = _FAULT_TEXT.match(text)
    return SafetyState(match[1], match[2]) if match else SafetyState()
