"""Benchmark: a fault campaign's chunk against a plain study's chunk of the same exercises.

Scenario: ``config/faults/checklist.yaml`` (``--campaign``), its exercises and patients, at
its first onset; one thread, in this process (what one Dask worker does with a chunk):

* plain: every (exercise, patient) pair of the campaign that starts, ``--copies`` times, as
  a study runs them (:func:`llrr_sim.control.batch.run_batch`, no fault, no log);
* campaign: the same pairs with each fault of the campaign in turn, as ``llrr faults`` runs
  them (:func:`llrr_sim.trials.campaign.run_chunk`, one chunk: the run with its log and the hazard
  measures, and, where the monitor detected the fault, the same run again with the
  monitor's rules opened);
* loops: the campaign's closed loops alone (each run and re-run as a batch case, no log,
  no measures): what faults cost the simulation itself.

All three are measured in simulated exercise-seconds per wall second (every simulated second
counts, the unguarded re-runs' too; the best of ``--repeats`` rounds that run the three in
turn, the machine is shared), and the campaign's speed is printed as a ratio to the plain
one's, by wall and by CPU time (the latter less disturbed by the other processes of a
shared machine). Issue 23 asks that faults cost at most 20 % of a plain study's speed
(ratio >= 0.8); the last line says whether the CPU ratio meets it.

Run: ``. .venv/bin/activate && python bench/bench_campaign.py [--copies N]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np
from bench_exercise import best_of
from numpy.typing import NDArray

from llrr_sim.control.batch import ExerciseCase, run_batch
from llrr_sim.trials.campaign import Campaign, load_campaign, run_chunk, unguarded

ROOT = Path(__file__).resolve().parents[1]
TARGET = 0.8


def pairs(campaign: Campaign) -> list[tuple[str, str]]:
    """Return the (exercise, patient) pairs of ``campaign`` whose exercise starts."""
    every = [(e.stem, p.stem) for e in campaign.exercises for p in campaign.patients]
    cases = [_case(campaign, pair) for pair in every]
    return [pair for pair, result in zip(every, run_batch(cases), strict=True)
            if not result.refused]


def _case(campaign: Campaign, pair: tuple[str, str]) -> ExerciseCase:
    settings = campaign.settings(*pair)
    return ExerciseCase(settings.plant.params, settings.control,
                        settings.plant.integration_step)


def interleaved_best(repeats: int, jobs: dict[str, Callable[[], object]]
                     ) -> dict[str, tuple[float, float]]:
    """Return the best wall and CPU time of each job, the jobs run in turn ``repeats`` times.

    In turn, not one job's repeats after the other's: a shared machine's load changes
    within a minute, and would favour whichever job ran in a quiet spell.
    """
    best = {name: (math.inf, math.inf) for name in jobs}
    for _ in range(repeats):
        for name, job in jobs.items():
            wall, cpu = best_of(1, job)
            best[name] = (min(best[name][0], wall), min(best[name][1], cpu))
    return best


def _loops(campaign: Campaign, inputs: dict[str, NDArray[Any]],
           rows: list[dict[str, Any]]) -> list[ExerciseCase]:
    # The closed loops of the campaign's runs alone, as a batch: each fault's run, and its
    # unguarded re-run where it was detected (what is left without the measures).
    cases = []
    for exercise, patient, label, row in zip(inputs['exercise'], inputs['patient'],
                                             inputs['fault'], rows, strict=True):
        case = _case(campaign, (str(exercise), str(patient)))
        fault = (campaign.fault(str(label), float(inputs['onset'][0])),)
        cases.append(dataclasses.replace(case, faults=fault))
        if row['detected']:
            cases.append(dataclasses.replace(case, control=unguarded(case.control),
                                             faults=fault))
    return cases


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     epilog='Prints simulated exercise-seconds per wall '
                                            f'second; target: campaign / plain >= {TARGET}.')
    parser.add_argument('--campaign', type=Path,
                        default=ROOT / 'config/faults/checklist.yaml', help='campaign file')
    parser.add_argument('--copies', type=int, default=10,
                        help='copies of each plain case (default 10)')
    parser.add_argument('--repeats', type=int, default=8,
                        help='rounds of the three batches in turn (best of each; default 8)')
    args = parser.parse_args()
    numba.set_num_threads(1)
    campaign = load_campaign(args.campaign)
    started = pairs(campaign)  # also compiles
    onset = campaign.onsets[0]
    plain = [_case(campaign, pair) for pair in started] * args.copies
    labels = [label for _ in started for label in campaign.labels]
    inputs = {'exercise': np.array([e for e, _ in started for _ in campaign.labels]),
              'patient': np.array([p for _, p in started for _ in campaign.labels]),
              'fault': np.array(labels), 'onset': np.full(len(labels), onset)}

    def run_campaign() -> float:
        return sum(row['simulated'] for row in run_chunk(campaign, inputs))

    loops = _loops(campaign, inputs, run_chunk(campaign, inputs))
    simulated = {'plain': sum(r.duration for r in run_batch(plain)),
                 'campaign': run_campaign(), 'loops': sum(r.duration for r in run_batch(loops))}
    times = interleaved_best(args.repeats, {'plain': lambda: run_batch(plain),
                                            'campaign': run_campaign,
                                            'loops': lambda: run_batch(loops)})
    print(f'{len(started)} exercise-patient pairs that start; plain {len(plain)} runs, '
          f'campaign {len(labels)} runs (one fault each, onset {onset:g} s); 1 thread; '
          f'load {os.getloadavg()[0]:.1f}')
    print(f'{"batch":<9} {"simulated s":>12} {"wall s":>8} {"x real time":>12} {"ratio":>6} '
          f'{"cpu s":>7} {"cpu ratio":>9}')
    wall_base, cpu_base = (simulated['plain'] / t for t in times['plain'])
    for name in ('plain', 'campaign', 'loops'):
        wall, cpu = times[name]
        speed = simulated[name] / wall
        print(f'{name:<9} {simulated[name]:>12.1f} {wall:>8.2f} {speed:>12.0f} '
              f'{speed / wall_base:>6.2f} {cpu:>7.2f} {simulated[name] / cpu / cpu_base:>9.2f}')
    # Judged by CPU time: the wall time of a shared machine is the other processes' too.
    ratio = simulated['campaign'] / times['campaign'][1] / cpu_base
    verdict = 'met' if ratio >= TARGET else 'NOT met'
    print(f'bar (faults cost at most {1.0 - TARGET:.0%} of the speed, campaign / plain >= '
          f'{TARGET} by CPU time): {verdict} ({ratio:.2f})')


if __name__ == '__main__':
    main()
