"""Read standard ROS 2 params files (``--params-file``) without ROS.

The plant node and ``llrr-simulate`` read the same files, so one file serves both. A file is
parsed once (:func:`read_params_file`) into its sections, each flattened; which sections
apply to a node is a question about their keys alone (:func:`_matches`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from llrr_msgs_py.names import PLANT_NODE
from llrr_sim.specfile import yaml_problem

#: A params file: per section key (``/**``, ``llrr_plant``...), its parameters flattened.
Sections = dict[str, dict[str, Any]]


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

    :raises ParamsFileError: if a file cannot be read, is malformed or (``required``) has
        no section for ``node_name``.
    """
    merged: dict[str, Any] = {}
    for path in paths:
        found = [parameters for key, parameters in read_params_file(path).items()
                 if _matches(key, node_name)]
        if not found and required:
            raise ParamsFileError(
                f'params file {path}: no section for node {node_name!r} (nor /**)')
        for parameters in found:
            merged.update(parameters)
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
        sections = read_params_file(path)
        keys = [[key for key in sections if _matches(key, node)] for node in node_names]
        if not any(keys):
            raise ParamsFileError(f'params file {path}: no section for node '
                                  f'{" or ".join(map(repr, node_names))} (nor /**)')
        for values, node_keys in zip(merged, keys, strict=True):
            for key in node_keys:
                values.update(sections[key])
    return merged


def parameter_sections(path: str | Path, node_name: str = PLANT_NODE) -> dict[str, str]:
    """Return, per parameter that ``path`` gives ``node_name``, the key of its section.

    The key is the one whose value applies (the most specific, as in
    :func:`load_params_files`), so a caller can tell a name from a section of this node
    (``llrr_plant``) from one of a section shared with other nodes (``/**``).

    :raises ParamsFileError: if the file cannot be read or is malformed.
    """
    keys: dict[str, str] = {}
    for key, parameters in read_params_file(path).items():
        if _matches(key, node_name):
            keys.update(dict.fromkeys(parameters, key))
    return keys


def read_params_file(path: str | Path) -> Sections:
    """Return the sections of a params file, each key's ``ros__parameters`` flattened.

    In the order they apply: wildcard keys (``/**``) before the keys naming a node, each
    group in the file's order, so merging in order lets the more specific key win.

    :raises ParamsFileError: if the file cannot be read, is not YAML, not a mapping of node
        names, or has a section without a mapping ``ros__parameters``.
    """
    try:
        document = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except OSError as error:
        raise ParamsFileError(f'cannot read params file {path}: {error.strerror}') from None
    except yaml.YAMLError as error:
        raise ParamsFileError(f'params file {path} is not valid YAML: {yaml_problem(error)}'
                              ) from None
    if not isinstance(document, Mapping):
        raise ParamsFileError(f'params file {path}: expected a mapping of node names')
    sections: Sections = {}
    for key, section in sorted(document.items(), key=lambda item: _specificity(str(item[0]))):
        if not isinstance(section, Mapping) or 'ros__parameters' not in section:
            raise ParamsFileError(f'params file {path}: section {key!r} has no ros__parameters')
        parameters = section['ros__parameters']
        if not isinstance(parameters, Mapping):
            raise ParamsFileError(f'params file {path}: {key!r}.ros__parameters is not a mapping')
        sections[str(key)] = _flatten(parameters)
    return sections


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
