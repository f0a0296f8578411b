"""What users type for parameters, without ROS: ``NAME=VALUE``, values, help text.

The parameters themselves are declared in :mod:`llrr_sim.schema`; this module reads the
values a user gives (``--set``, ``llrr param set``), refuses unknown names in one line
(:class:`UnknownParameterError`) and writes the ROS-parameter part of a node's ``--help``
from its specs (:func:`format_help`).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from typing import Any

from llrr_sim.schema import ParameterSpec


class InputError(ValueError):
    """Something the user gave (an argument, a file, a value) is wrong; one-line message."""


class UnknownParameterError(InputError):
    """Parameters given to a node or tool that it does not have (typos, most often)."""

    def __init__(self, message: str, names: Sequence[str]) -> None:
        super().__init__(message)
        self.names = tuple(names)


def split_assignment(text: str) -> tuple[str, str]:
    """Split ``NAME=VALUE`` or ``NAME:=VALUE`` (as ROS users type it) into name and text.

    :raises InputError: if ``text`` is neither.
    """
    name, sep, raw = text.partition('=')
    name = name.strip().removesuffix(':').strip()
    if not sep or not name:
        raise InputError(f'--set expects NAME=VALUE or NAME:=VALUE, got {text!r}')
    return name, raw


def parse_value(raw: str, name: str) -> Any:
    """Type the value ``raw`` of ``name`` as YAML does (``[0, 0, 0]``, ``false``, ``2``).

    Scalars YAML leaves as strings but that read as numbers (``1e-3``, ``nan``) become
    floats, so exponent notation works and a non-finite value meets the parameter's rule
    instead of a confusing type error. Here, not in the loader, so that ``llrr param set``
    parses as ``--set`` does without importing the model (numba: 2-3 s).

    :param name: how the error names the value (``--set hip.mass``).
    :raises InputError: ``NAME: value '[0, 0' is not valid YAML``.
    """
    import yaml

    try:
        return _numbers_from_strings(yaml.safe_load(raw))
    except yaml.YAMLError:
        raise InputError(f'{name}: value {raw!r} is not valid YAML') from None


def _numbers_from_strings(value: Any) -> Any:
    if isinstance(value, list):
        return [_numbers_from_strings(item) for item in value]
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def format_help(specs: Sequence[ParameterSpec], *, examples: Sequence[str] = (),
                docs: str = '') -> str:
    """Return the ROS-parameter part of a node's ``--help``: one entry per spec, then examples.

    Each entry gives the name, type, unit, default and rule, and the description below.
    """
    lines = ['ROS parameters (--ros-args -p NAME:=VALUE, or --params-file FILE):']
    for spec in specs:
        unit = f' [{spec.unit}]' if spec.unit not in ('', '1') else ''
        facts = [f'{spec.kind.value}{unit}', f'default {_show(spec.default)}']
        if spec.rule.words:
            facts.append(spec.rule.words)
        if spec.read_only:
            facts.append('read-only (start-up only)')
        lines.append(f'  {spec.name}: {", ".join(facts)}')
        lines.extend(textwrap.wrap(spec.description, width=92, initial_indent=' ' * 6,
                                   subsequent_indent=' ' * 6))
    if examples:
        lines += ['', 'examples:', *(f'  {example}' for example in examples)]
    if docs:
        lines += ['', f'docs: {docs}']
    return '\n'.join(lines)


def _show(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float) and math.isfinite(value):
        return f'{value:.10g}'
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_show(v) for v in value) + ']'
    return str(value)
