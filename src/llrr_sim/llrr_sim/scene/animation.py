"""``llrr animate``'s picture: the leg's side view beside its joint-angle traces, as GIF or MP4.

Frame ``k`` shows the run at time ``start + k * speed / fps`` for ``k = 0 .. K`` with
``K = floor(duration * fps / speed)``: a GIF plays the run ``speed`` times as fast as it
happened. The side view is :func:`llrr_sim.scene.side_view.draw_side_view` of the scene
description (the same shapes and colours as ``llrr view``); the traces have a moving cursor
and the safety events as red lines; a frame within :data:`EVENT_MARK` s of run time after
an event has a red border. A fault injected into the run shades its window on the traces,
and the frames inside it name the fault in the side view's top corner.
"""

from __future__ import annotations

import math
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
from matplotlib.animation import FFMpegWriter, PillowWriter
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch

from llrr_sim.faults.spec import Fault
from llrr_sim.model.kinematics import foot_tip, joint_frames, table_frames
from llrr_sim.model.params import JOINT_NAMES
from llrr_sim.parameters import InputError
from llrr_sim.scene.leg import FAULT, SAFETY_TEXT_POSITION, Values, build_scene
from llrr_sim.scene.run import Run
from llrr_sim.scene.side_view import LABEL_LAYER, draw_side_view
from llrr_sim.simulate.plot import JOINT_STYLES, shade_windows

#: Output suffixes and what writes them.
GIF: Final = '.gif'
MP4: Final = '.mp4'
SUFFIXES: Final = (GIF, MP4)
DEFAULT_FPS: Final = 20
DEFAULT_SPEED: Final = 1.0
#: A safety event marks the frames this long after it (run time), s.
EVENT_MARK: Final = 0.25
#: Postures sampled to fit the side view's limits, and the margin around them (m).
SPAN_SAMPLES: Final = 200
SPAN_MARGIN: Final = 0.15
#: The foot tip's path over this much of the past (run time, s) trails behind it: the way
#: the leg moves, in a still frame too.
TRAIL: Final = 0.75
TRAIL_POINTS: Final = 16
TRAIL_COLOUR: Final = (0.45, 0.3, 0.5)
#: The trail ends in an arrowhead when the foot moved more than this (m) over it.
TRAIL_MOVED: Final = 0.005
FIGURE_SIZE: Final = (9.6, 4.8)
DPI: Final = 80
#: Where the side view and the traces sit in the figure (fractions; fixed, so that a pixel
#: means the same point of the leg in every frame).
SIDE_BOX: Final = (0.01, 0.02, 0.47, 0.88)
TRACE_LEFT: Final = 0.56
TRACE_WIDTH: Final = 0.41


class AnimationError(InputError):
    """The animation cannot be written as asked (suffix, fps, speed)."""


@dataclass(frozen=True)
class Timing:
    """When each frame is: ``count`` frames at ``fps``, ``speed`` times real time."""

    start: float
    duration: float
    fps: int
    speed: float

    @property
    def count(self) -> int:
        """Number of frames: one at the start, then one per ``speed / fps`` s of the run."""
        return math.floor(self.duration * self.fps / self.speed + 1e-9) + 1

    def time(self, k: int) -> float:
        """Run time of frame ``k``, s."""
        return self.start + k * self.speed / self.fps


