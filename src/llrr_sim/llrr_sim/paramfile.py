"""Read standard ROS 2 params files (``--params-file``) without ROS.

The plant node and ``llrr-simulate`` read the same files, so one file serves both.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from llrr_msgs_py.names import PLANT_NODE


class ParamsFileError(ValueError):
    """A params file is missing, not YAML, or not in the ROS 2 params file layout."""


def load_params_files(paths: Iterable[str | Path], node_name: str = PLANT_NODE, *,
                      required: bool = True) -> dict[str, Any]:
    """Merge the ``ros__parameters`` that apply to ``node_name`` from ``paths``, in order.

    Sections apply when keyed ``/**``, ``node_name`` or ``<namespace>/node_name`` (wildcards
    as in rcl: ``*`` and ``**``); later files and more specific keys override earlier ones,
    as ``--params-file`` does. Nested keys are flattened with dots (``hip: {mass: 1}`` ->
    ``hip.mass``).

    With ``required`` false a file without a section for ``node_name`` adds nothing (a
    file of other nodes).

    :raises ParamsFileError: if a file cannot be read or has no ``ros__parameters``.
    """
    merged: dict[str, Any] = {}
    for path in paths:
        merged.update(_load_one(Path(path), node_name, required))
    return merged


def load_node_sections(paths: Iterable[str | Path], node_names: Sequence[str]
                       ) -> list[dict[str, Any]]:
    """Merge, for each of ``node_names``, the parameters ``paths`` give it (as above).

    Each file must have a section for at least one of the nodes: a file for none of them
    is a mistake (a study file, say), not a file of other nodes.

    :raises ParamsFileError: if a file cannot be read, is malformed or is for none of them.
    """
    merged: list[dict[str, Any]] = [{} for _ in node_names]
    for path in paths:
        found = [_sections(Path(path), node, required=False) for node in node_names]
        if not any(found):
            raise ParamsFileError(f'params file {path}: no section for node '
                                  f'{" or ".join(map(repr, node_names))} (nor /**)')
        for values, sections in zip(merged, found, strict=True):
            for _key, parameters in sections:
                values.update(parameters)
    return merged


def _load_one(path: Path, node_name: str, required: bool) -> dict[str, Any]:
    found: dict[str, Any] = {}
    for _key, parameters in _sections(path, node_name, required):
        found.update(parameters)
    return found


def parameter_sections(path: str | Path, node_name: str = PLANT_NODE) -> dict[str, str]:
    """Return, per parameter that ``path`` gives ``node_name``, the key of its section.

    The key is the one whose value applies (the most specific, as in
    :func:`load_params_files`), so a caller can tell a name from a section of this node
    (``llrr_plant``) from one of a section shared with other nodes (``/**``).

    :raises ParamsFileError: as :func:`load_params_files`.
    """
    keys: dict[str, str] = {}
    for key, parameters in _sections(Path(path), node_name):
        keys.update(dict.fromkeys(parameters, key))
    return keys


def read_params_file(path: str | Path) -> Mapping[str, Any]:
    """Return the YAML document of a params file: a mapping of node-name keys to sections.

    :raises ParamsFileError: if the file cannot be read, is not YAML or not a mapping.
    """
    try:
        document = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except OSError as error:
        raise ParamsFileError(f'cannot read params file {path}: {error.strerror}') from None
    except yaml.YAMLError as error:
        raise ParamsFileError(f'params file {path} is not valid YAML: {_one_line(error)}'
                              ) from None
    if not isinstance(document, Mapping):
        raise ParamsFileError(f'params file {path}: expected a mapping of node names')
    return document


def _sections(path: Path, node_name: str, required: bool = True
              ) -> list[tuple[str, dict[str, Any]]]:
    document = read_params_file(path)
    found: list[tuple[str, dict[str, Any]]] = []
    for key, section in sorted(document.items(), key=lambda item: _specificity(str(item[0]))):
        if not _matches(str(key), node_name):
            continue
        if not isinstance(section, Mapping) or 'ros__parameters' not in section:
            raise ParamsFileError(f'params file {path}: section {key!r} has no ros__parameters')
        parameters = section['ros__parameters']
        if not isinstance(parameters, Mapping):
            raise ParamsFileError(f'params file {path}: {key!r}.ros__parameters is not a mapping')
        found.append((str(key), _flatten(parameters)))
    if not found and required:
        raise ParamsFileError(
            f'params file {path}: no section for node {node_name!r} (nor /**)')
    return found


def _one_line(error: yaml.YAMLError) -> str:
    mark = getattr(error, 'problem_mark', None)
    problem = getattr(error, 'problem', None) or str(error).splitlines()[0]
    return f'{problem} at line {mark.line + 1}, column {mark.column + 1}' if mark else problem


def _matches(key: str, node_name: str) -> bool:
    pattern = key.lstrip('/')
    if pattern in ('**', '*', node_name):
        return True
    parts = pattern.split('/')
    if parts[-1] not in (node_name, '*', '**'):
        return False
    return len(parts) == 1 or parts[0] == '**' or all(p for p in parts)


def _specificity(key: str) -> int:
    return 0 if '*' in key else 1


def _flatten(mapping: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat
