"""Message definitions, type hashes and classes of installed ROS 2 message types.

The ``ros2msg`` text is built the way rosbag2's local message definition source builds it:
the root ``.msg`` file as installed, then for every dependency not seen before a separator line
of 80 ``=``, a ``MSG: pkg/Type`` line and that type's own text, depth first, dependencies of
each file in sorted order.
"""

from __future__ import annotations

import importlib
import json
import re
import sys
from functools import cache
from pathlib import Path
from typing import Any

from llrr_sim.bag.errors import UnknownMessageTypeError

SEPARATOR = '=' * 80 + '\n'
PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
})
_TYPE_NAME = re.compile(r'^([a-zA-Z0-9_]+)/(?:msg/)?([a-zA-Z0-9_]+)$')
# Field types of a .msg text: the first word of a line, optionally followed by an array suffix.
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_MAX_DEPTH = 50


def split_type_name(type_name: str) -> tuple[str, str]:
    """Return ``(package, type)`` of ``pkg/msg/Type`` or ``pkg/Type``.

    :raises UnknownMessageTypeError: if the name has neither form.
    """
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise UnknownMessageTypeError(
            f'message type {type_name!r} is not of the form package/msg/Type')
    return match.group(1), match.group(2)


def _share_dir(package: str, type_name: str) -> Path:
    """Return ``share/<package>`` from the ament index, or beside this Python if unset."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory(package))
    except OSError:  # AMENT_PREFIX_PATH unset: the pip-installed ROS wheels live in sys.prefix
        fallback = Path(sys.prefix) / 'share' / package
        if fallback.is_dir():
            return fallback
    except (PackageNotFoundError, LookupError, ValueError):
        pass
    raise UnknownMessageTypeError(
        f'message type {type_name!r}: package {package!r} is not installed '
        '(is AMENT_PREFIX_PATH set?)')


@cache
def _msg_text(type_name: str) -> str:
    package, name = split_type_name(type_name)
    path = _share_dir(package, type_name) / 'msg' / f'{name}.msg'
    try:
        return path.read_text(encoding='utf-8')
    except OSError:
        raise UnknownMessageTypeError(
            f'message type {type_name!r}: no definition file {path}') from None


def _dependencies(text: str, package: str) -> list[str]:
    found = set()
    for field_type in _FIELD_TYPE.findall(text):
        if field_type in PRIMITIVE_TYPES:
            continue
        found.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(found)


def message_definition(type_name: str) -> str:
    """Return the full ``ros2msg`` definition text of ``type_name`` with its dependencies.

    :raises UnknownMessageTypeError: if the type or one of its dependencies is not installed.
    """
    seen: set[str] = set()

    def expand(name: str, depth: int) -> str:
        if depth > _MAX_DEPTH:
            raise UnknownMessageTypeError(f'definition of {type_name!r} nests too deeply')
        text = _msg_text(name)
        for dep in _dependencies(text, split_type_name(name)[0]):
            if dep not in seen:
                seen.add(dep)
                text += f'\n{SEPARATOR}MSG: {dep}\n' + expand(dep, depth + 1)
        return text

    return expand(type_name, 0)


def type_hash(type_name: str) -> str:
    """Return the REP-2011 hash (``RIHS01_...``) of ``type_name`` from its installed JSON.

    :raises UnknownMessageTypeError: if the type or its hash file is not installed.
    """
    package, name = split_type_name(type_name)
    path = _share_dir(package, type_name) / 'msg' / f'{name}.json'
    full_name = f'{package}/msg/{name}'
    try:
        hashes = json.loads(path.read_text(encoding='utf-8'))['type_hashes']
        return str(next(h['hash_string'] for h in hashes if h['type_name'] == full_name))
    except (OSError, ValueError, KeyError, StopIteration):
        raise UnknownMessageTypeError(
            f'message type {type_name!r}: no type hash in {path}') from None


def message_class(type_name: str) -> Any:
    """Return the Python message class of ``type_name`` (needs the ROS Python packages).

    :raises UnknownMessageTypeError: if it cannot be imported.
    """
    package, name = split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError):
        raise UnknownMessageTypeError(
            f'message type {type_name!r} is not installed for Python') from None


def full_type_name(type_name: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/msg/Type`` or ``pkg/Type``."""
    package, name = split_type_name(type_name)
    return f'{package}/msg/{name}'
