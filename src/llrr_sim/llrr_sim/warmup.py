"""``python -m llrr_sim.warmup``: compile the package's kernels into numba's cache, once.

Set-up runs it: ``./dev`` after pip (a wheel runs no code when it is installed), and
``setup.py``'s install and develop steps, so ``colcon build`` too. It loads or compiles the
model's kernels (:func:`llrr_sim.model.warmup.ensure_compiled`: what ``llrr-plant``,
``llrr-simulate`` and ``llrr demo`` call) and the closed loop's (what ``llrr-exercise``,
``llrr-controller`` and the workers of ``llrr trial`` call), so that none of them compiles
on a user's first run.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from llrr_sim.model.warmup import Note, Warmup, ensure_compiled


def ensure_all_compiled(note: Note | None = None) -> Warmup:
    """Load or compile every kernel of the package; ``note`` as in :func:`ensure_compiled`."""
    # Imported here: the model's warm-up alone must not pay for importing the control layer.
    # Before the warm-up starts, so that it checks these modules' caches with the model's.
    from llrr_sim.control.batch import ExerciseCase, run_batch
    from llrr_sim.control.closed_loop import run_exercise
    from llrr_sim.faults.live import warm_up as live_faults
    from llrr_sim.loader import load

    def closed_loop() -> None:
        settings = load([])
        plant, control = settings.plant.params, settings.control
        step = settings.plant.integration_step
        run_exercise(plant, control, step, duration=0.01)     # the logging loop (llrr-exercise)
        run_batch([ExerciseCase(plant, control, step)])       # the metrics loop (llrr trial)

    return ensure_compiled(note, also=(closed_loop, live_faults))


def main(argv: Sequence[str] | None = None) -> int:
    """Warm numba's cache for the installed package (run once at set-up)."""
    parser = argparse.ArgumentParser(
        prog='python -m llrr_sim.warmup',
        description='Compile the numba kernels of llrr_sim (model and closed loop) into '
                    'numba\'s cache, or check that they are there, so that the first '
                    'llrr-plant, llrr-simulate, llrr-exercise or llrr trial starts at once.')
    parser.parse_args(argv)
    done = ensure_all_compiled(lambda message: print(f'llrr_sim: {message} ...', flush=True))
    verb = 'compiled' if done.compiled else 'loaded from the cache'
    print(f'llrr_sim: kernels {verb} in {done.seconds:.1f} s', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
