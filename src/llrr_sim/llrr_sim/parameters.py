"""Declared node parameters without ROS: one spec per parameter, type checks, help text.

Every node (plant, recorder, replayer, later the controller) describes its ROS parameters
as :class:`ParameterSpec` values. The same specs declare them (:mod:`llrr_sim.nodes.declare`),
check the type of every value given at start-up or at run time (:meth:`ParameterSpec.check`,
in the words ``llrr-simulate`` uses), and write the node's ``--help`` (:func:`format_help`).
"""

from __future__ import annotations

import difflib
import math
import textwrap
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

from llrr_sim.model.errors import ParameterError


class Kind(Enum):
    """The type of a parameter's value, as ROS 2 parameters know them."""

    BOOL = 'bool'
    INTEGER = 'integer'
    DOUBLE = 'double'
    STRING = 'string'
    DOUBLE_ARRAY = 'double[]'
    STRING_ARRAY = 'string[]'


class InputError(ValueError):
    """Something the user gave (an argument, a file, a value) is wrong; one-line message."""


class UnknownParameterError(InputError):
    """Parameters given to a node or tool that it does not have (typos, most often)."""

    def __init__(self, message: str, names: Sequence[str]) -> None:
        super().__init__(message)
        self.names = tuple(names)


@dataclass(frozen=True)
class ParameterSpec:
    """One declared parameter of a node.

    :param name: the ROS parameter name (``hip.mass``).
    :param default: the value when none is given.
    :param kind: the value's type.
    :param unit: SI unit, ``''`` or ``'1'`` for none.
    :param rule: what a valid value is, in words (checked by the node's typed config).
    :param description: one line for ``--help`` and ``ros2 param describe``.
    :param read_only: set at start-up only.
    :param minimum: inclusive lower bound a ROS range can show (``ros2 param describe``).
    """

    name: str
    default: Any
    kind: Kind
    unit: str = ''
    rule: str = ''
    description: str = ''
    read_only: bool = False
    minimum: float | None = None

    def check(self, value: Any) -> Any:
        """Return ``value`` as this parameter's type (an integer for a double is a float).

        :raises ParameterError: ``must be a number`` and the like, for a value of another type.
        """
        kind = self.kind
        if kind is Kind.BOOL and isinstance(value, bool):
            return value
        if kind is Kind.INTEGER and _is_integer(value):
            return int(value)
        if kind is Kind.DOUBLE and _is_number(value):
            return float(value)
        if kind is Kind.STRING and isinstance(value, str):
            return value
        if kind in (Kind.DOUBLE_ARRAY, Kind.STRING_ARRAY) and (
                value is None or _is_sequence(value)):
            # '[]' on the command line has no element type (rclpy: None, or a byte array).
            items = [] if value is None else list(value)
            wanted = _is_number if kind is Kind.DOUBLE_ARRAY else _is_string
            if all(wanted(item) for item in items):
                return [float(v) for v in items] if kind is Kind.DOUBLE_ARRAY else items
        raise ParameterError(self.name, value, _TYPE_RULES[kind])


_TYPE_RULES = {
    Kind.BOOL: 'must be a boolean (true or false)',
    Kind.INTEGER: 'must be an integer',
    Kind.DOUBLE: 'must be a number',
    Kind.STRING: 'must be a string',
    Kind.DOUBLE_ARRAY: 'must be a list of numbers',
    Kind.STRING_ARRAY: 'must be a list of strings',
}


def _is_integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_string(value: Any) -> bool:
    return isinstance(value, str)


def _is_sequence(value: Any) -> bool:
    return not isinstance(value, (str, bytes)) and hasattr(value, '__iter__') \
        and hasattr(value, '__len__')


def split_assignment(text: str) -> tuple[str, str]:
    """Split ``NAME=VALUE`` or ``NAME:=VALUE`` (as ROS users type it) into name and text.

    :raises InputError: if ``text`` is neither.
    """
    name, sep, raw = text.partition('=')
    name = name.strip().removesuffix(':').strip()
    if not sep or not name:
        raise InputError(f'--set expects NAME=VALUE or NAME:=VALUE, got {text!r}')
    return name, raw


def parse_value(raw: str) -> Any:
    """Type a value given as text as YAML does (``[0, 0, 0]``, ``false``, ``2``).

    Scalars YAML leaves as strings but that read as numbers (``1e-3``, ``nan``) become
    floats, so exponent notation works and a non-finite value meets the parameter's rule
    instead of a confusing type error. Here, not in the loader, so that ``llrr param set``
    parses as ``--set`` does without importing the model (numba: 2-3 s).

    :raises yaml.YAMLError: if ``raw`` is not YAML.
    """
    import yaml

    return _numbers_from_strings(yaml.safe_load(raw))


def _numbers_from_strings(value: Any) -> Any:
    if isinstance(value, list):
        return [_numbers_from_strings(item) for item in value]
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def did_you_mean(name: str, candidates: Iterable[str]) -> str:
    """Return ``' (did you mean a, b?)'`` for the candidates close to ``name``, else ``''``."""
    close = difflib.get_close_matches(name, sorted(candidates), n=3, cutoff=0.6)
    return f' (did you mean {", ".join(close)}?)' if close else ''


def format_help(specs: Sequence[ParameterSpec], *, examples: Sequence[str] = (),
                docs: str = '') -> str:
    """Return the ROS-parameter part of a node's ``--help``: one entry per spec, then examples.

    Each entry gives the name, type, unit, default and rule, and the description below.
    """
    lines = ['ROS parameters (--ros-args -p NAME:=VALUE, or --params-file FILE):']
    for spec in specs:
        unit = f' [{spec.unit}]' if spec.unit not in ('', '1') else ''
        facts = [f'{spec.kind.value}{unit}', f'default {_show(spec.default)}']
        if spec.rule:
            facts.append(spec.rule)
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
