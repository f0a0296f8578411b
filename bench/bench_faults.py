"""Benchmark: a faulted batch of exercises against the same batch without faults.

Scenario: the cases of ``bench_trial_batch.py`` (the three example exercises, bare and with
the 5th-percentile woman, 1 ms integration step, 1 kHz control; the refused ones left out),
``--copies`` of each, run with :func:`llrr_sim.control.batch.run_batch` on one thread:

* plain: no faults (the baseline);
* faulted: each case carries one fault, the kinds of :data:`FAULTS` in turn (every kind the
  twin models), from ``--onset`` s on to the end of the run.

A fault that stops the exercise ends its run early (3 s after the stop), so each batch is
measured in simulated exercise-seconds per wall second (best of ``--repeats``; the machine
is shared) and the faulted batch's speed is printed as a ratio to the plain one's. Issue 23
asks for faults to cost at most 20 % of a plain study's speed (ratio >= 0.8).

Run: ``. .venv/bin/activate && python bench/bench_faults.py [--copies N] [--onset S]``.
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

import numba
from bench_exercise import best_of
from bench_trial_batch import cases

from llrr_sim.control.batch import ExerciseCase, run_batch
from llrr_sim.faults.spec import parse_fault

TARGET = 0.8
FAULTS: tuple[dict[str, Any], ...] = (
    {'kind': 'encoder_frozen', 'joint': 'knee'},
    {'kind': 'encoder_offset', 'joint': 'knee', 'offset': 0.02},
    {'kind': 'encoder_noise', 'joint': 'all', 'sigma': 0.002},
    {'kind': 'states_lost'},
    {'kind': 'sensor_nan', 'joint': 'hip'},
    {'kind': 'current_zero', 'joint': 'all'},
    {'kind': 'open_circuit', 'joint': 'knee'},
    {'kind': 'driver_stuck', 'joint': 'ankle', 'voltage': 3.0},
    {'kind': 'supply_sag', 'voltage': 12.0},
    {'kind': 'power_loss', 'brake': 40.0},
    {'kind': 'friction_jump', 'joint': 'knee', 'torque': 3.0},
    {'kind': 'obstruction', 'joint': 'knee', 'angle': -0.5, 'stiffness': 500.0},
    {'kind': 'command_delay', 'joint': 'all', 'delay': 0.02},
    {'kind': 'command_drop', 'joint': 'all', 'probability': 0.2, 'seed': 1},
    {'kind': 'spastic_catch', 'joint': 'knee', 'threshold': 0.3, 'gain': 10.0},
    {'kind': 'clonus', 'joint': 'knee', 'amplitude': 3.0, 'frequency': 6.0},
    {'kind': 'sustained_resistance', 'joint': 'knee', 'torque': 3.0},
    {'kind': 'voluntary_push', 'joint': 'hip', 'torque': 5.0},
)


def faulted(batch: list[ExerciseCase], onset: float) -> list[ExerciseCase]:
    """Return ``batch`` with one fault per case, the kinds of :data:`FAULTS` in turn."""
    return [dataclasses.replace(case, faults=(parse_fault(
        {**FAULTS[n % len(FAULTS)], 'onset': onset}),)) for n, case in enumerate(batch)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     epilog='Prints simulated exercise-seconds per wall '
                                            f'second; target: faulted / plain >= {TARGET}.')
    parser.add_argument('--copies', type=int, default=3,
                        help='copies of each of the 6 distinct cases (default 3: 18 runs, '
                             'each fault kind once)')
    parser.add_argument('--onset', type=float, default=5.0, help='fault onset, s (default 5)')
    parser.add_argument('--repeats', type=int, default=3, help='runs of each batch (best)')
    args = parser.parse_args()
    numba.set_num_threads(1)
    every = cases(0.001, args.copies)
    plain = [case for case, result in zip(every, run_batch(every), strict=True)
             if not result.refused]  # also compiles
    batches = {'plain': plain, 'faulted': faulted(plain, args.onset)}
    print(f'{len(plain)} exercises, 1 thread, faults from t = {args.onset:g} s')
    print(f'{"batch":<8} {"simulated s":>12} {"wall s":>8} {"x real time":>12} {"ratio":>6}')
    baseline = 0.0
    for name, batch in batches.items():
        simulated = sum(result.duration for result in run_batch(batch))
        wall, _ = best_of(args.repeats, lambda batch=batch: run_batch(batch))
        speed = simulated / wall
        baseline = baseline or speed
        print(f'{name:<8} {simulated:>12.1f} {wall:>8.2f} {speed:>12.0f} '
              f'{speed / baseline:>6.2f}')
    print(f'target: faulted / plain >= {TARGET}')


if __name__ == '__main__':
    main()
