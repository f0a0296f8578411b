"""A study from one YAML file: what is fixed, what varies, how it is sampled.

Layout (docs/trials.md)::

    fixed:
      params: [../llrr.yaml, ../cpm_knee.yaml]   # relative to this file's folder
      set: {exercise.repetitions: 1}             # flat names, as llrr-exercise --set
    varied:
      patient.height: {distribution: uniform, low: 1.5, high: 1.95}
      patient.body_mass: {distribution: normal, mean: 78, sd: 12, low: 45, high: 130}
      patient.sex: [female, male]                # a choice, equally likely
    sampling: {method: lhs, runs: 64, seed: 1}   # grid (levels: N) | lhs | sobol | saltelli
    chunk_size: 16                               # runs per task and per Parquet file
    report: {rms_bar: 1 deg}                     # read by llrr trial report (report_section.py)
    faults:                                      # injected into every run (docs/safety.md)
      - {kind: clonus, joint: knee, onset: 2.0, amplitude: 3.0, frequency: 6.0}

:func:`load_study` checks everything before any run: a wrong key or value is one
:class:`SpecError` line naming it.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from llrr_sim import loader
from llrr_sim.faults.spec import Fault, FaultError, parse_faults
from llrr_sim.loader import LOAD_ERRORS, ExerciseSettings
from llrr_sim.specfile import Checks, one_line
from llrr_sim.trials import sampling
from llrr_sim.trials.report_section import ReportSectionError, check_report
from llrr_sim.trials.sampling import Choice, Distribution, FloatArray, Variable

SECTIONS: Final = ('fixed', 'varied', 'sampling', 'chunk_size', 'report', 'faults')
_SHAPES: Final = {'uniform': ('low', 'high'), 'normal': ('mean', 'sd'),
                  'lognormal': ('median', 'sigma')}
Assignment = tuple[str, Any]


class SpecError(ValueError):
    """A study file is unreadable or wrong; the one-line message names the key."""


_check: Final = Checks(SpecError)


@dataclass(frozen=True)
class Study:
    """A validated study; ``base`` holds the fixed files' flat values (plant and control)."""

    source: Path
    fixed: tuple[Path, ...]
    overrides: tuple[Assignment, ...]
    variables: tuple[Variable, ...]
    method: str
    runs: int
    seed: int
    levels: int
    chunk_size: int
    report: Mapping[str, Any] = field(default_factory=dict)
    base: tuple[Assignment, ...] = ()
    faults: tuple[Fault, ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        """The varied flat names, in design-column order."""
        return tuple(v.name for v in self.variables)

    @property
    def total_runs(self) -> int:
        """Rows of the design (saltelli: ``runs (D + 2)``)."""
        return sampling.design_runs(self.method, len(self.variables), self.runs)

    @property
    def chunks(self) -> int:
        """Number of chunks of :attr:`chunk_size` runs (the last one may be shorter)."""
        return -(-self.total_runs // self.chunk_size)

    def unit_design(self) -> FloatArray:
        """Return the unit-hypercube design, one row per run."""
        levels = sampling.grid_levels(self.variables, self.levels)
        return sampling.unit_design(self.method, len(self.variables), self.runs, self.seed,
                                    levels=levels)

    def inputs(self, unit: FloatArray) -> dict[str, NDArray[Any]]:
        """Return the varied columns at the unit rows ``unit``, by flat name."""
        return {v.name: v.values(unit[:, i]) for i, v in enumerate(self.variables)}

    def assignments(self, inputs: Mapping[str, Any]) -> list[Assignment]:
        """Return the ``--set`` assignments of one run: the fixed set, then its inputs."""
        varied = [(v.name, v.override(inputs[v.name])) for v in self.variables]
        return [*self.overrides, *varied]

    def settings(self, inputs: Mapping[str, Any]) -> ExerciseSettings:
        """Return the settings of the run with varied values ``inputs`` (no file read)."""
        return loader.load([], [*self.base, *self.assignments(inputs)])

    def fingerprint(self) -> str:
        """Return a hash of everything that decides the rows (not the ``report`` section)."""
        identity = {key: value for key, value in to_yaml(self).items() if key != 'report'}
        identity['file_hashes'] = [hashlib.sha256(path.read_bytes()).hexdigest()
                                   for path in self.fixed]
        text = json.dumps(identity, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()


def to_yaml(study: Study) -> dict[str, Any]:
    """Return the study as the YAML mapping :func:`load_study` reads (absolute file paths)."""
    varied: dict[str, Any] = {}
    for v in study.variables:
        if isinstance(v, Choice):
            varied[v.name] = list(v.options)
            continue
        first, second = _SHAPES[v.family]
        varied[v.name] = {'distribution': v.family, first: v.shape[0], second: v.shape[1],
                          **{k: b for k, b in (('low', v.low), ('high', v.high))
                             if b is not None}}
    method = {'method': study.method, 'runs': study.runs, 'seed': study.seed}
    if study.method == 'grid':
        method['levels'] = study.levels
    out = {'fixed': {'params': [str(path) for path in study.fixed],
                     'set': dict(study.overrides)},
           'varied': varied, 'sampling': method, 'chunk_size': study.chunk_size,
           'report': dict(study.report)}
    if study.faults:  # only then: the fingerprints of studies without faults stay
        out['faults'] = [fault.describe() for fault in study.faults]
    return out


def load_study(path: str | Path) -> Study:
    """Read and check the study file ``path``; every design value is tried once.

    :raises SpecError: one line naming the file and the key at fault.
    """
    source = Path(path)
    raw = _check.read(source)
    with _check.naming(source):
        study = _parse(source, raw)
        _try_extremes(study)
    return study


def _parse(source: Path, raw: Any) -> Study:
    top = _check.mapping(raw, 'the study')
    _check.only(top, SECTIONS)
    fixed = _check.mapping(top.get('fixed', {}), 'fixed')
    _check.only(fixed, ('params', 'set'), 'fixed')
    files = tuple(_check.path(source, item, 'fixed.params')
                  for item in _check.listed(fixed.get('params', []), 'fixed.params'))
    known = loader.known_names()
    overrides = tuple((_check.known(name, 'fixed.set', known), value) for name, value
                      in _check.mapping(fixed.get('set', {}), 'fixed.set').items())
    varied = _check.mapping(top.get('varied'), 'varied')
    if not varied:
        raise SpecError('varied: give at least one parameter to vary')
    variables = tuple(_variable(_check.known(name, 'varied', known), spec)
                      for name, spec in varied.items())
    for name, _ in overrides:
        if name in varied:
            raise SpecError(f'varied.{name}: also fixed in fixed.set; keep one')
    method, runs, seed, levels = _sampling(_check.mapping(top.get('sampling'), 'sampling'),
                                           variables)
    chunk_size = _check.count(top.get('chunk_size', 16), 'chunk_size')
    report = _check.mapping(top.get('report', {}), 'report')
    try:
        check_report(report, variables)
    except ReportSectionError as error:
        raise SpecError(str(error)) from None
    try:
        faults = parse_faults(top.get('faults', []))
    except FaultError as error:
        raise SpecError(str(error)) from None
    base = _base(files, overrides)
    return Study(source=source, fixed=files, overrides=overrides, variables=variables,
                 method=method, runs=runs, seed=seed, levels=levels, chunk_size=chunk_size,
                 report=report, base=base, faults=faults)


def _base(files: Sequence[Path], overrides: Sequence[Assignment]) -> tuple[Assignment, ...]:
    """Check the fixed part as llrr-exercise would; return the files' known flat values."""
    try:
        loader.load(files, overrides)
        return loader.known_values(files)
    except LOAD_ERRORS as error:
        raise SpecError(f'fixed: {one_line(error)}') from None


def _try_extremes(study: Study) -> None:
    """Build the settings at each choice's every value, each distribution's two extremes."""
    inputs = study.inputs(study.unit_design())
    first = {name: column[0] for name, column in inputs.items()}
    for variable in study.variables:
        column = inputs[variable.name]
        values = (set(column.tolist()) if isinstance(variable, Choice)
                  else {float(np.min(column)), float(np.max(column))})
        for value in values:
            try:
                study.settings({**first, variable.name: value})
            except LOAD_ERRORS as error:
                raise SpecError(f'varied.{variable.name}: the design reaches {value!r}, '
                                f'which is invalid: {one_line(error)}') from None


def _variable(name: str, spec: Any) -> Variable:
    key = f'varied.{name}'
    if isinstance(spec, list):
        return _choice(name, spec, key)
    spec = _check.mapping(spec, key)
    family = spec.get('distribution')
    if family == 'choice':
        _check.only(spec, ('distribution', 'values'), key)
        return _choice(name, spec.get('values'), f'{key}.values')
    if family not in _SHAPES:
        raise SpecError(f'{key}.distribution: {family!r} is not one of '
                        f'{", ".join([*_SHAPES, "choice"])} (or give a list of values)')
    first, second = _SHAPES[family]
    if family == 'uniform':
        _check.only(spec, ('distribution', first, second), key)
    else:
        _check.only(spec, ('distribution', first, second, 'low', 'high'), key)
    shape = (_check.number(spec.get(first), f'{key}.{first}'),
             _check.number(spec.get(second), f'{key}.{second}'))
    low, high = (None if spec.get(k) is None else _check.number(spec[k], f'{key}.{k}')
                 for k in ('low', 'high'))
    if family == 'uniform':
        if not shape[0] < shape[1]:
            raise SpecError(f'{key}: needs low < high, got {shape[0]:g} and {shape[1]:g}')
        return Distribution(name, family, shape)
    if shape[1] <= 0 or (family == 'lognormal' and shape[0] <= 0):
        raise SpecError(f'{key}: {second}{f" and {first}" if family == "lognormal" else ""} '
                        'must be > 0')
    if low is not None and high is not None and not low < high:
        raise SpecError(f'{key}: needs low < high, got {low:g} and {high:g}')
    return Distribution(name, family, shape, low, high)


def _choice(name: str, values: Any, key: str) -> Choice:
    options = _check.listed(values, key)
    texts = all(isinstance(v, str) for v in options)
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in options)
    if not options or not (texts or numbers):
        raise SpecError(f'{key}: needs a list of numbers or of strings, got {values!r}')
    if len(set(options)) != len(options):
        raise SpecError(f'{key}: a value is listed twice in {options!r}')
    return Choice(name, tuple(options))


def _sampling(spec: Mapping[str, Any], variables: Sequence[Variable]
              ) -> tuple[str, int, int, int]:
    _check.only(spec, ('method', 'runs', 'seed', 'levels'), 'sampling')
    method = spec.get('method')
    if method not in sampling.METHODS:
        raise SpecError(f'sampling.method: {method!r} is not one of '
                        f'{", ".join(sampling.METHODS)}')
    seed = _check.count(spec.get('seed', 0), 'sampling.seed', minimum=0)
    levels = _check.count(spec.get('levels', 1), 'sampling.levels')
    if method == 'grid':
        size = math.prod(sampling.grid_levels(variables, levels))
        if any(isinstance(v, Distribution) for v in variables) and 'levels' not in spec:
            raise SpecError('sampling.levels: a grid needs the number of levels of its '
                            'distributions (choices take each of their values)')
        if spec.get('runs', size) != size:
            raise SpecError(f'sampling.runs: this grid has {size} runs, not {spec["runs"]!r} '
                            '(leave runs out)')
        return method, size, seed, levels
    if 'levels' in spec:
        raise SpecError(f'sampling.levels: only for method grid, not {method}')
    runs = _check.count(spec.get('runs'), 'sampling.runs')
    if method in ('sobol', 'saltelli') and runs & (runs - 1):
        low = 1 << (runs.bit_length() - 1)
        raise SpecError(f"sampling.runs: a Sobol' design needs a power of 2; {runs} is "
                        f'between {low} and {2 * low}')
    return method, runs, seed, levels
