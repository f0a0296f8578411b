"""Benchmark of ``llrr identify`` on 60 s of a 1 kHz bag, beside one plain ``simulate`` call.

    python bench/bench_identify.py [--duration 60] [--keep DIR]
    python bench/bench_identify.py --bag bags/excite [--truth robot.yaml]   # a live bag

``--bag``: read and fit a recorded bag instead (the README's flow: ``llrr excite --play``
from a running plant at 1 kHz), ``--truth`` the params file the plant ran with (overlaid
on Table 2) for the errors; the plain ``simulate`` lasts as long as the bag.

A robot with Table 2's parameters moved by up to +-30 % (friction, motor circuit, masses,
centres of mass; the torque constant is the datasheet's) runs the closed-loop excitation for
``--duration`` seconds; its bag (1 kHz joint and motor states with encoder quantisation,
current noise and 1 ms stamp jitter, 100 Hz commands) is written with ``BagWriter``. Then,
timed: reading the bag and the whole fit (default free set), and one ``simulate`` of the
same duration with the same integration step. Printed: wall seconds (target: at most 60 s
for 60 s of bag), simulated seconds evaluated per wall second by the fit and by the plain
call, and the largest error of the identified parameters against the truth. Not a test.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from llrr_sim.identify.excite import ExcitationSpec, design, run_excitation
from llrr_sim.identify.fit import FitOptions, identify
from llrr_sim.identify.recording import load_recording
from llrr_sim.identify.synthetic import Sensors, write_robot_bag
from llrr_sim.model.params import PlantParams, from_flat, to_flat
from llrr_sim.model.simulator import simulate
from llrr_sim.paramfile import load_params_files

MOVED = ('coulomb_friction', 'viscous_friction', 'back_emf_constant', 'resistance', 'mass',
         'com_distance')


def robot(seed: int) -> PlantParams:
    """Table 2 with :data:`MOVED` fields moved by up to +-30 %, ``Fs = 1.15 Fc``."""
    rng = np.random.default_rng(seed)
    flat = to_flat(PlantParams())
    moved = {}
    for joint in ('hip', 'knee', 'ankle'):
        for field in MOVED:
            moved[f'{joint}.{field}'] = flat[f'{joint}.{field}'] * rng.uniform(0.7, 1.3)
        moved[f'{joint}.static_friction'] = 1.15 * moved[f'{joint}.coulomb_friction']
    return from_flat(moved)


def main() -> None:
    """Run the benchmark and print its numbers."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=60.0)
    parser.add_argument('--keep', type=Path, help='write the bag here (default: a temp dir)')
    parser.add_argument('--bag', type=Path, help='fit this recorded bag instead')
    parser.add_argument('--truth', type=Path, help='with --bag: params file of the plant')
    args = parser.parse_args()
    nominal = PlantParams()
    options = FitOptions()
    with tempfile.TemporaryDirectory() as scratch:
        if args.bag is None:
            truth = robot(1)
            excitation = design(nominal, ExcitationSpec(duration=args.duration))
            run = run_excitation(truth, nominal, excitation, rate=1000.0, step=5e-4)
            bag = write_robot_bag(args.keep or Path(scratch) / 'robot', run, Sensors())
        else:
            bag = args.bag
            truth = from_flat(load_params_files([str(args.truth)]) if args.truth else {})
        started, cpu_started = time.perf_counter(), time.process_time()
        recording = load_recording(bag)
        loaded = time.perf_counter()
        args.duration = recording.duration
        result, _ = identify([recording], nominal, options=options)
        fitted, cpu = time.perf_counter(), time.process_time() - cpu_started
    voltage = np.full(3, 3.0)
    plain_start = time.perf_counter()
    simulate(nominal, voltage, args.duration, 1000.0, options.integration_step)
    plain = time.perf_counter() - plain_start
    truth_flat = to_flat(truth)
    errors = [abs(e.value / truth_flat[e.name] - 1.0) for e in result.estimates if e.identified]
    sigmas = [abs(e.value - truth_flat[e.name]) / e.sigma for e in result.estimates
              if e.identified]
    fit_wall = fitted - loaded
    print(f'bag: {args.duration:g} s at {1 / recording.period:.0f} Hz '
          f'({len(recording.time)} joint states, voltages {recording.voltage_source})')
    print(f'wall: read {loaded - started:.1f} s + fit {fit_wall:.1f} s = '
          f'{fitted - started:.1f} s (target <= 60 s for 60 s of bag); CPU {cpu:.1f} s '
          f'(load average {os.getloadavg()[0]:.1f})')
    print(f'fit: {result.evaluations} segment-set runs, {result.simulated_seconds:.0f} '
          f'simulated s, {result.simulated_seconds / fit_wall:.0f} simulated s per wall s')
    print(f'plain simulate of {args.duration:g} s: {plain:.2f} s, '
          f'{args.duration / plain:.0f} simulated s per wall s '
          f'(fit / plain: {result.simulated_seconds / fit_wall / (args.duration / plain):.2f})')
    print(f'identified {len(errors)} parameters: largest error {100 * max(errors):.2f} %, '
          f'largest |error| / sigma {max(sigmas):.1f}')


if __name__ == '__main__':
    main()
