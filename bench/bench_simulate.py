"""Benchmark: ``llrr-simulate`` at the shipped config (``config/llrr.yaml``) beside other steps.

One run prints three tables:

1. **Accuracy** of the fixed-step integrator at 1 ms and 0.5 ms against the reference solver
   (:mod:`llrr_sim.model.reference`: DOP853, rtol 1e-11, located events) on the scenarios of
   docs/figures.md (Fig. 4: the bare drive at 10, 5, 3 V; Fig. 5: the stretched leg, 10 V on
   the hip, gravity on and off) and two stick-slip runs of the hanging leg (constant
   (8, -6, 3) V into the hard stops; pulses of +-(3, -2, 1) V with pauses, the joints
   sticking and breaking away). Max |error| over the 1 kHz samples of every joint.
2. **Speed**, marginal x real time: ``(D_long - D_short) / (T_long - T_short)`` (process CPU
   time, so start-up, imports, the numba cache load and the per-run work cancel), in
   interleaved repeats: :func:`simulate` sampled at 1 kHz at the shipped step, 1 ms and
   0.5 ms; ``llrr-simulate`` in this process on ``config/llrr.yaml`` as shipped, to a
   ``.npz``, a ``.parquet`` (when pyarrow is installed) and a ``.csv`` at its default
   ``--rate`` 1000 (constant voltages; the ``.npz`` also on a voltage profile), and to a
   ``.csv`` at ``--rate`` 100. Then the target line: ``llrr-simulate`` on the shipped config
   >= 1000x real time.
   ``--before SRC`` measures the same in a subprocess importing ``llrr_sim`` from the source
   tree ``SRC`` (e.g. ``git archive`` of the previous commit), alternating with this tree
   (a tree without the binary formats writes CSV whatever the suffix).
3. **Rest**: ns per step at rest after a voltage pulse (currents decayed to the floor)
   against rest from zero currents; the ratio is 1.0 when no subnormal arithmetic is left.

Run: ``. .venv/bin/activate && python bench/bench_simulate.py [--quick] [--before SRC]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from llrr_sim.loader import load_plant
from llrr_sim.model.params import PlantParams
from llrr_sim.model.reference import reference_drive, reference_simulate
from llrr_sim.model.simulator import Simulator, simulate, simulate_drive
from llrr_sim.simulate import cli
from llrr_sim.simulate.profile import VoltageProfile

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / 'config' / 'llrr.yaml'
FIG5 = ROOT / 'config' / 'paper_fig5.yaml'
STEPS = (0.001, 0.0005)
RATE = 1000.0
TARGET = 1000.0  # x real time, issue 12
PULSE = (3.0, -2.0, 1.0)
PULSE_PERIOD = 0.3  # s: pulse, pause, reversed pulse, pause


def pulses(duration: float) -> VoltageProfile:
    """Return +-PULSE for PULSE_PERIOD each, separated by pauses of 0 V, up to ``duration``."""
    pattern = (PULSE, (0.0, 0.0, 0.0), tuple(-v for v in PULSE), (0.0, 0.0, 0.0))
    rows = math.ceil(duration / PULSE_PERIOD) + 1
    return VoltageProfile(np.arange(rows) * PULSE_PERIOD,
                          [pattern[k % len(pattern)] for k in range(rows)])


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One accuracy scenario: a fixed-step run for a step, and its reference run."""

    name: str
    fixed: Callable[[float], object]
    reference: Callable[[], object]


def scenarios(quick: bool) -> list[Scenario]:
    """Return the accuracy scenarios (shorter with ``quick``)."""
    shipped = load_plant([str(SHIPPED)]).params
    fig5 = load_plant([str(SHIPPED), str(FIG5)]).params
    no_gravity = dataclasses.replace(fig5, gravity=(0.0, 0.0, 0.0))
    hip = shipped.hip
    span = 1.0 if quick else 2.0
    result = [Scenario(f'Fig. 4 drive, {volts:g} V, 0.2 s',
                       lambda step, v=volts: simulate_drive(hip, v, 0.2, RATE,
                                                            integration_step=step),
                       lambda v=volts: reference_drive(hip, v, 0.2, RATE))
              for volts in (10.0, 5.0, 3.0)]
    for label, params in (('on', fig5), ('off', no_gravity)):
        result.append(Scenario(
            f'Fig. 5, gravity {label}, {span:g} s',
            lambda step, p=params: simulate(p, (10.0, 0.0, 0.0), span, RATE, step),
            lambda p=params: reference_simulate(p, (10.0, 0.0, 0.0), span, RATE)))
    result.append(Scenario(
        f'hanging, (8, -6, 3) V, stops, {span:g} s',
        lambda step: simulate(shipped, (8.0, -6.0, 3.0), span, RATE, step),
        lambda: reference_simulate(shipped, (8.0, -6.0, 3.0), span, RATE)))
    stick = 2 * span
    result.append(Scenario(
        f'hanging, +-(3, -2, 1) V pulses, {stick:g} s',
        lambda step: simulate(shipped, pulses(stick), stick, RATE, step),
        lambda: reference_simulate(shipped, pulses(stick), stick, RATE)))
    return result


