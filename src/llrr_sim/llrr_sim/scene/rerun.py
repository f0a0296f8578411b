"""A run of a study or a campaign, rerun from its settings and written as a short GIF.

A report keeps one row per run, not its time series: a run is rerun (the compiled closed
loop of ``llrr-exercise``, milliseconds to seconds) and animated. Report GIFs are short
whatever the run's length: at most :data:`REPORT_SECONDS` of animation, the run sped up to
fit (never slowed), at :data:`REPORT_FPS`, so a report costs a few seconds per GIF.
``llrr trial report`` and ``llrr faults report`` both animate their worst runs with
:func:`animate_worst`, each telling how its runs were set up (:class:`Rerun`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, MutableMapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from llrr_sim.control.closed_loop import run_exercise
from llrr_sim.faults.spec import Fault
from llrr_sim.loader import load
from llrr_sim.scene.animation import animate
from llrr_sim.scene.leg import load_leg
from llrr_sim.scene.run import Run, from_exercise

#: A report's GIF lasts at most this long (s of animation) ...
REPORT_SECONDS: Final = 5.0
#: ... at this frame rate: at most REPORT_SECONDS * REPORT_FPS + 1 frames.
REPORT_FPS: Final = 10


def exercise_run(params: Sequence[str | Path], overrides: Sequence[tuple[str, Any]], *,
                 faults: Sequence[Fault] = (), title: str = '') -> Run:
    """Run the exercise of params files ``params`` and ``--set`` pairs ``overrides``.

    As ``llrr-exercise --params ... --set ... --fault ...`` runs it (the loader, then
    :func:`~llrr_sim.control.closed_loop.run_exercise`), returned as a :class:`Run` whose
    leg has the same lengths.

    :raises llrr_sim.loader.LOAD_ERRORS: for an unreadable file, an invalid value or name.
    :raises llrr_sim.control.safety.MotionRefused: if the exercise may not start.
    """
    settings = load(params, overrides)
    run = run_exercise(settings.plant.params, settings.control,
                       settings.plant.integration_step, faults=faults)
    return from_exercise(run, load_leg(params, overrides), title=title, faults=faults)


def report_speed(duration: float, seconds: float = REPORT_SECONDS) -> float:
    """Return the speed factor that fits ``duration`` s of run into ``seconds`` (at least 1)."""
    return max(1.0, duration / seconds)


def animate_exercise(target: str | Path, params: Sequence[str | Path],
                     overrides: Sequence[tuple[str, Any]], *, faults: Sequence[Fault] = (),
                     title: str = '', fps: int = REPORT_FPS,
                     seconds: float = REPORT_SECONDS) -> Path:
    """Rerun the exercise (:func:`exercise_run`) and write it to ``target`` (.gif or .mp4).

    The animation lasts at most ``seconds`` at ``fps``: a longer run plays faster
    (:func:`report_speed`), the clock in each frame says how much.

    :raises llrr_sim.loader.LOAD_ERRORS: for an invalid setting.
    :raises llrr_sim.control.safety.MotionRefused: if the exercise may not start.
    :raises llrr_sim.scene.animation.AnimationError: for a suffix it cannot write.
    """
    run = exercise_run(params, overrides, faults=faults, title=title)
    return animate(run, target, fps, report_speed(run.duration, seconds))


@dataclass(frozen=True)
class Rerun:
    """How a report's run was set up: as ``llrr-exercise --params ... --set ... --fault ...``."""

    params: Sequence[str | Path]
    overrides: Sequence[tuple[str, Any]]
    faults: Sequence[Fault]
    title: str


def animate_worst(entries: Sequence[MutableMapping[str, Any]], target: Path,
                  rerun: Callable[[Mapping[str, Any]], Rerun]) -> list[Path]:
    """Rerun each of a report's worst runs ``entries`` and write its GIF into ``target``.

    ``rerun`` tells an entry's settings; each entry (its ``run`` number) gets the GIF's
    file name as ``animation``, which the report's Markdown shows beside it.
    """
    written = []
    for rank, entry in enumerate(entries, start=1):
        name = f'worst_{rank}_run_{entry["run"]}.gif'
        how = rerun(entry)
        written.append(animate_exercise(target / name, how.params, how.overrides,
                                        faults=how.faults, title=how.title))
        entry['animation'] = name
    return written
