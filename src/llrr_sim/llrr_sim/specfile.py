"""YAML specification files (a study, a fault campaign, a fault file): read and checked.

Each reader (:mod:`llrr_sim.trials.spec`, :mod:`llrr_sim.trials.campaign`,
:mod:`llrr_sim.faults.spec`) makes one :class:`Checks` with its own error class; every
mistake is then one line of that class, ``KEY: needs WHAT, got VALUE``, and an error in a
file starts with the file's name (:meth:`Checks.naming`). What a value needs is a
:class:`~llrr_sim.schema.Rule`: its words say it, its test holds of a valid value.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Final, Generic, TypeVar

import yaml

from llrr_sim.schema import Rule, did_you_mean

E = TypeVar('E', bound=ValueError)

MAPPING: Final = Rule('a mapping (name: value)', lambda v: isinstance(v, dict))
LIST: Final = Rule('a list', lambda v: isinstance(v, list))


def whole(minimum: int) -> Rule:
    """Return the rule "a whole number ``>= minimum``" (an integer, not a boolean)."""
    return Rule(f'a whole number >= {minimum}', lambda v: isinstance(v, int)
                and not isinstance(v, bool) and v >= minimum)


def finite(low: float = -math.inf) -> Rule:
    """Return the rule "a finite number ``>= low``": a number, or a text that reads as one.

    YAML 1.1 reads ``1e-3`` as a string; such a text counts as its number, as ``--set``
    takes it (:func:`llrr_sim.parameters.parse_value`).
    """
    words = 'a finite number' if low == -math.inf else f'a finite number >= {low:g}'
    return Rule(words, lambda v: math.isfinite(number := _as_number(v)) and number >= low)


def _as_number(value: Any) -> float:
    """Return ``value`` as a float: a number or a text that reads as one, else NaN."""
    if isinstance(value, bool):
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def one_line(error: BaseException) -> str:
    """Return the message of ``error`` on one line."""
    return ' '.join(str(error).split())


def yaml_problem(error: yaml.YAMLError) -> str:
    """Return what is wrong in a YAML text and where: ``found ... at line 2, column 3``."""
    mark = getattr(error, 'problem_mark', None)
    problem = getattr(error, 'problem', None) or str(error).splitlines()[0]
    return f'{problem} at line {mark.line + 1}, column {mark.column + 1}' if mark else problem


class Checks(Generic[E]):
    """The checks of one kind of file, each raising ``error`` with a one-line message."""

    def __init__(self, error: type[E]) -> None:
        """Raise ``error`` (a ``ValueError``) for every mistake."""
        self.error = error

    def read(self, path: str | Path) -> Any:
        """Return the YAML document of the file ``path``.

        :raises E: ``PATH: No such file or directory``, ``PATH: not valid YAML (...)``.
        """
        try:
            return yaml.safe_load(Path(path).read_text(encoding='utf-8'))
        except OSError as error:
            raise self.error(f'{path}: {error.strerror or error}') from None
        except yaml.YAMLError as error:
            raise self.error(f'{path}: not valid YAML ({yaml_problem(error)})') from None

    @contextlib.contextmanager
    def naming(self, source: str | Path) -> Iterator[None]:
        """Put ``source:`` before the message of an error the block raises."""
        try:
            yield
        except self.error as error:
            raise self.error(f'{source}: {error}') from None

    def need(self, value: Any, key: str, rule: Rule) -> Any:
        """Return ``value`` if ``rule`` holds of it.

        :raises E: ``KEY: needs WORDS, got VALUE``.
        """
        if rule.holds is not None and not rule.holds(value):
            raise self.error(f'{key}: needs {rule.words}, got {value!r}')
        return value

    def mapping(self, value: Any, key: str) -> dict[Any, Any]:
        """Return ``value`` if it is a mapping."""
        checked: dict[Any, Any] = self.need(value, key, MAPPING)
        return checked

    def listed(self, value: Any, key: str) -> list[Any]:
        """Return ``value`` if it is a list."""
        checked: list[Any] = self.need(value, key, LIST)
        return checked

    def count(self, value: Any, key: str, minimum: int = 1) -> int:
        """Return ``value`` if it is a whole number ``>= minimum``."""
        checked: int = self.need(value, key, whole(minimum))
        return checked

    def number(self, value: Any, key: str, low: float = -math.inf) -> float:
        """Return ``value`` as a float if it is :func:`finite` and ``>= low``."""
        return _as_number(self.need(value, key, finite(low)))

    def only(self, spec: Mapping[Any, Any], allowed: Sequence[str], key: str = '') -> None:
        """Refuse a key of ``spec`` (a section, at the top: ``key`` empty) not ``allowed``.

        :raises E: ``KEY.NAME: unknown key (did you mean ...?) (allowed: ...)``.
        """
        for name in spec:
            if name not in allowed:
                hint, listed = did_you_mean(str(name), allowed), ', '.join(allowed)
                if key:
                    raise self.error(f'{key}.{name}: unknown key{hint} (allowed: {listed})')
                raise self.error(f'{name}: unknown section{hint} (sections: {listed})')

    def known(self, name: Any, key: str, names: frozenset[str]) -> str:
        """Return ``name`` if it is one of the parameters ``names``.

        :raises E: ``KEY.NAME: unknown parameter (did you mean ...?)``.
        """
        if not isinstance(name, str) or name not in names:
            raise self.error(f'{key}.{name}: unknown parameter{did_you_mean(str(name), names)}')
        return name

    def path(self, source: Path, item: Any, key: str) -> Path:
        """Return the file ``item`` names, relative to the folder of the file ``source``.

        :raises E: ``KEY: 3 is not a file name``.
        """
        if not isinstance(item, str):
            raise self.error(f'{key}: {item!r} is not a file name')
        path = Path(item).expanduser()
        return (path if path.is_absolute() else source.resolve().parent / path).resolve()