def accuracy(quick: bool) -> None:
    """Print the max |q|, |qd| and |i| errors of each step against the reference."""
    print('accuracy against the reference solver (max |error| over the 1 kHz samples):')
    header = ''.join(f' | {step * 1e3:g} ms q rad, qd rad/s, i A' for step in STEPS)
    print(f'{"scenario":40s}{header}  | events')
    for scenario in scenarios(quick):
        reference = scenario.reference()
        cells = []
        for step in STEPS:
            run = scenario.fixed(step)
            errors = [np.abs(getattr(run, name) - getattr(reference, name)[:, :width]).max()
                      for name in ('position', 'velocity', 'current')
                      for width in [getattr(run, name).shape[1]]]
            cells.append(' '.join(f'{e:8.1e}' for e in errors))
        events = len(reference.events)  # type: ignore[attr-defined]
        print(f'{scenario.name:40s} | ' + '      | '.join(cells) + f'  | {events}')


def cli_args(duration: float, rate: float, profile: Path | None, output: Path) -> list[str]:
    """Return an ``llrr-simulate`` command line on the shipped config."""
    args = ['--params', str(SHIPPED), '--duration', f'{duration:g}', '--rate', f'{rate:g}',
            '--output', str(output)]
    return args + (['--profile', str(profile)] if profile else ['--voltage', 'hip=8',
                                                               'knee=-6', 'ankle=3'])


def checked(code: int) -> None:
    """Stop the benchmark when ``llrr-simulate`` failed (its message is on stderr)."""
    if code != 0:
        raise SystemExit(f'llrr-simulate exited with {code}')


def shipped_label() -> str:
    """Return the name of the shipped step in the case names, e.g. ``1 ms``."""
    return f'{load_plant([str(SHIPPED)]).integration_step * 1e3:g} ms'


def target_case(suffix: str) -> str:
    """Return the case name of ``llrr-simulate`` at the shipped config to ``suffix``."""
    return f'llrr-simulate .{suffix} {RATE:g} Hz, {shipped_label()} (shipped)'


def speed(quick: bool, repeats: int) -> dict[str, list[float]]:
    """Return the marginal x real time of each case over ``repeats`` interleaved rounds."""
    short, long = (1.0, 5.0) if quick else (2.0, 22.0)
    settings = load_plant([str(SHIPPED)])
    with tempfile.TemporaryDirectory() as folder:
        profile = Path(folder, 'pulses.csv')
        table = pulses(long)
        profile.write_text('time,hip,knee,ankle\n' + ''.join(
            f'{t!r},{v[0]!r},{v[1]!r},{v[2]!r}\n' for t, v in zip(table.times.tolist(),
                                                                  table.volts.tolist(),
                                                                  strict=True)))
        cases: dict[str, Callable[[float], object]] = {}
        for step in sorted({settings.integration_step, *STEPS}, reverse=True):
            shipped = ' (shipped)' if step == settings.integration_step else ''
            cases[f'simulate, {step * 1e3:g} ms{shipped}'] = (
                lambda d, s=step: simulate(settings.params, (8.0, -6.0, 3.0), d, RATE, s))
        formats = ['npz', 'parquet', 'csv'] if importlib.util.find_spec('pyarrow') else [
            'npz', 'csv']
        runs: dict[str, tuple[str, float, Path | None]] = {
            target_case(suffix): (suffix, RATE, None) for suffix in formats}
        runs[f'{target_case("npz")}, profile'] = ('npz', RATE, profile)
        runs[f'llrr-simulate .csv 100 Hz, {shipped_label()} (shipped)'] = ('csv', 100.0, None)
        for name, (suffix, rate, source) in runs.items():
            output = Path(folder, f'out.{suffix}')
            cases[name] = (lambda d, o=output, r=rate, p=source: checked(cli.main(
                cli_args(d, r, p, o))))
        for run in cases.values():  # compile or load every kernel first
            run(0.01)
        marginal: dict[str, list[float]] = {name: [] for name in cases}
        for _ in range(repeats):
            for name, run in cases.items():
                spent = []
                for duration in (short, long):
                    start = time.process_time()
                    run(duration)
                    spent.append(time.process_time() - start)
                marginal[name].append((long - short) / max(spent[1] - spent[0], 1e-9))
    return marginal


