"""Benchmark: the batched closed loop of a virtual trial against one-by-one single runs.

Scenario: the three example exercises (``config/cpm_knee.yaml``, ``cpm_ankle.yaml``,
``cpm_hip_knee.yaml`` after ``config/llrr.yaml``; 3 repetitions, 26-38 s each), each on the
bare robot and with the 5th-percentile woman strapped in (``config/patient_small.yaml``,
knee spasticity MAS 1+; the exercises the safety check refuses for her are left out),
at the integration step a study uses (``--step``, default 1 ms:
``integration_step: 0.001`` in a study's fixed part; 9e-8 rad from the reference solution
on Fig. 5, docs/model.md; the files' own step is 0.5 ms) and 1 kHz control; ``--copies``
of each. Measured in the same run, from the same inputs:

* one by one: :func:`llrr_sim.control.closed_loop.run_exercise` per case, what a loop of
  ``llrr-exercise`` calls does minus process start and file parsing (the baseline);
* batch, one core: :func:`llrr_sim.control.batch.run_batch` with ``threads=1``;
* batch, all cores: ``run_batch(threads=0)``, numba's threads over the runs.

Each line gives simulated exercise-seconds per wall second and per CPU second (best of
``--repeats``; the machine is shared) and the ratio to the one-by-one loop. The batch's
outcomes are checked to equal the single runs' first.

Run: ``. .venv/bin/activate && python bench/bench_trial_batch.py [--step S] [--copies N]``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import numba
from bench_exercise import best_of  # the same timing as the exercise benchmark

from llrr_sim import loader
from llrr_sim.control.batch import ExerciseCase, outcome, run_batch
from llrr_sim.control.closed_loop import run_exercise

ROOT = Path(__file__).resolve().parents[1]
EXERCISES = ('cpm_knee', 'cpm_ankle', 'cpm_hip_knee')
PATIENT = [('patient.spasticity.knee_flexors', 1.5), ('patient.spasticity.knee_extensors', 1.5)]
TARGET = 1000.0


def cases(step: float, copies: int) -> list[ExerciseCase]:
    """Return the benchmark's cases: each example bare and with the patient, ``copies`` x."""
    distinct = []
    for exercise in EXERCISES:
        files = [ROOT / 'config/llrr.yaml', ROOT / f'config/{exercise}.yaml']
        for extra, overrides in (([], []), ([ROOT / 'config/patient_small.yaml'], PATIENT)):
            settings = loader.load([*files, *extra], overrides)
            distinct.append(ExerciseCase(settings.plant.params, settings.control, step))
    return distinct * copies


def one_by_one(batch: list[ExerciseCase]) -> None:
    """Run each case alone, as a loop of ``llrr-exercise`` would."""
    for case in batch:
        run_exercise(case.plant, case.control, case.integration_step, case.disturbance)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     epilog='Prints simulated exercise-seconds per wall and '
                                            f'per CPU second; target: batch on one core >= '
                                            f'{TARGET:.0f}.')
    parser.add_argument('--step', type=float, default=0.001,
                        help='integration step, s (default 0.001, as a study sets it)')
    parser.add_argument('--copies', type=int, default=2,
                        help='copies of each of the 6 distinct cases (default 2)')
    parser.add_argument('--repeats', type=int, default=3, help='runs of each way (best)')
    args = parser.parse_args()
    numba.set_num_threads(1)
    every = cases(args.step, args.copies)
    batch = [case for case, result in zip(every, run_batch(every), strict=True)
             if not result.refused]  # also compiles
    expected = [repr(outcome(run_exercise(c.plant, c.control, c.integration_step)))
                for c in batch]
    results = run_batch(batch)
    if [repr(result) for result in results] != expected:
        raise SystemExit('the batch differs from the single runs')
    run_batch(batch[:2], threads=0)  # compiles the threaded kernel
    simulated = sum(result.duration for result in results)
    cores = numba.config.NUMBA_NUM_THREADS
    print(f'{len(batch)} exercises ({len(every) - len(batch)} refused left out), '
          f'{simulated:.1f} s simulated, integration step {args.step * 1e3:g} ms, control '
          f'1 kHz; {cores} cores')
    print(f'{"what":<34} {"wall s":>8} {"x real time":>12} {"ratio":>6} {"CPU s":>7} '
          f'{"x (CPU)":>8}')
    ways: dict[str, Callable[[], object]] = {
        'one by one (run_exercise loop)': lambda: one_by_one(batch),
        'run_batch, 1 thread': lambda: run_batch(batch, threads=1),
        f'run_batch, {cores} threads': lambda: run_batch(batch, threads=0),
    }
    baseline = 0.0
    for name, run in ways.items():
        wall, cpu = best_of(args.repeats, run)
        baseline = baseline or wall
        print(f'{name:<34} {wall:>8.2f} {simulated / wall:>12.0f} {baseline / wall:>6.2f} '
              f'{cpu:>7.2f} {simulated / cpu:>8.0f}')
    print(f'target: run_batch on one core >= {TARGET:.0f}x real time')


if __name__ == '__main__':
    main()
