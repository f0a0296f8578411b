"""Declaring the recorder's and replayer's parameters with friendly, strict type checks.

Double parameters also take integers (``-p rate:=2``); any other mismatch is a
:class:`~llrr_sim.bag.errors.BagError` naming the parameter, not an rclpy traceback.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from llrr_sim.bag.errors import BagError

#: (name, default, description); the default's type is the parameter's type.
ParameterSpec = tuple[str, Any, str]


def _coerce(name: str, value: Any, default: Any) -> Any:
    if isinstance(default, bool) or isinstance(value, bool):
        if isinstance(value, bool) and isinstance(default, bool):
            return value
    elif isinstance(default, float) and isinstance(value, (int, float)):
        return float(value)
    elif isinstance(default, list):
        if value is None:  # '[]' on the command line has no element type
            return []
        if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
            return [v for v in value if v]
        if isinstance(value, str):  # a single topic given without brackets
            return [value] if value else []
    elif type(value) is type(default):
        return value
    kind = 'list of strings' if isinstance(default, list) else type(default).__name__
    raise BagError(f'parameter {name} = {value!r}: expected a {kind}')


def declare(node: Any, specs: Sequence[ParameterSpec]) -> dict[str, Any]:
    """Declare ``specs`` on ``node`` and return their checked values by name.

    :raises BagError: if a value given on the command line or in a file has the wrong type.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    values = {}
    for name, default, description in specs:
        declared = node.declare_parameter(
            name, default, ParameterDescriptor(description=description, dynamic_typing=True))
        values[name] = _coerce(name, declared.value, default)
    return values