def print_speed(title: str, marginal: dict[str, list[float]]) -> None:
    """Print best and median marginal x real time per case, then the target line."""
    rounds = len(next(iter(marginal.values())))
    print(f'\n{title}: marginal x real time (CPU), best / median of {rounds}; hanging leg, '
          '(8, -6, 3) V')
    for name, values in marginal.items():
        print(f'  {name:50s} {max(values):7.0f} / {statistics.median(values):7.0f}')
    runs = marginal[target_case('npz')]
    got = statistics.median(runs)
    kernel = statistics.median(marginal[f'simulate, {shipped_label()} (shipped)'])
    verdict = 'met' if got >= TARGET else 'NOT met'
    print(f'  target: llrr-simulate on config/llrr.yaml >= {TARGET:g}x real time (.npz at '
          f'{RATE:g} Hz): median {got:.0f}x (best {max(runs):.0f}x), {verdict}; '
          f'{got / kernel:.2f}x the median of simulate at the shipped step')
    # CPU per simulated second beyond simulate's, per sample: what the CLI and its output add.
    added = {suffix: (1.0 / statistics.median(marginal[name]) - 1.0 / kernel) / RATE * 1e6
             for suffix in ('npz', 'parquet', 'csv')
             for name in [target_case(suffix)] if name in marginal}
    print('  added by llrr-simulate per 1 kHz sample (medians): '
          + ', '.join(f'.{suffix} {us:.2f} us' for suffix, us in added.items()))


def rest(params: PlantParams, seconds: float) -> None:
    """Print ns per step at rest after a pulse against rest from zero currents."""
    step = load_plant([str(SHIPPED)]).integration_step

    def settled() -> Simulator:
        sim = Simulator(params, step)
        sim.advance(PULSE, round(0.3 / step))
        sim.advance((0.0, 0.0, 0.0), round(3.0 / step))
        return sim

    posture = settled().sample().position
    joints = [dataclasses.replace(joint, initial_position=float(q))
              for joint, q in zip(params.joints, posture, strict=True)]
    still = dataclasses.replace(params, hip=joints[0], knee=joints[1], ankle=joints[2])
    n = round(seconds / step)

    def per_step(make: Callable[[], Simulator]) -> float:
        sim = make()
        start = time.process_time()
        sim.advance((0.0, 0.0, 0.0), n)
        return (time.process_time() - start) / n * 1e9

    pairs = [(per_step(settled), per_step(lambda: Simulator(still, step))) for _ in range(3)]
    after, baseline = min(p[0] for p in pairs), min(p[1] for p in pairs)
    print(f'\n{seconds:g} s at rest ({step * 1e3:g} ms step): after a pulse {after:.0f} ns per '
          f'step (currents {settled().sample().current.tolist()} A 3 s after it), from zero '
          f'currents {baseline:.0f} ns: ratio {after / baseline:.2f} (1.0: no subnormal '
          'arithmetic)')


def before_speed(source: Path, quick: bool, repeats: int) -> dict[str, list[float]]:
    """Run :func:`speed` in a subprocess importing ``llrr_sim`` from the tree ``source``."""
    path = os.pathsep.join(str(source / package) for package in ('llrr_sim', 'llrr_msgs_py'))
    command = [sys.executable, __file__, '--speed-only', '--repeats', str(repeats)]
    done = subprocess.run(command + (['--quick'] if quick else []), check=True, cwd=ROOT,
                          env=dict(os.environ, PYTHONPATH=path), capture_output=True, text=True)
    result: dict[str, list[float]] = json.loads(done.stdout.splitlines()[-1])
    return result


def main(argv: Sequence[str] | None = None) -> None:
    """Run the benchmark."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='shorter runs')
    parser.add_argument('--repeats', type=int, default=5, help='speed rounds (default 5)')
    parser.add_argument('--before', type=Path, metavar='SRC',
                        help='a source tree (holding llrr_sim/ and llrr_msgs_py/) to compare')
    parser.add_argument('--speed-only', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--no-accuracy', action='store_true', help='skip the accuracy table')
    args = parser.parse_args(argv)
    if args.speed_only:
        print(json.dumps(speed(args.quick, args.repeats)))
        return
    shipped = load_plant([str(SHIPPED)])
    print(f'config/llrr.yaml: integration_step {shipped.integration_step * 1e3:g} ms')
    if not args.no_accuracy:
        accuracy(args.quick)
    if args.before:
        # Alternate the two trees so that both see the same machine load.
        before: dict[str, list[float]] = {}
        after: dict[str, list[float]] = {}
        for _ in range(args.repeats):
            for name, values in before_speed(args.before.resolve(), args.quick, 1).items():
                before.setdefault(name, []).extend(values)
            for name, values in speed(args.quick, 1).items():
                after.setdefault(name, []).extend(values)
        print_speed(f'before ({args.before})', before)
        print_speed('this tree', after)
    else:
        print_speed('this tree', speed(args.quick, args.repeats))
    rest(shipped.params, 60.0 if args.quick else 300.0)


if __name__ == '__main__':
    main()