class LegAnimation:
    """The figure of a run and how to draw its frame ``k``."""

    def __init__(self, run: Run, fps: int = DEFAULT_FPS, speed: float = DEFAULT_SPEED) -> None:
        """Lay the figure out for ``run``.

        :raises AnimationError: if ``fps`` or ``speed`` is not a finite number > 0.
        """
        for name, value in (('fps', fps), ('speed', speed)):
            if not (math.isfinite(value) and value > 0):
                raise AnimationError(f'--{name} {value}: must be a finite number > 0')
        self.run = run
        self.timing = Timing(run.start, run.duration, fps, speed)
        self.figure = Figure(figsize=FIGURE_SIZE, dpi=DPI)
        FigureCanvasAgg(self.figure)  # the writers read its pixels
        self.side = self.figure.add_axes(SIDE_BOX)
        self._layout_side()
        height = 0.86 / len(JOINT_NAMES)
        self.traces = [self.figure.add_axes((TRACE_LEFT, 0.1 + (2 - j) * height, TRACE_WIDTH,
                                             height * 0.9)) for j in range(len(JOINT_NAMES))]
        self._draw_traces()
        self._cursors = [ax.axvline(run.start, color='black', linewidth=1.2)
                         for ax in self.traces]
        self._clock = self.figure.text(0.02, 0.95, '', fontsize=11, ha='left', va='top')
        self.figure.suptitle(run.title, x=0.7, fontsize=10)
        self._artists: list[Artist] = []

    def _layout_side(self) -> None:
        """Fit the limits to where the leg goes in the run (and the base, and the text)."""
        run = self.run
        rows = np.unique(np.linspace(0, len(run.time) - 1, SPAN_SAMPLES).astype(int))
        postures = [run.position[rows]] + ([run.reference[rows]] if run.reference is not None
                                           else [])
        points = [np.zeros(2), SAFETY_TEXT_POSITION[:2] + (0.0, 0.05)]
        for posture in np.vstack(postures):
            points += [frame[:2, 3] for frame in joint_frames(run.leg.plant, posture)]
        low, high = np.min(points, axis=0) - SPAN_MARGIN, np.max(points, axis=0) + SPAN_MARGIN
        # Widen the narrower span to the box's shape: equal scales, the box as laid out.
        shape = (FIGURE_SIZE[0] * SIDE_BOX[2]) / (FIGURE_SIZE[1] * SIDE_BOX[3])
        span = high - low
        wanted = np.array((max(span[0], span[1] * shape), max(span[1], span[0] / shape)))
        centre = 0.5 * (low + high)
        self.side.set_xlim(centre[0] - wanted[0] / 2, centre[0] + wanted[0] / 2)
        self.side.set_ylim(centre[1] - wanted[1] / 2, centre[1] + wanted[1] / 2)
        self.side.set_aspect('equal', adjustable='box')
        self.side.set_xticks([])
        self.side.set_yticks([])
        self.side.text(0.98, 0.02, 'seen from the left, +x forward', transform=self.side.transAxes,
                       ha='right', va='bottom', fontsize=7, color='0.4')
        self.side.text(0.02, 0.02, '\n'.join(self._key()), transform=self.side.transAxes,
                       ha='left', va='bottom', fontsize=7, color='0.3', linespacing=1.4)
        self._fault = self.side.text(0.02, 0.98, '', transform=self.side.transAxes, ha='left',
                                     va='top', fontsize=9, color=FAULT, fontweight='bold')

    def _key(self) -> list[str]:
        """Return what the side view's colours mean, for what this run draws."""
        run = self.run
        lines = [f'dashes: foot, last {TRAIL:g} s']  # short: the corner is the leg's too
        if run.reference is not None:
            lines.append('blue: reference')
        if run.leg.plant.limits_enabled:
            lines.append('green: range of motion')
        if run.torque is not None:
            lines.append('purple: external torque')
        if run.monitored:
            lines.append('red: safety fault')
        if run.faults:
            lines.append('red shade: fault injected')
        return lines

    def _windows(self) -> list[tuple[float, float]]:
        """Return each fault's window within the run, s (a lasting fault: to the run's end)."""
        end = self.run.start + self.run.duration
        return [(fault.onset, min(fault.end, end)) for fault in self.run.faults]

    def _draw_traces(self) -> None:
        run = self.run
        for j, (joint, ax) in enumerate(zip(JOINT_NAMES, self.traces, strict=True)):
            style = JOINT_STYLES[joint]
            if run.reference is not None:
                ax.plot(run.time, np.degrees(run.reference[:, j]), color=style['color'],
                        linewidth=5.0, alpha=0.3, solid_capstyle='butt')
            ax.plot(run.time, np.degrees(run.position[:, j]), color=style['color'],
                    linestyle=style['linestyle'], linewidth=style['linewidth'])
            ax.set_ylabel(f'{joint} [deg]', fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
            ax.set_xlim(run.start, run.start + max(run.duration, 1e-3))
            for event in run.events:
                ax.axvline(event.time, color='red', linewidth=1.0, alpha=0.8)
                if event.joint == joint or (event.joint == 'all' and j == 0):
                    ax.annotate(f' {event.kind}', (event.time, 0.95), color='red', fontsize=7,
                                xycoords=('data', 'axes fraction'), ha='left', va='top')
            if j < len(JOINT_NAMES) - 1:
                ax.tick_params(labelbottom=False)
        shade_windows(self.traces, self._windows())
        self.traces[-1].set_xlabel('time [s]' + (' (pale: reference)' if run.reference
                                                 is not None else ''), fontsize=8)

    def draw(self, k: int) -> list[Artist]:
        """Draw frame ``k`` and return the artists that changed."""
        for artist in self._artists:
            artist.remove()
        t = self.timing.time(k)
        posture = self.run.posture(t)
        self._artists = draw_side_view(self.side, build_scene(self.run.leg, posture))
        self._artists += self._trail(t)
        self._artists += self._joint_names(posture.position)
        for cursor in self._cursors:
            cursor.set_xdata([t, t])
        self._clock.set_text(f't = {t:.2f} s   ({self.timing.speed:g}x)')
        self._fault.set_text('\n'.join(
            f'fault injected: {fault_label(fault)}' for fault, (start, end)
            in zip(self.run.faults, self._windows(), strict=True) if start <= t <= end))
        marked = any(0.0 <= t - event.time <= EVENT_MARK for event in self.run.events)
        for spine in self.side.spines.values():
            spine.set_edgecolor(FAULT if marked else 'black')
            spine.set_linewidth(5.0 if marked else 0.8)
        return [*self._artists, *self._cursors, self._clock, self._fault]

    def _joint_names(self, position: Values) -> list[Artist]:
        """Name each joint beside it (which dot is the hip: where the leg hangs from)."""
        frames = table_frames(self.run.leg.joint_table, position)
        return [self.side.annotate(joint, tuple(frame[:2, 3]), xytext=(-6, 6),
                                   textcoords='offset points', ha='right', va='bottom',
                                   fontsize=7, color='0.2', zorder=LABEL_LAYER,
                                   bbox={'boxstyle': 'round,pad=0.15', 'facecolor': 'white',
                                         'edgecolor': 'none', 'alpha': 0.75})
                for joint, frame in zip(JOINT_NAMES, frames, strict=False)]

    def _trail(self, t: float) -> list[Artist]:
        run = self.run
        times = np.linspace(max(t - TRAIL, run.start), t, TRAIL_POINTS)
        points = np.array([foot_tip(run.leg.plant, run.position[run.index(u)]) for u in times])
        artists: list[Artist] = list(self.side.plot(points[:, 0], points[:, 1],
                                                    color=TRAIL_COLOUR, linewidth=2.0,
                                                    linestyle=(0, (2, 2)), zorder=1.5))
        # The way the foot goes, in a still frame too: an arrowhead from the newest point
        # that lies TRAIL_MOVED behind the foot (held samples repeat the same point).
        behind = np.linalg.norm(points[:, :2] - points[-1, :2], axis=1) > TRAIL_MOVED
        if behind.any():
            tail = points[np.flatnonzero(behind)[-1], :2]
            artists.append(self.side.add_patch(FancyArrowPatch(
                tuple(tail), tuple(points[-1, :2]), arrowstyle='-|>', mutation_scale=16,
                color=TRAIL_COLOUR, linewidth=2.0, shrinkA=0.0, shrinkB=5.0, zorder=1.6)))
        return artists

    def save(self, target: str | Path) -> Path:
        """Write the animation to ``target`` (``.gif`` with Pillow, ``.mp4`` with ffmpeg).

        :raises AnimationError: for another suffix, or ``.mp4`` without ffmpeg on the PATH.
        """
        target = Path(target)
        writer: PillowWriter | FFMpegWriter
        if target.suffix == GIF:
            writer = PillowWriter(fps=self.timing.fps)
        elif target.suffix == MP4:
            if shutil.which('ffmpeg') is None:
                raise AnimationError(f'{target}: MP4 needs ffmpeg on the PATH (not found); '
                                     'write a .gif instead')
            writer = FFMpegWriter(fps=self.timing.fps)
        else:
            raise AnimationError(f'{target}: the output must end in .gif or .mp4')
        # Each frame drawn once: FuncAnimation.save draws it for the screen, then again
        # for the file (twice the time, and a run of a minute takes minutes).
        with writer.saving(self.figure, str(target), dpi=DPI):
            for k in range(self.timing.count):
                self.draw(k)
                writer.grab_frame()
        return target


def fault_label(fault: Fault) -> str:
    """Return a fault as a frame names it: its kind, and its joint if it has one."""
    described = fault.describe()
    joint = described.get('joint')
    return described['kind'] if joint is None else f'{described["kind"]} on {joint}'


def animate(run: Run, target: str | Path, fps: int = DEFAULT_FPS,
            speed: float = DEFAULT_SPEED) -> Path:
    """Write ``run`` as an animation to ``target``; see :class:`LegAnimation`."""
    return LegAnimation(run, fps, speed).save(target)
