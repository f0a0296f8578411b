"""The ``report:`` section of a study, checked with the rest of the study file before any run.

Layout (every key optional; docs/trials.md)::

    report:
      rms_bar: 2 deg           # rad, 'X deg' / 'X rad', or {hip: .., knee: .., ankle: ..}
      groups:                  # pass rates by each, and by the first two crossed
        - patient.sex          # a choice: by value
        - {name: patient.height, bands: [1.6, 1.7, 1.8]}   # a number: bands between edges
      axes: [patient.height, patient.body_mass]   # the x (and map y) of the plots
      worst: 10                # worst runs listed
      sensitivity: [pass, knee.rms_error]          # metrics analysed (default: DEFAULT_METRICS)

:func:`check_report` needs only the study's varied parameters, not its results, so
:func:`llrr_sim.trials.spec.load_study` runs it: a typo fails when ``llrr trial`` starts, not
after the last run. Defaults that depend on the results (quartile bands) are left to the
report (:mod:`llrr_sim.trials.report`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

from llrr_msgs_py.names import JOINT_NAMES
from llrr_sim.specfile import Checks
from llrr_sim.trials.report_markdown import DEFAULT_BAR_DEG
from llrr_sim.trials.sampling import Choice, Variable

DEFAULT_WORST: Final = 10
KEYS: Final = ('rms_bar', 'groups', 'axes', 'worst', 'sensitivity')
#: Per joint, the metrics of each run's row (rad, rad, A); docs/trials.md "results folder".
JOINT_METRICS: Final = ('rms_error', 'max_error', 'peak_current')
METRIC_COLUMNS: Final = tuple(f'{joint}.{metric}' for joint in JOINT_NAMES
                              for metric in JOINT_METRICS)
#: Indicator metrics (1 or 0 in every run), then the numeric metrics a report may analyse.
INDICATORS: Final = ('pass', 'refused', 'safety_event')
METRICS: Final = (*INDICATORS, *METRIC_COLUMNS, 'supply_energy', 'duration')
#: The unit of each metric, by its last name part (``knee.rms_error``: ``rms_error``).
METRIC_UNITS: Final = {'rms_error': 'rad', 'max_error': 'rad', 'peak_current': 'A',
                       'supply_energy': 'J', 'duration': 's'}
DEFAULT_METRICS: Final = (*INDICATORS, *(f'{j}.rms_error' for j in JOINT_NAMES),
                          *(f'{j}.peak_current' for j in JOINT_NAMES), 'supply_energy')
_ANGLE: Final = re.compile(r'^\s*([-+0-9.eE]+)\s*(deg|rad)?\s*$')


class ReportSectionError(ValueError):
    """A wrong ``report:`` key or value; the one-line message names the key."""


_check: Final = Checks(ReportSectionError)


@dataclass(frozen=True)
class ReportSection:
    """The checked ``report:`` section; ``groups`` or ``axes`` None: the report's default."""

    rms_bar: tuple[float, float, float]
    groups: tuple[tuple[str, tuple[float, ...] | None], ...] | None
    axes: tuple[str, ...] | None
    worst: int
    metrics: tuple[str, ...]


def parse_angle(value: Any, key: str) -> float:
    """Return an angle in rad from a number (rad) or a string ``'X deg'`` / ``'X rad'``.

    :raises ReportSectionError: if it is not a positive finite angle.
    """
    number = math.nan
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        number = float(value)
    elif isinstance(value, str) and (match := _ANGLE.match(value)):
        try:
            number = float(match.group(1))
        except ValueError:
            number = math.nan
        number = math.radians(number) if match.group(2) == 'deg' else number
    if not (math.isfinite(number) and number > 0):
        raise ReportSectionError(f'{key}: needs a positive angle (0.035, "2 deg", '
                                 f'"0.035 rad"), got {value!r}')
    return number


def parse_bar(value: Any) -> tuple[float, float, float]:
    """Return the per-joint bar (rad) from one angle or ``{hip: .., knee: .., ankle: ..}``."""
    if isinstance(value, dict):
        if set(value) != set(JOINT_NAMES):
            raise ReportSectionError(f'report.rms_bar: give hip, knee and ankle, got '
                                     f'{sorted(map(str, value))}')
        hip, knee, ankle = (parse_angle(value[j], f'report.rms_bar.{j}') for j in JOINT_NAMES)
        return hip, knee, ankle
    angle = parse_angle(value, 'report.rms_bar')
    return angle, angle, angle


def numeric_names(variables: Sequence[Variable]) -> tuple[str, ...]:
    """Return the varied parameters whose values are numbers (all but text choices)."""
    return tuple(v.name for v in variables if not (isinstance(v, Choice) and v.is_text))


def check_report(section: Mapping[Any, Any], variables: Sequence[Variable]
                 ) -> ReportSection:
    """Check a study's ``report:`` section against its varied parameters.

    :raises ReportSectionError: one line naming the wrong key.
    """
    _check.only(section, KEYS, 'report')
    names = tuple(v.name for v in variables)
    bar = parse_bar(section.get('rms_bar', f'{DEFAULT_BAR_DEG} deg'))
    groups = section.get('groups')
    if groups is not None:
        _check.listed(groups, 'report.groups')
    axes = section.get('axes')
    numeric = numeric_names(variables)
    if axes is not None and (not isinstance(axes, list) or not 1 <= len(axes) <= 2
                             or any(a not in numeric for a in axes)):
        raise ReportSectionError(f'report.axes: needs one or two numeric varied parameters '
                                 f'({", ".join(numeric)}), got {axes!r}')
    worst = _check.count(section.get('worst', DEFAULT_WORST), 'report.worst', minimum=0)
    metrics = _check.listed(section.get('sensitivity', list(DEFAULT_METRICS)),
                            'report.sensitivity')
    for metric in metrics:
        if metric not in METRICS:
            raise ReportSectionError(f'report.sensitivity: {metric!r} is not a metric '
                                     f'(metrics: {", ".join(METRICS)})')
    return ReportSection(
        rms_bar=bar, groups=None if groups is None else tuple(_grouping(g, names) for g in groups),
        axes=None if axes is None else tuple(axes), worst=worst, metrics=tuple(metrics))


def _grouping(item: Any, names: Sequence[str]) -> tuple[str, tuple[float, ...] | None]:
    name: Any = item if isinstance(item, str) else None
    edges: Any = None
    if isinstance(item, dict) and set(item) <= {'name', 'bands'}:
        name, edges = item.get('name'), item.get('bands')
    if name not in names:
        raise ReportSectionError(f'report.groups: {item!r} is not a varied parameter '
                                 f'(varied: {", ".join(names)})')
    if edges is None:
        return name, None
    if (not isinstance(edges, list) or not edges
            or not all(isinstance(e, (int, float)) and not isinstance(e, bool) for e in edges)
            or any(b <= a for a, b in zip(edges, edges[1:], strict=False))):
        raise ReportSectionError(f'report.groups.{name}.bands: needs increasing numbers, got '
                                 f'{edges!r}')
    return name, tuple(float(e) for e in edges)
