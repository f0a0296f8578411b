"""The parameter schema: one declaration per parameter, and all that follows from it.

A typed settings class (the plant's joints, the patient, the controller's groups, the twin's
and the bag nodes' settings) declares each field once with :func:`declare`: unit, rule,
description, default. From that declaration come the validation of every value
(:func:`validate`, in the class's ``__post_init__``; :meth:`ParameterSpec.check` for a ROS
value), the flat names of params files, ``--set`` and ROS (:func:`to_flat`,
:func:`from_flat`, :func:`flat_names`) and the :class:`ParameterSpec` s a node declares and
its ``--help`` lists (:func:`specs`). Rules that tie two fields together stay in the class.

The ground floor: imports nothing of the project, so every layer may use it.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any, Final, TypeVar

T = TypeVar('T')

_DECLARED: Final = 'llrr_declared'


class ParameterError(ValueError):
    """A parameter value breaks a rule; names the parameter, its value and the rule."""

    def __init__(self, name: str, value: Any, rule: str) -> None:
        super().__init__(f'parameter {name!r} = {value!r}: {rule}')
        self.name = name
        self.value = value
        self.rule = rule


class Kind(Enum):
    """The type of a parameter's value, as ROS 2 parameters know them."""

    BOOL = 'bool'
    INTEGER = 'integer'
    DOUBLE = 'double'
    STRING = 'string'
    DOUBLE_ARRAY = 'double[]'
    STRING_ARRAY = 'string[]'


@dataclass(frozen=True)
class Rule:
    """What a valid value is: words for ``--help`` and errors, and the test of one item.

    :param words: ``'> 0'``; an error says ``must be > 0``.
    :param holds: the test of a number or string (each item of a list); ``None``: the rule
        is checked where the value is used (a path that must not exist yet).
    :param minimum: inclusive lower bound a ROS range can show (``ros2 param describe``).
    """

    words: str = ''
    holds: Callable[[Any], bool] | None = None
    minimum: float | None = None

    def check(self, name: str, value: Any, item: Any) -> None:
        """Raise :class:`ParameterError` for ``value`` if its ``item`` breaks the rule."""
        if self.holds is not None and not self.holds(item):
            raise ParameterError(name, value, f'must be {self.words}')


ANY: Final = Rule()
FINITE: Final = Rule('finite', math.isfinite)
POSITIVE: Final = Rule('> 0', lambda v: v > 0.0)
NONNEGATIVE: Final = Rule('>= 0', lambda v: v >= 0.0, minimum=0.0)
FRACTION: Final = Rule('within [0, 1)', lambda v: 0.0 <= v < 1.0)
COUNT: Final = Rule('an integer >= 1', lambda v: v >= 1, minimum=1)


def within(low: float, high: float, unit: str = '', *, zero_allowed: bool = False) -> Rule:
    """Return the rule ``low <= value <= high`` (or 0, the "not given" of a measurement)."""
    zero = '0 or ' if zero_allowed else ''
    return Rule(f'{zero}within [{low}, {high}] {unit}'.rstrip(),
                lambda v: low <= v <= high or (zero_allowed and v == 0.0))


def one_of(choices: Sequence[Any], words: str = '') -> Rule:
    """Return the rule "one of ``choices``" (``words`` say it otherwise, if given)."""
    return Rule(words or f'one of {", ".join(map(str, choices))}', lambda v: v in choices)


def described(words: str) -> Rule:
    """Return a rule only told (``--help``, ROS), checked where the value is used."""
    return Rule(words)


_TYPE_RULES: Final = {
    Kind.BOOL: 'must be a boolean (true or false)',
    Kind.INTEGER: 'must be an integer',
    Kind.DOUBLE: 'must be a number',
    Kind.STRING: 'must be a string',
    Kind.DOUBLE_ARRAY: 'must be a list of numbers',
    Kind.STRING_ARRAY: 'must be a list of strings',
}


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter: what a node declares, ``--help`` lists and a value is checked against.

    :param name: the flat name (``hip.mass``).
    :param default: the value when none is given.
    :param kind: the value's type.
    :param unit: SI unit, ``''`` or ``'1'`` for none.
    :param rule: what a valid value is (of each item, for a list).
    :param description: one line for ``--help`` and ``ros2 param describe``.
    :param read_only: set at start-up only.
    :param length: the number of items a list must have (``None``: any).
    """

    name: str
    default: Any
    kind: Kind
    unit: str = ''
    rule: Rule = ANY
    description: str = ''
    read_only: bool = False
    length: int | None = None

    @property
    def minimum(self) -> float | None:
        """The rule's lower bound, for a ROS range."""
        return self.rule.minimum

    def check(self, value: Any) -> Any:
        """Return ``value`` as this parameter's type (an integer for a double is a float).

        Numbers must be finite; then the rule applies (to each item of a list).

        :raises ParameterError: ``must be a number``, ``must be > 0`` and the like.
        """
        typed = self._typed(value)
        items = typed if isinstance(typed, list) else [typed]
        if self.kind in (Kind.DOUBLE, Kind.DOUBLE_ARRAY):
            for item in items:
                if not math.isfinite(item):
                    raise ParameterError(self.name, value, 'must be finite')
        if self.kind is not Kind.BOOL:
            for item in items:
                self.rule.check(self.name, value, item)
        return typed

    def _typed(self, value: Any) -> Any:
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
            if all(wanted(item) for item in items) and self.length in (None, len(items)):
                return [float(v) for v in items] if kind is Kind.DOUBLE_ARRAY else items
        if self.length is not None:
            raise ParameterError(self.name, value, f'must be a list of {self.length} numbers')
        raise ParameterError(self.name, value, _TYPE_RULES[kind])


