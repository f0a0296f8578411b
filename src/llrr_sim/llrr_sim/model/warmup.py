"""Load the model's compiled kernels from numba's cache, or compile them, saying so first.

numba compiles a kernel on its first call in a process and, with ``cache=True``, keeps the
machine code on disk: in ``NUMBA_CACHE_DIR`` when set, else in ``__pycache__`` beside the
source when that is writable, else in the user-wide cache (``~/.cache/numba``); an entry is
valid for one source path, mtime and size, argument types and CPU. A cold compile of
every kernel took 107 s on the quiet 2-core machine and about 3 min at load 2-9, a warm load
about 1 s (README, set-up). numba does not notice an edit of a module whose kernels or
constants a cached kernel compiled in: :func:`ensure_compiled` first empties such caches
(:mod:`llrr_sim.model.kernel_cache`).

:func:`ensure_compiled` calls every model kernel the entry points use, with the argument
types they use (and the callables it is given: the layers above pass theirs), and calls
``note`` before numba starts compiling: numba broadcasts its ``numba:compile`` event only on
a cache miss, just before it compiles. ``python -m llrr_sim.warmup`` runs it for every layer
at set-up (:mod:`llrr_sim.warmup`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Final

import numpy as np
from numba.core import event

from llrr_sim.model import sampling
from llrr_sim.model.kernel_cache import drop_stale, loaded_kernel_modules
from llrr_sim.model.params import PlantParams
from llrr_sim.model.passive import PassiveMoments
from llrr_sim.model.simulator import Simulator, passive_torque, simulate

COMPILE_NOTE: Final = 'compiling the kernels (one time, 2-7 min on 2 cores)'

Note = Callable[[str], None]


@dataclass(frozen=True)
class Warmup:
    """What :func:`ensure_compiled` did: ``compiled`` is False when all came from the cache."""

    compiled: bool
    seconds: float


class _FirstCompile(event.Listener):
    """Calls ``note`` at the start of the first compile it hears of."""

    def __init__(self, note: Callable[[], None]) -> None:
        self.heard = False
        self._note = note

    def on_start(self, event: event.Event) -> None:  # noqa: D102
        if not self.heard:
            self.heard = True
            self._note()

    def on_end(self, event: event.Event) -> None:  # noqa: D102
        pass


@contextmanager
def noting_compiles(note: Callable[[], None]) -> Iterator[_FirstCompile]:
    """Call ``note`` once, before the first numba compile (a cache miss) inside the block.

    The listener's ``heard`` says afterwards whether anything was compiled.
    """
    listener = _FirstCompile(note)
    with event.install_listener('numba:compile', listener):
        yield listener


def ensure_compiled(note: Note | None = None,
                    also: Sequence[Callable[[], object]] = ()) -> Warmup:
    """Load or compile every kernel that ``llrr-plant`` and ``llrr-simulate`` call.

    :param note: called with :data:`COMPILE_NOTE` before a compile starts (not on a warm
        cache), so that a caller can tell its user why it is busy.
    :param also: more calls that load or compile kernels (of the layers above the model);
        their modules are imported by now, so that their caches are checked too.
    """
    start = time.perf_counter()
    with noting_compiles(lambda: note(COMPILE_NOTE) if note else None) as listener:
        drop_stale(loaded_kernel_modules())
        params = PlantParams()
        simulator = Simulator(params)
        simulator.advance((0.0, 0.0, 0.0), 1)
        simulator.sample()
        simulator.step_sampled(1, np.zeros(3), sampling.new_block())
        simulate(params, (0.0, 0.0, 0.0), duration=0.002, rate=1000.0)
        passive_torque(PlantParams(passive=PassiveMoments(enabled=True)), (0.0, 0.0, 0.0))
        for call in also:
            call()
    return Warmup(listener.heard, time.perf_counter() - start)
