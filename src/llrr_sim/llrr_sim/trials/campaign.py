"""A fault campaign: faults x onsets x exercises x patients, run on the trials engine.

Layout (docs/safety.md, "Fault campaign")::

    robot: [../llrr.yaml]                         # params files every run takes first
    exercises: [../cpm_knee.yaml, ../cpm_hip_knee.yaml]
    patients: [../patient_small.yaml, ../patient_median.yaml]
    set: {exercise.repetitions: 1}                # flat names, as llrr-exercise --set
    onsets: [3.0]                                 # s from the start of the run
    faults:                                       # as fault files, without an onset;
      - {kind: encoder_frozen, joint: knee}       # duration: s from the onset to the end
      - {kind: power_loss, brake: 40, duration: 2.0}
    sampling: {method: grid}                      # or lhs / sobol with runs and seed
    chunk_size: 8
    bars: {soft_range: 2 deg, over_cap: 0.1, drop: 5 deg, detection: 0.1}

A campaign is a kind of study: its four choices are sampled as a study's variables are
(:mod:`.sampling`; a grid takes every combination), :func:`~.engine.run_study` runs it in
chunks on Dask with :data:`CAMPAIGN_JOB`, and its results folder is a study's (:mod:`.store`:
Parquet chunks, resumable). Each run is one :func:`~llrr_sim.control.closed_loop.
run_exercise` with one fault, reduced by :func:`measure` to what the hazard analysis needs;
a run whose fault the monitor detected is run again with the monitor's rules opened
(:func:`unguarded`), to learn whether the fault would have led to a hazard undetected.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import json
import math
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import pyarrow as pa
from numba import njit
from numpy.typing import NDArray

from llrr_sim import loader
from llrr_sim.control.closed_loop import ExerciseRun, run_exercise
from llrr_sim.control.config import ControlConfig
from llrr_sim.control.safety import MotionRefused, soft_range
from llrr_sim.faults.spec import KINDS, Fault, FaultError, fault_table, parse_fault
from llrr_sim.loader import LOAD_ERRORS
from llrr_sim.model.dynamics import gravity_torques, links
from llrr_sim.model.packing import COULOMB, GEAR, GX, GY, GZ, KM, VISCOUS, joint_rows, pack
from llrr_sim.model.params import PlantParams
from llrr_sim.specfile import Checks, one_line
from llrr_sim.trials import sampling
from llrr_sim.trials.engine import Job
from llrr_sim.trials.motor_reach import NOT_BEYOND, reach
from llrr_sim.trials.sampling import Choice
from llrr_sim.trials.store import ResultStore

FloatArray = NDArray[np.float64]
Assignment = tuple[str, Any]

SECTIONS: Final = ('robot', 'exercises', 'patients', 'set', 'onsets', 'faults', 'sampling',
                   'chunk_size', 'bars')
#: The design's columns, in this order (each a choice).
DESIGN: Final = ('exercise', 'patient', 'fault', 'onset')
#: What happened to a run, worst first: the hazard matrix's columns.
OUTCOMES: Final = ('refused', 'hazard', 'hazard, no brake', 'hazard, beyond the motor',
                   'late detection', 'safe, detected', 'safe, undetected')
#: Final states: moving, held under power, at rest with the drivers giving nothing.
FINAL_STATES: Final = ('moving', 'held', 'at rest')
#: The fault kinds that take a motor's torque: without a brake the controller cannot hold
#: the leg through them (power_loss with a brake is held by the brake).
_UNPOWERING: Final = tuple(kind.name for kind in KINDS if kind.group == 'actuator')
#: Seconds at the end of a run over which its final state is judged (law.REST_TIME's 0.2 s).
_FINAL_WINDOW: Final = 0.2
#: A joint faster than this at the end of a run is still moving (rad/s, 1 deg/s).
_MOVING: Final = math.radians(1.0)
#: An angle within this of a hard stop counts as the stop hit (rad).
_AT_STOP: Final = 1e-6


class CampaignError(ValueError):
    """A campaign file is unreadable or wrong; the one-line message names the key."""


_check: Final = Checks(CampaignError)


@dataclass(frozen=True)
class Bars:
    """The single-fault safety bars of issue 23, part 4."""

    soft_range: float = math.radians(2.0)   # rad a joint may pass its soft range by
    over_cap: float = 0.1                   # share by which speed and torque may pass a cap
    drop: float = math.radians(5.0)         # rad the leg may drop after a stop
    detection: float = 0.1                  # s from first action to detection, if it matters


@dataclass(frozen=True)
class Campaign:
    """A validated campaign; ``bases`` holds each (exercise, patient) pair's flat values."""

    source: Path
    robot: tuple[Path, ...]
    exercises: tuple[Path, ...]
    patients: tuple[Path, ...]
    overrides: tuple[Assignment, ...]
    onsets: tuple[float, ...]
    faults: tuple[Fault, ...]          # onset 0; shifted to each run's onset
    labels: tuple[str, ...]            # one per fault, unique
    method: str
    runs: int
    seed: int
    chunk_size: int
    bars: Bars
    bases: tuple[tuple[Assignment, ...], ...]   # exercise-major

    @property
    def variables(self) -> tuple[Choice, ...]:
        """The four choices of the design, :data:`DESIGN` order."""
        return (Choice('exercise', tuple(p.stem for p in self.exercises)),
                Choice('patient', tuple(p.stem for p in self.patients)),
                Choice('fault', self.labels), Choice('onset', self.onsets))

    @property
    def names(self) -> tuple[str, ...]:
        """The design's column names."""
        return DESIGN

    @property
    def total_runs(self) -> int:
        """Rows of the design."""
        return self.runs

    @property
    def chunks(self) -> int:
        """Number of chunks of :attr:`chunk_size` runs."""
        return -(-self.runs // self.chunk_size)

    def unit_design(self) -> FloatArray:
        """Return the unit-hypercube design, one row per run."""
        levels = sampling.grid_levels(self.variables, 1)
        return sampling.unit_design(self.method, len(DESIGN), self.runs, self.seed,
                                    levels=levels)

    def inputs(self, unit: FloatArray) -> dict[str, NDArray[Any]]:
        """Return the design's columns at the unit rows ``unit``, by name."""
        return {v.name: v.values(unit[:, i]) for i, v in enumerate(self.variables)}

    def files(self, exercise: str, patient: str) -> list[Path]:
        """Return the params files of a run, in the order they are read."""
        return [*self.robot, self._exercise(exercise), self._patient(patient)]

    def fault(self, label: str, onset: float) -> Fault:
        """Return the fault ``label`` starting at ``onset``."""
        return self.faults[self.labels.index(label)].shifted(float(onset))

    def settings(self, exercise: str, patient: str) -> loader.ExerciseSettings:
        """Return the settings of a run (no file read: the flat values kept at load)."""
        index = (self.exercises.index(self._exercise(exercise)) * len(self.patients)
                 + self.patients.index(self._patient(patient)))
        return loader.load([], [*self.bases[index], *self.overrides])

    def fingerprint(self) -> str:
        """Return a hash of everything that decides the rows."""
        identity: dict[str, Any] = to_yaml(self)
        identity['file_hashes'] = [hashlib.sha256(path.read_bytes()).hexdigest()
                                   for path in (*self.robot, *self.exercises, *self.patients)]
        text = json.dumps(identity, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()

    def _exercise(self, stem: str) -> Path:
        return next(p for p in self.exercises if p.stem == stem)

    def _patient(self, stem: str) -> Path:
        return next(p for p in self.patients if p.stem == stem)


def to_yaml(campaign: Campaign) -> dict[str, Any]:
    """Return the campaign as the YAML mapping :func:`load_campaign` reads (absolute paths)."""
    faults = []
    for fault in campaign.faults:
        entry = fault.describe()
        del entry['onset']
        if math.isfinite(fault.end):
            entry['duration'] = entry.pop('end')
        faults.append(entry)
    method: dict[str, Any] = {'method': campaign.method}
    if campaign.method != 'grid':
        method.update(runs=campaign.runs, seed=campaign.seed)
    bars = campaign.bars
    return {'robot': [str(p) for p in campaign.robot],
            'exercises': [str(p) for p in campaign.exercises],
            'patients': [str(p) for p in campaign.patients],
            'set': dict(campaign.overrides), 'onsets': list(campaign.onsets),
            'faults': faults, 'sampling': method, 'chunk_size': campaign.chunk_size,
            'bars': {'soft_range': f'{math.degrees(bars.soft_range):.12g} deg',
                     'over_cap': bars.over_cap, 'drop': f'{math.degrees(bars.drop):.12g} deg',
                     'detection': bars.detection}}


def load_campaign(path: str | Path) -> Campaign:
    """Read and check the campaign file ``path``; every (exercise, patient) pair is loaded.

    :raises CampaignError: one line naming the file and the key at fault.
    """
    source = Path(path)
    raw = _check.read(source)
    with _check.naming(source):
        return _parse(source, raw)


def _parse(source: Path, raw: Any) -> Campaign:
    top = _check.mapping(raw, 'the campaign')
    _check.only(top, SECTIONS)
    robot = _files(source, top.get('robot', []), 'robot', empty=True)
    exercises = _files(source, top.get('exercises'), 'exercises')
    patients = _files(source, top.get('patients'), 'patients')
    overrides = tuple((_check.known(name, 'set', loader.known_names()), value)
                      for name, value in _check.mapping(top.get('set', {}), 'set').items())
    onsets = tuple(_check.number(value, 'onsets', low=0.0)
                   for value in _check.listed(top.get('onsets'), 'onsets'))
    if not onsets or len(set(onsets)) != len(onsets):
        raise CampaignError(f'onsets: needs distinct onsets (s), got {top.get("onsets")!r}')
    faults = tuple(_fault(entry, n) for n, entry in enumerate(_check.listed(top.get('faults'),
                                                                            'faults')))
    if not faults:
        raise CampaignError('faults: give at least one fault')
    labels = _labels(faults)
    spec = _check.mapping(top.get('sampling', {'method': 'grid'}), 'sampling')
    method, runs, seed = _sampling(spec, (len(exercises), len(patients), len(faults),
                                          len(onsets)))
    chunk_size = _check.count(top.get('chunk_size', 8), 'chunk_size')
    bars = _bars(_check.mapping(top.get('bars', {}), 'bars'))
    bases = []
    for exercise in exercises:
        for patient in patients:
            files = [*robot, exercise, patient]
            try:
                loader.load(files, overrides)
                bases.append(loader.known_values(files))
            except LOAD_ERRORS as error:
                raise CampaignError(f'{exercise.name} with {patient.name}: '
                                    f'{one_line(error)}') from None
    return Campaign(source=source, robot=robot, exercises=exercises, patients=patients,
                    overrides=overrides, onsets=onsets, faults=faults, labels=labels,
                    method=method, runs=runs, seed=seed, chunk_size=chunk_size, bars=bars,
                    bases=tuple(bases))


def _fault(raw: Any, n: int) -> Fault:
    where = f'faults[{n}]'
    entry = dict(_check.mapping(raw, where))
    if 'onset' in entry or 'end' in entry:
        raise CampaignError(f'{where}: give no onset or end; the onsets section times every '
                            'fault (duration: s from the onset to its end)')
    duration = entry.pop('duration', None)
    if duration is not None:
        entry['end'] = _check.number(duration, f'{where}.duration', low=0.0)
    try:
        return parse_fault({**entry, 'onset': 0.0}, where)
    except FaultError as error:
        raise CampaignError(str(error)) from None


def _labels(faults: Sequence[Fault]) -> tuple[str, ...]:
    """Return a unique label per fault: its kind, its joint if it has one, then a number."""
    labels: list[str] = []
    for fault in faults:
        joint = fault.describe().get('joint')
        label = f'{fault.kind} {joint}' if joint else fault.kind
        same = sum(1 for other in labels if other.split(' #')[0] == label)
        labels.append(f'{label} #{same + 1}' if same else label)
    return tuple(labels)


def _sampling(spec: Mapping[str, Any], levels: tuple[int, ...]) -> tuple[str, int, int]:
    _check.only(spec, ('method', 'runs', 'seed'), 'sampling')
    method = spec.get('method', 'grid')
    if method not in ('grid', 'lhs', 'sobol'):
        raise CampaignError(f'sampling.method: {method!r} is not one of grid, lhs, sobol')
    seed = _check.count(spec.get('seed', 0), 'sampling.seed', minimum=0)
    if method == 'grid':
        size = math.prod(levels)
        if spec.get('runs', size) != size:
            raise CampaignError(f'sampling.runs: this grid has {size} runs, not '
                                f'{spec["runs"]!r} (leave runs out)')
        return method, size, seed
    runs = _check.count(spec.get('runs'), 'sampling.runs')
    if method == 'sobol' and runs & (runs - 1):
        raise CampaignError(f"sampling.runs: a Sobol' design needs a power of 2, got {runs}")
    return method, runs, seed


def _bars(spec: Mapping[str, Any]) -> Bars:
    _check.only(spec, sorted(f.name for f in dataclasses.fields(Bars)), 'bars')
    values: dict[str, float] = {}
    for key, value in spec.items():
        angle = key in ('soft_range', 'drop')
        values[key] = (_angle(value, f'bars.{key}') if angle
                       else _check.number(value, f'bars.{key}', low=0.0))
    return Bars(**values)


def _angle(value: Any, key: str) -> float:
    """Return an angle in rad from a number (rad) or a text ``'2 deg'``."""
    if isinstance(value, str) and value.strip().endswith('deg'):
        return math.radians(_check.number(_float_text(value.strip()[:-3], key), key, low=0.0))
    return _check.number(value, key, low=0.0)


def _float_text(text: str, key: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise CampaignError(f'{key}: needs an angle (rad, or "2 deg"), got {text!r}') from None


def _files(source: Path, value: Any, key: str, *, empty: bool = False) -> tuple[Path, ...]:
    items = _check.listed(value, key)
    if not items and not empty:
        raise CampaignError(f'{key}: give at least one params file')
    paths = []
    for item in items:
        path = _check.path(source, item, key)
        if not path.is_file():
            raise CampaignError(f'{key}: {item}: no such file')
        paths.append(path)
    if len({p.stem for p in paths}) != len(paths):
        raise CampaignError(f'{key}: two files with the same name; rename one')
    return tuple(paths)


# --- one run ---------------------------------------------------------------------------

#: The row of one run beside its design columns: name -> Arrow type (SI units: rad, rad/s,
#: N m, s; ``latency`` NaN when undetected, ``acted_after`` when the fault never acted,
#: ``action_latency`` when either).
ROW: Final = {
    'kind': pa.string(), 'joint': pa.string(), 'refused': pa.string(),
    'detected': pa.bool_(), 'latency': pa.float64(), 'acted_after': pa.float64(),
    'action_latency': pa.float64(), 'detected_by': pa.string(),
    'alarm_before_onset': pa.bool_(), 'events': pa.string(), 'stop_category': pa.int64(),
    'beyond_soft': pa.float64(), 'beyond_hard': pa.float64(), 'hard_stop_hit': pa.bool_(),
    'peak_speed': pa.float64(), 'speed_ratio': pa.float64(),
    'peak_interaction': pa.float64(), 'interaction_ratio': pa.float64(),
    'drop': pa.float64(), 'final_state': pa.string(), 'hazards': pa.string(),
    'hazard_after': pa.float64(), 'hazard': pa.bool_(), 'no_brake': pa.bool_(),
    'beyond_motor': pa.string(), 'torque_needed': pa.float64(),
    'torque_available': pa.float64(),
    'unguarded_hazards': pa.string(), 'unguarded_hazard_after': pa.float64(),
    'needs_detection': pa.bool_(), 'outcome': pa.string(), 'duration': pa.float64(),
    'simulated': pa.float64(),
}


def schema() -> pa.Schema:
    """Return the Parquet schema of a campaign's rows."""
    return pa.schema([('run', pa.int64()), ('seed', pa.int64()),
                      *[(name, pa.float64() if name == 'onset' else pa.string())
                        for name in DESIGN], *ROW.items()])


@njit(cache=True)
def gravity_rows(position: FloatArray, joints: FloatArray, plant: FloatArray) -> FloatArray:
    """Return the gravity torque ``G(q)`` (N m) of each row of ``position`` (N, 3)."""
    out = np.empty_like(position)
    chain = links(joint_rows(joints))
    gravity = (plant[GX], plant[GY], plant[GZ])
    for k in range(position.shape[0]):
        out[k] = gravity_torques((position[k, 0], position[k, 1], position[k, 2]), chain,
                                 gravity)
    return out


@njit(cache=True, inline='always')
def _larger(a: float, b: float) -> float:
    # numpy's maximum, bit for bit (of two zeros, the first).
    return a if a >= b else b


@njit(cache=True)
def _row_series(position: FloatArray, velocity: FloatArray, current: FloatArray,
                joints: FloatArray, plant: FloatArray, ramp: float, hard: FloatArray,
                soft: FloatArray, caps: FloatArray
                ) -> tuple[FloatArray, FloatArray, FloatArray]:
    # One pass over the rows: G(q) (N, 3), the interaction torque (N, 3) and, per row, the
    # worst joint's excess beyond the hard stops and the soft range, its speed and its
    # interaction torque over the cap (4, N), joint by joint as np.max(..., axis=1) takes it.
    n = position.shape[0]
    gravity, torque, series = np.empty((n, 3)), np.empty((n, 3)), np.empty((4, n))
    chain = links(joint_rows(joints))
    pull = (plant[GX], plant[GY], plant[GZ])
    for k in range(n):
        g = gravity_torques((position[k, 0], position[k, 1], position[k, 2]), chain, pull)
        for j in range(3):
            q, qd = position[k, j], velocity[k, j]
            friction = (min(max(qd / ramp, -1.0), 1.0) * joints[j, COULOMB]
                        + joints[j, VISCOUS] * qd)
            gravity[k, j] = g[j]
            torque[k, j] = joints[j, GEAR] * joints[j, KM] * current[k, j] - g[j] - friction
            values = (_larger(hard[j, 0] - q, q - hard[j, 1]),
                      _larger(soft[j, 0] - q, q - soft[j, 1]), abs(qd),
                      abs(torque[k, j]) / caps[j])
            for m in range(4):
                series[m, k] = values[m] if j == 0 else _larger(series[m, k], values[m])
    return gravity, torque, series


def interaction_torques(position: FloatArray, velocity: FloatArray, current: FloatArray,
                        joints: FloatArray, plant: FloatArray, ramp: float) -> FloatArray:
    """Return the torque between robot and leg per row and joint (N m), quasi-static.

    The motor's torque at the joint beyond what the leg's gravity and the joint's friction
    take, ``Kg Km i - G(q) - F(qd)``: the monitor's estimate (``docs/safety.md``), here of
    the plant's true state and its true model.
    """
    nowhere, free = np.zeros((3, 2)), np.ones(3)
    return _row_series(position, velocity, current, joints, plant, ramp, nowhere, nowhere,
                       free)[1]


@functools.lru_cache(maxsize=16)  # a chunk asks for its few pairs' again and again
def unguarded(config: ControlConfig) -> ControlConfig:
    """Return ``config`` with every rule of the monitor opened: nothing fires.

    The controller then tracks on whatever it is given, as if the monitor were absent: the
    run shows whether a fault, undetected, would lead to a hazard.
    """
    wide, far = 1e9, (1e9, 1e9, 1e9)
    safety = dataclasses.replace(
        config.safety, rom_margin=0.0, max_speed=wide, max_tracking_error=wide,
        max_current=wide, sensor_timeout=wide, max_interaction_torque=far,
        max_unexpected_torque=far,
        plausibility_angle=wide, max_current_error=wide, hold_speed=wide, rated_current=far)
    return dataclasses.replace(config, safety=safety)


@dataclass(frozen=True)
class Measure:
    """What one run did against the bars (:data:`ROW`'s quantities)."""

    detected: bool
    latency: float           # s from the onset to the first safety event at or after it
    acted_after: float       # s from the onset to the fault's first action (NaN: never)
    action_latency: float    # s from the first action to that event (the bar's latency)
    detected_by: str
    alarm_before_onset: bool
    events: str
    stop_category: int
    beyond_soft: float
    beyond_hard: float
    hard_stop_hit: bool
    peak_speed: float
    speed_ratio: float
    peak_interaction: float
    interaction_ratio: float
    drop: float
    final_state: str
    hazards: tuple[str, ...]
    hazard_after: float      # s from the onset to the first bar broken (NaN: none)
    beyond_motor: str        # the joint that broke it with its command saturated ('' none)
    torque_needed: float     # N m that joint needed to hold the leg there (NaN: not beyond)
    torque_available: float  # N m its motor gives at stall (NaN: not beyond)
    duration: float


def measure(run: ExerciseRun, fault: Fault, plant: PlantParams, config: ControlConfig,
            bars: Bars) -> Measure:
    """Reduce ``run`` (fault ``fault`` injected) to its detection, excursions and hazards.

    Angles beyond a range are per joint beyond its nearer limit, the worst joint's (0
    inside); the drop is the largest angle a joint moves the way gravity pulls it (at the
    posture it should hold), from
    where it was when the controller stopped to the end, or, if it never stopped, from its
    commanded path after the onset (less the tracking error at the onset).
    """
    safety = config.safety
    after = [event for event in run.events if event.time >= fault.onset - 1e-9]
    first = after[0] if after else None
    hard = np.array([(j.position_min, j.position_max) for j in plant.joints])
    soft = soft_range(plant, safety)
    q = run.position
    joints, table = pack(plant)
    caps = np.array(safety.max_interaction_torque)
    # The measures' main cost, G(q) at every row, in one compiled pass with the worst
    # joint's value per row of each quantity a bar is about.
    gravity, torque, per_row = _row_series(q, run.velocity, run.current, joints, table,
                                           config.controller.friction_velocity, hard, soft,
                                           caps)
    # Stopped: from the posture at the stop. Not stopped: from the commanded path, offset
    # by the tracking error at the onset (a friction dead band is no drop).
    since = run.fault.time if run.fault is not None else fault.onset
    start = min(int(np.searchsorted(run.time, since - 1e-9)), len(run.time) - 1)
    base = (q[start:start + 1] if run.fault is not None
            else run.reference[start:] + (q[start] - run.reference[start]))
    # Gravity's pull where the leg should be (past the hanging posture it pulls back): at
    # the stop's posture, or along the path (within the tracking bound of the leg's).
    pull = -np.sign(gravity_rows(base, joints, table) if run.fault is not None
                    else gravity[start:])
    drop = _drops(q, start, base, pull)
    series = {'hard_stop': per_row[0], 'soft_range': per_row[1], 'speed': per_row[2],
              'interaction_torque': per_row[3], 'drop': drop}
    limits = {'hard_stop': -_AT_STOP, 'soft_range': bars.soft_range,
              'speed': (1.0 + bars.over_cap) * safety.max_speed,
              'interaction_torque': 1.0 + bars.over_cap, 'drop': bars.drop}
    broken = {name: values > limits[name] - (name == 'hard_stop') * 1e-12
              for name, values in series.items()}
    hazards = tuple(name for name, rows in broken.items() if rows.any())
    every = np.logical_or.reduce(list(broken.values()))
    tail = run.time >= run.time[-1] - _FINAL_WINDOW
    if np.max(np.abs(run.velocity[tail])) > _MOVING:
        final = 'moving'
    else:
        final = 'held' if np.any(run.voltage[-1] != 0.0) else 'at rest'
    stop = -1
    if run.fault is not None:
        stop = int(run.fault.value) if run.fault.kind == 'emergency_stop' else 2
    peak = {name: float(np.max(values)) for name, values in series.items()}
    motor = NOT_BEYOND
    if hazards:
        breach = int(np.argmax(every))
        first_bar = next(name for name, rows in broken.items() if rows[breach])
        b = max(breach - start, 0) if len(base) > 1 else 0  # base's row of the breach
        worst = _joint_values(first_bar, breach, q, run.velocity, torque, caps, hard, soft,
                              base[b], pull[b])
        motor = reach(run.time, q, run.voltage, breach, int(np.argmax(worst)), joints, table,
                      fault_table((fault,)))
    acted = run.fault_acted  # NaN if it never acted: then no latency from it either
    return Measure(
        detected=first is not None, latency=first.time - fault.onset if first else math.nan,
        acted_after=acted - fault.onset,
        action_latency=first.time - acted if first else math.nan,
        detected_by=first.kind if first else '',
        alarm_before_onset=len(after) < len(run.events),
        events=','.join(f'{e.kind}@{e.time:.3f}' for e in run.events), stop_category=stop,
        beyond_soft=max(0.0, peak['soft_range']), beyond_hard=max(0.0, peak['hard_stop']),
        hard_stop_hit=bool(broken['hard_stop'].any()), peak_speed=peak['speed'],
        speed_ratio=peak['speed'] / safety.max_speed,
        peak_interaction=float(np.max(np.abs(torque))),
        interaction_ratio=peak['interaction_torque'], drop=peak['drop'], final_state=final,
        hazards=hazards,
        hazard_after=(float(run.time[np.argmax(every)]) - fault.onset if every.any()
                      else math.nan),
        beyond_motor=motor.joint, torque_needed=motor.needed,
        torque_available=motor.available, duration=float(run.time[-1]))


def _joint_values(bar: str, k: int, q: FloatArray, qd: FloatArray, torque: FloatArray,
                  caps: FloatArray, hard: FloatArray, soft: FloatArray, base: FloatArray,
                  pull: FloatArray) -> FloatArray:
    # Per joint at row k, the quantity of ``bar`` that _row_series and _drops give the
    # worst of: which joint broke it.
    if bar in ('hard_stop', 'soft_range'):
        limits = hard if bar == 'hard_stop' else soft
        values = np.maximum(limits[:, 0] - q[k], q[k] - limits[:, 1])
    elif bar == 'speed':
        values = np.abs(qd[k])
    elif bar == 'interaction_torque':
        values = np.abs(torque[k]) / caps
    else:
        values = (q[k] - base) * pull
    return np.asarray(values, dtype=np.float64)


@njit(cache=True)
def _drops(position: FloatArray, start: int, base: FloatArray, pull: FloatArray
           ) -> FloatArray:
    # Per row, the worst joint's (q - base) pull from row ``start`` on (0 before it); one
    # row of ``base`` and ``pull`` holds for all, else row k - start is row k's.
    drop = np.zeros(position.shape[0])
    for k in range(start, position.shape[0]):
        b = k - start if base.shape[0] > 1 else 0
        for j in range(3):
            value = (position[k, j] - base[b, j]) * pull[b, j]
            drop[k] = value if j == 0 else _larger(drop[k], value)
    return drop


def no_brake(fault: Fault) -> bool:
    """Whether ``fault`` takes a motor's torque with no brake to hold the leg instead."""
    if fault.kind == 'power_loss':
        return not any(fault.values)
    return fault.kind in _UNPOWERING


def outcome(hazards: Sequence[str], fault: Fault, detected: bool, action_latency: float,
            needs_detection: bool, bars: Bars, beyond_motor: str = '') -> str:
    """Return the run's :data:`OUTCOMES` entry (refusals are the caller's).

    A hazard is the robot's, not the controller's, when the fault took the motor's torque
    with no brake, or when the joint broke its bar with its command at the supply limit
    (``beyond_motor`` names the joint: :mod:`.motor_reach`). The detection bar counts from
    the fault's first action (``action_latency``), not its onset: nothing can see a fault
    before it changes anything. (A stop before the fault acted, a negative latency, is in
    time.)
    """
    if hazards:
        if no_brake(fault):
            return 'hazard, no brake'
        return 'hazard, beyond the motor' if beyond_motor else 'hazard'
    if needs_detection and not (detected and action_latency <= bars.detection + 1e-9):
        return 'late detection'
    return 'safe, detected' if detected else 'safe, undetected'


def run_case(campaign: Campaign, exercise: str, patient: str, label: str, onset: float,
             settings: loader.ExerciseSettings | None = None) -> dict[str, Any]:
    """Run one case of ``campaign``; return its :data:`ROW` values.

    :param settings: the pair's settings if the caller has them (else they are loaded).
    """
    fault = campaign.fault(label, onset)
    row: dict[str, Any] = {'kind': fault.kind,
                           'joint': str(fault.describe().get('joint', 'all')),
                           'refused': '', 'no_brake': no_brake(fault)}
    try:
        settings = settings or campaign.settings(exercise, patient)
        plant, step = settings.plant.params, settings.plant.integration_step
        run = run_exercise(plant, settings.control, step, faults=(fault,))
    except (MotionRefused, *LOAD_ERRORS) as refusal:
        return {**row, 'refused': one_line(refusal), 'outcome': 'refused',
                'simulated': 0.0}
    found = measure(run, fault, plant, settings.control, campaign.bars)
    simulated = found.duration
    would = found
    if found.detected:  # undetected, the run was already its own unguarded run
        control = unguarded(settings.control)
        blind = run_exercise(plant, control, step, faults=(fault,))
        would = measure(blind, fault, plant, settings.control, campaign.bars)
        simulated += float(blind.time[-1])
    values = {f.name: getattr(found, f.name) for f in dataclasses.fields(found)}
    values['hazards'] = ','.join(found.hazards)
    return {**row, **values, 'hazard': bool(found.hazards),
            'unguarded_hazards': ','.join(would.hazards),
            'needs_detection': bool(would.hazards),
            'unguarded_hazard_after': would.hazard_after,
            'outcome': outcome(found.hazards, fault, found.detected, found.action_latency,
                               bool(would.hazards), campaign.bars, found.beyond_motor),
            'simulated': simulated}


def run_chunk(campaign: Campaign, inputs: Mapping[str, NDArray[Any]]) -> list[dict[str, Any]]:
    """Run one chunk of ``campaign``: the cases whose design values are ``inputs``."""
    pairs = [(str(e), str(p)) for e, p in zip(inputs['exercise'], inputs['patient'],
                                              strict=True)]
    loaded: dict[tuple[str, str], loader.ExerciseSettings] = {}
    for pair in dict.fromkeys(pairs):  # each pair's settings once (a load takes 25 ms)
        with contextlib.suppress(*LOAD_ERRORS):
            loaded[pair] = campaign.settings(*pair)
    return [run_case(campaign, *pair, str(label), float(onset), loaded.get(pair))
            for pair, label, onset in zip(pairs, inputs['fault'], inputs['onset'], strict=True)]


def chunk_table(campaign: Campaign, runs: NDArray[np.int64], seeds: NDArray[np.int64],
                inputs: Mapping[str, NDArray[Any]], rows: Sequence[Mapping[str, Any]]
                ) -> pa.Table:
    """Return the rows of one chunk as a table of :func:`schema`."""
    columns: dict[str, Any] = {'run': runs, 'seed': seeds,
                               **{name: list(inputs[name]) for name in DESIGN}}
    for name, kind in ROW.items():
        missing = math.nan if kind == pa.float64() else (-1 if kind == pa.int64() else None)
        default = {pa.bool_(): False, pa.string(): ''}.get(kind, missing)
        columns[name] = [row.get(name, default) for row in rows]
    return pa.table(columns, schema=schema())


def open_store(folder: Path, campaign: Campaign) -> ResultStore:
    """Return the results folder of ``campaign`` (a study's, with the campaign's rows)."""
    return ResultStore(folder, campaign, columns=schema(), description=to_yaml(campaign))


def replay_command(campaign: Campaign, row: Mapping[str, Any]) -> str:
    """Return the ``llrr-exercise`` command that runs the campaign's run ``row`` alone."""
    words = ['llrr-exercise', '--params',
             *[str(p) for p in campaign.files(str(row['exercise']), str(row['patient']))]]
    for name, value in campaign.overrides:
        words += ['--set', f'{name}={json.dumps(value)}']
    fault = campaign.fault(str(row['fault']), float(row['onset']))
    words += ['--fault', json.dumps(fault.describe())]
    return shlex.join(words)


#: What the engine runs per chunk of a campaign (:func:`~.engine.run_study`'s ``job``).
CAMPAIGN_JOB: Final = Job(run=run_chunk, table=chunk_table, store=open_store)