def _is_integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_string(value: Any) -> bool:
    return isinstance(value, str)


def _is_sequence(value: Any) -> bool:
    return not isinstance(value, (str, bytes)) and hasattr(value, '__iter__') \
        and hasattr(value, '__len__')


@dataclass(frozen=True)
class _Declared:
    name: str
    unit: str
    rule: Rule
    description: str
    read_only: bool
    kind: Kind | None


def declare(default: Any, unit: str, rule: Rule, description: str, *, name: str = '',
            read_only: bool = False, kind: Kind | None = None) -> Any:
    """Declare a field of a settings dataclass: its default, unit, rule and description.

    The type follows from the default (a tuple of numbers: a list of that many).

    :param name: its flat name within the class, if not the field's (``damping.hip``).
    :param read_only: a node takes it at start-up only.
    :param kind: the type, where the default cannot tell it (an empty tuple of strings).
    """
    return dataclasses.field(default=default, metadata={
        _DECLARED: _Declared(name, unit, rule, description, read_only, kind)})


_KINDS: Final = {bool: Kind.BOOL, int: Kind.INTEGER, float: Kind.DOUBLE, str: Kind.STRING}


_OwnSpecs = tuple[tuple[str, ParameterSpec], ...]
#: Per class, read once: validation runs on every construction.
_OWN_SPECS: Final[dict[type, _OwnSpecs]] = {}


def _own_specs(cls: type) -> _OwnSpecs:
    """Return (attribute, spec) of each declared field of ``cls``, names without a prefix."""
    known = _OWN_SPECS.get(cls)
    if known is None:
        known = _OWN_SPECS[cls] = _read_declarations(cls)
    return known


def _read_declarations(cls: type) -> _OwnSpecs:
    found = []
    for item in dataclasses.fields(cls):
        declared = item.metadata.get(_DECLARED)
        if declared is None:
            continue
        default, length = item.default, None
        if declared.kind is not None:
            kind = declared.kind
        elif isinstance(default, tuple):
            kind, length = Kind.DOUBLE_ARRAY, len(default)
        else:
            kind = _KINDS[type(default)]
        found.append((item.name, ParameterSpec(
            declared.name or item.name, _flat_value(default), kind, declared.unit, declared.rule,
            declared.description, declared.read_only, length)))
    return tuple(found)


def validate(instance: Any) -> None:
    """Check every declared field of ``instance`` and store it typed (lists as tuples).

    For a frozen dataclass's ``__post_init__``.

    :raises ParameterError: naming the field (without the prefix :func:`from_flat` adds).
    """
    for attribute, spec in _own_specs(type(instance)):
        value = spec.check(getattr(instance, attribute))
        object.__setattr__(instance, attribute, tuple(value) if isinstance(value, list)
                           else value)


def _is_group(value: Any) -> bool:
    """Whether ``value`` is a settings instance with declared fields (a nested group)."""
    return dataclasses.is_dataclass(value) and not isinstance(value, type) and \
        bool(_own_specs(type(value)))


def specs(instance: Any, prefix: str = '') -> tuple[ParameterSpec, ...]:
    """Return the specs of ``instance``'s declared fields, its values as defaults.

    In field order, a nested group's in its place (``specs(PlantParams())``: ``hip.mass``
    ... with Table 2's values, then ``gravity`` ...).
    """
    own = dict(_own_specs(type(instance)))
    found: list[ParameterSpec] = []
    for item in dataclasses.fields(instance):
        value = getattr(instance, item.name)
        if item.name in own:
            spec = own[item.name]
            found.append(dataclasses.replace(spec, name=prefix + spec.name,
                                             default=_flat_value(value)))
        elif _is_group(value):
            found += specs(value, f'{prefix}{item.name}.')
    return tuple(found)


def _flat_value(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def to_flat(instance: Any, prefix: str = '') -> dict[str, Any]:
    """Return ``instance`` under its flat names; tuples become lists (ROS arrays)."""
    return {spec.name: spec.default for spec in specs(instance, prefix)}


def flat_names(instance: Any, prefix: str = '') -> frozenset[str]:
    """Return every flat name of ``instance``'s declared fields."""
    return frozenset(spec.name for spec in specs(instance, prefix))


def from_flat(values: Mapping[str, Any], base: T, prefix: str = '') -> T:
    """Return ``base`` with the values ``values`` gives under its flat names (others ignored).

    :raises ParameterError: naming the first value that breaks its rule, by its flat name.
    """
    changes: dict[str, Any] = {
        attribute: values[prefix + spec.name]
        for attribute, spec in _own_specs(type(base)) if prefix + spec.name in values}
    for item in dataclasses.fields(base):  # type: ignore[arg-type]
        if _is_group(group := getattr(base, item.name)):
            changes[item.name] = from_flat(values, group, f'{prefix}{item.name}.')
    try:
        return dataclasses.replace(base, **changes)  # type: ignore[type-var]
    except ParameterError as error:  # raised by this class, under its own names
        raise ParameterError(prefix + error.name, error.value, error.rule) from None


def did_you_mean(name: str, candidates: Iterable[str]) -> str:
    """Return ``' (did you mean a, b?)'`` for the candidates close to ``name``, else ``''``.

    For every unknown name a user typed: a parameter, a key of a file, a topic.
    """
    close = difflib.get_close_matches(name, sorted(candidates), n=3, cutoff=0.6)
    return f' (did you mean {", ".join(close)}?)' if close else ''
