"""Exceptions of the plant model."""

from __future__ import annotations

from typing import Any


class ParameterError(ValueError):
    """A parameter value breaks a rule; names the parameter, its value and the rule."""

    def __init__(self, name: str, value: Any, rule: str) -> None:
        super().__init__(f'parameter {name!r} = {value!r}: {rule}')
        self.name = name
        self.value = value
        self.rule = rule
