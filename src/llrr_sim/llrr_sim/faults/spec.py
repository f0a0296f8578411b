"""Faults as users write them: kinds, their parameters, YAML files and ``--fault`` entries.

A fault is a mapping (a YAML file holds one, a list, or ``{faults: [...]}``)::

    - {kind: clonus, joint: knee, onset: 2.0, end: 6.0, amplitude: 4.0, frequency: 6.0}
    - {kind: power_loss, onset: 1.5, brake: [40.0, 20.0, 5.0]}

``kind`` and ``onset`` (s) are required; ``end`` (s) is optional (the fault lasts); ``joint``
is a joint name, or ``all``, or left out for the kinds that act on every joint. The values
are SI (rad, rad/s, V, N m, s, Hz), each kind's listed in :data:`KINDS`. On the command
line one entry reads ``kind,key=value,...`` (``clonus,joint=knee,onset=2,amplitude=4``).
Every mistake is one :class:`FaultError` line naming the fault and the key.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import yaml
from numpy.typing import NDArray

from llrr_sim.faults import kernels as k
from llrr_sim.model.params import JOINT_NAMES
from llrr_sim.schema import Rule
from llrr_sim.specfile import Checks

FloatArray = NDArray[np.float64]
#: The most faults one run may carry (the plant signature is a bit per row).
MAX_FAULTS: Final = 62


class FaultError(ValueError):
    """A fault is wrong; the one-line message names it and the key."""


_check: Final = Checks(FaultError)
_A_FAULT: Final = Rule('a mapping with kind and onset', lambda v: isinstance(v, Mapping))
_FAULTS: Final = Rule('a list of faults', lambda v: isinstance(v, list))


@dataclass(frozen=True)
class Value:
    """One parameter of a fault kind: name, unit, default (None: required), lower bound."""

    name: str
    unit: str
    default: float | None = None
    low: float = -math.inf
    high: float = math.inf
    #: Per joint (a number for all, or one per joint), like a brake's torque.
    per_joint: bool = False


@dataclass(frozen=True)
class Kind:
    """A fault kind: its group, where it acts, its parameters and what it models."""

    name: str
    group: str
    #: 'one' (a joint), 'all' (every joint, no joint given) or 'any' (a joint or all).
    joints: str
    values: tuple[Value, ...]
    models: str


_SEED = Value('seed', '', 0.0, 0.0, 2.0**53)
KINDS: Final = (
    Kind('encoder_frozen', 'sensor', 'one', (),
         'the joint encoder reads its value at onset; the velocity derived from it reads 0'),
    Kind('encoder_offset', 'sensor', 'any', (Value('offset', 'rad'),),
         'the position reading jumps by offset (a slipped coupling, a miscounted index)'),
    Kind('encoder_noise', 'sensor', 'any', (Value('sigma', 'rad', low=0.0), _SEED),
         'normal noise of standard deviation sigma on each position reading (seeded)'),
    Kind('states_lost', 'sensor', 'all', (),
         'no joint state arrives (a cable, a bus, a crashed driver); the controller keeps '
         'the last one it was given'),
    Kind('sensor_nan', 'sensor', 'any', (),
         'the position reading is NaN (a broken conversion)'),
    Kind('current_zero', 'sensor', 'any', (),
         'the motor current reading sticks at 0 A (a current sensor failed)'),
    Kind('open_circuit', 'actuator', 'any', (),
         'the motor circuit opens: no current, no torque, no back-EMF braking'),
    Kind('driver_stuck', 'actuator', 'any', (Value('voltage', 'V'),),
         'the driver applies voltage whatever it is commanded (clamped to the supply)'),
    Kind('supply_sag', 'actuator', 'all', (Value('voltage', 'V', low=0.0),),
         'the supply sags to voltage: every driver output is clamped to +-voltage'),
    Kind('power_loss', 'actuator', 'all',
         (Value('brake', 'N m', 0.0, 0.0, per_joint=True),),
         'every driver off (open circuit); holding brakes of torque brake (per joint, 0: '
         'none) engage as friction'),
    Kind('friction_jump', 'mechanics', 'any', (Value('torque', 'N m', low=0.0),),
         'static and Coulomb friction both rise by torque (a bearing seizing, debris)'),
    Kind('obstruction', 'mechanics', 'one',
         (Value('angle', 'rad'), Value('stiffness', 'N m/rad', low=0.0),
          Value('side', '', 1.0, -1.0, 1.0)),
         'a stiff spring -stiffness (q - angle) beyond angle, above it for side +1, below '
         'for -1 (a bed rail, a limb against furniture)'),
    Kind('command_delay', 'communication', 'any', (Value('delay', 's', low=0.0, high=10.0),),
         'each voltage command reaches the driver delay seconds late (0 V before the first)'),
    Kind('command_drop', 'communication', 'any',
         (Value('probability', '', low=0.0, high=1.0), _SEED),
         'each command is lost with probability p (seeded); the driver keeps the last'),
    Kind('spastic_catch', 'patient', 'one',
         (Value('threshold', 'rad/s', low=0.0), Value('gain', 'N m s/rad', low=0.0)),
         'velocity-triggered resistance gain (|qd| - threshold) against the motion above the '
         'threshold speed'),
    Kind('clonus', 'patient', 'one',
         (Value('amplitude', 'N m'), Value('frequency', 'Hz', 6.0, 0.0, 50.0)),
         'an oscillating torque amplitude sin(2 pi frequency (t - onset)), 5-8 Hz in '
         'patients'),
    Kind('sustained_resistance', 'patient', 'one', (Value('torque', 'N m', low=0.0),),
         'the patient resists the motion with torque, as dry friction: static and Coulomb '
         'friction both rise by torque while it lasts'),
    Kind('voluntary_push', 'patient', 'one', (Value('torque', 'N m'),),
         'the patient pushes with a constant torque (signed) from onset to end'),
)
KIND_NAMES: Final = tuple(kind.name for kind in KINDS)
_BY_NAME: Final = {kind.name: kind for kind in KINDS}
_COMMON: Final = ('kind', 'joint', 'onset', 'end')


@dataclass(frozen=True)
class Fault:
    """One validated fault: kind, joint index (``-1`` every joint), onset, end, values."""

    kind: str
    joint: int
    onset: float
    end: float
    values: tuple[float, ...]

    def shifted(self, seconds: float) -> Fault:
        """Return the fault ``seconds`` later (onset and end)."""
        return Fault(self.kind, self.joint, self.onset + seconds, self.end + seconds,
                     self.values)

    def describe(self) -> dict[str, Any]:
        """Return the fault as the mapping :func:`parse_fault` reads."""
        kind = _BY_NAME[self.kind]
        out: dict[str, Any] = {'kind': self.kind, 'onset': self.onset}
        if kind.joints != 'all':
            out['joint'] = 'all' if self.joint == k.ALL_JOINTS else JOINT_NAMES[self.joint]
        if math.isfinite(self.end):
            out['end'] = self.end
        index = 0
        for value in kind.values:
            width = 3 if value.per_joint else 1
            items = list(self.values[index:index + width])
            out[value.name] = items if value.per_joint else items[0]
            index += width
        return out


def _bounded(value: Any, spec: Value, key: str) -> float:
    number = _check.number(value, key)
    if not spec.low <= number <= spec.high:
        unit = f' {spec.unit}' if spec.unit else ''
        raise FaultError(f'{key}: {number:g}{unit} is outside [{spec.low:g}, {spec.high:g}]')
    return number


def _joint(kind: Kind, raw: Any, where: str) -> int:
    if kind.joints == 'all':
        if raw not in (None, 'all'):
            raise FaultError(f'{where}.joint: {kind.name} acts on every joint; leave joint out')
        return k.ALL_JOINTS
    if raw is None:
        raise FaultError(f'{where}.joint: required for {kind.name} '
                         f'({", ".join(JOINT_NAMES)}{" or all" if kind.joints == "any" else ""})')
    if raw == 'all' and kind.joints == 'any':
        return k.ALL_JOINTS
    if raw not in JOINT_NAMES:
        choices = ', '.join(JOINT_NAMES) + (', all' if kind.joints == 'any' else '')
        raise FaultError(f'{where}.joint: unknown joint {raw!r} (one of {choices})')
    return JOINT_NAMES.index(raw)


def parse_fault(raw: Any, where: str = 'fault') -> Fault:
    """Return the fault of one mapping (:mod:`this module's <llrr_sim.faults.spec>` layout).

    :raises FaultError: one line naming ``where`` and the key at fault.
    """
    _check.need(raw, where, _A_FAULT)
    name = raw.get('kind')
    if name not in _BY_NAME:
        close = difflib.get_close_matches(str(name), KIND_NAMES, n=1)
        hint = f'; did you mean {close[0]}?' if close else f' (kinds: {", ".join(KIND_NAMES)})'
        raise FaultError(f'{where}.kind: unknown fault kind {name!r}{hint}')
    kind = _BY_NAME[name]
    where = f'{where} ({name})'
    allowed = (*_COMMON, *(value.name for value in kind.values))
    for key in raw:
        if key not in allowed:
            raise FaultError(f'{where}.{key}: not a parameter of {name} '
                             f'(it takes {", ".join(allowed)})')
    if 'onset' not in raw:
        raise FaultError(f'{where}.onset: required (s)')
    onset = _check.number(raw['onset'], f'{where}.onset')
    if onset < 0.0:
        raise FaultError(f'{where}.onset: must be >= 0 s, got {onset:g}')
    end = math.inf if raw.get('end') is None else _check.number(raw['end'], f'{where}.end')
    if end <= onset:
        raise FaultError(f'{where}.end: must be after the onset ({onset:g} s), got {end:g}')
    values: list[float] = []
    for spec in kind.values:
        key = f'{where}.{spec.name}'
        given = raw.get(spec.name, spec.default)
        if given is None:
            raise FaultError(f'{key}: required ({spec.unit or "a number"})')
        if spec.per_joint:
            items = given if isinstance(given, list) else [given] * len(JOINT_NAMES)
            if len(items) != len(JOINT_NAMES):
                raise FaultError(f'{key}: give one number or {len(JOINT_NAMES)} '
                                 f'({", ".join(JOINT_NAMES)})')
            values.extend(_bounded(item, spec, key) for item in items)
        else:
            values.append(_bounded(given, spec, key))
    if len(values) > k.N_VALUES:
        raise AssertionError(f'{name} has more than {k.N_VALUES} values')
    return Fault(kind.name, _joint(kind, raw.get('joint'), where), onset, end, tuple(values))


def parse_faults(raw: Any, where: str = 'faults') -> tuple[Fault, ...]:
    """Return the faults of a list of mappings (or of one mapping).

    :raises FaultError: one line naming the entry and the key at fault.
    """
    items = [raw] if isinstance(raw, Mapping) else _check.need(raw, where, _FAULTS)
    if len(items) > MAX_FAULTS:
        raise FaultError(f'{where}: at most {MAX_FAULTS} faults in one run, got {len(items)}')
    return tuple(parse_fault(item, f'{where}[{n}]') for n, item in enumerate(items))


def load_faults(path: str | Path) -> tuple[Fault, ...]:
    """Read a fault file: one fault, a list, or a mapping with a ``faults`` list.

    :raises FaultError: one line naming the file and the entry at fault.
    """
    source = Path(path)
    raw = _check.read(source)
    if isinstance(raw, Mapping) and 'faults' in raw:
        raw = raw['faults']
    with _check.naming(source):
        return parse_faults(raw)


def parse_entry(text: str) -> Fault:
    """Return the fault of one command-line entry ``kind,key=value,...`` (values are YAML).

    An entry that starts with ``{`` is one YAML (or JSON) mapping, as in a fault file.

    :raises FaultError: one line naming the entry and the key at fault.
    """
    if text.lstrip().startswith('{'):
        try:
            return parse_fault(yaml.safe_load(text), '--fault')
        except yaml.YAMLError:
            raise FaultError(f'--fault {text}: not a YAML mapping') from None
    kind, *items = text.split(',')
    raw: dict[str, Any] = {'kind': kind.strip()}
    for item in items:
        key, sign, value = item.partition('=')
        if not sign or not key.strip():
            raise FaultError(f'--fault {text}: expected kind,key=value,..., got {item!r}')
        try:
            raw[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError:
            raise FaultError(f'--fault {text}: {key.strip()}: not a YAML value') from None
    return parse_fault(raw, '--fault')


def fault_table(faults: Sequence[Fault]) -> FloatArray:
    """Return the fault table (:mod:`llrr_sim.faults.kernels`) of ``faults``, fresh memory."""
    table = np.zeros((len(faults), k.N_COLUMNS))
    for row, fault in zip(table, faults, strict=True):
        row[k.KIND] = KIND_NAMES.index(fault.kind)
        row[k.JOINT] = fault.joint
        row[k.ONSET], row[k.END] = fault.onset, fault.end
        row[k.VALUE:k.VALUE + len(fault.values)] = fault.values
    return table


#: The table of a run without faults.
NO_FAULTS: Final = np.zeros((0, k.N_COLUMNS))
