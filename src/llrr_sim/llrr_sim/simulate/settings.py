"""Plant parameters and the integration step from params files and ``--set`` overrides.

The simulator reads the plant node's params file, so besides the plant parameters
(:func:`llrr_sim.model.params.known_names`), the patient's (``patient.*``, strapped in by
:func:`llrr_sim.patient.effective_plant` as in the node) and ``integration_step`` it meets the
node's own settings (:data:`NODE_SETTINGS`), which mean nothing offline and are ignored.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import yaml

from llrr_sim.model.params import PlantParams, known_names
from llrr_sim.model.simulator import DEFAULT_INTEGRATION_STEP, validate_integration_step
from llrr_sim.parameters import did_you_mean, parse_value
from llrr_sim.paramfile import load_params_files
from llrr_sim.patient import effective_plant
from llrr_sim.patient import known_names as patient_names
from llrr_sim.simulate.errors import InputError
from llrr_sim.twin.config import RUNTIME_SETTINGS

INTEGRATION_STEP: Final = 'integration_step'
# The twin runtime's own settings, read from its settings class so the two cannot drift, and
# the parameter every ROS node has.
NODE_SETTINGS: Final = RUNTIME_SETTINGS - {INTEGRATION_STEP} | {'use_sim_time'}


@dataclass(frozen=True)
class Settings:
    """Everything the parameters decide about a run."""

    params: PlantParams
    integration_step: float
    warnings: tuple[str, ...] = ()


def parse_assignment(text: str) -> tuple[str, Any]:
    """Split ``NAME=VALUE`` and type the value as YAML does (:func:`parse_value`).

    :raises InputError: if ``text`` is not ``NAME=VALUE`` or the value is not YAML.
    """
    name, sep, raw = text.partition('=')
    name = name.strip()
    if not sep or not name:
        raise InputError(f'--set expects NAME=VALUE, got {text!r}')
    try:
        return name, parse_value(raw)
    except yaml.YAMLError:
        raise InputError(f'--set {name}: value {raw!r} is not valid YAML') from None


def load_settings(params_files: Iterable[str | Path],
                  overrides: Sequence[tuple[str, Any]] = ()) -> Settings:
    """Merge ``params_files`` in order, then ``overrides``; build validated settings.

    Without files the defaults apply (Table 2, :data:`DEFAULT_INTEGRATION_STEP`).
    Unknown names in a file are reported as warnings (the file may serve newer nodes);
    an unknown override is an error, since the user asked for something that does nothing.

    :raises InputError: for an unknown override name.
    :raises ParameterError: for an invalid value.
    :raises llrr_sim.paramfile.ParamsFileError: for an unreadable or malformed file.
    """
    values = load_params_files(params_files)
    warnings = [f'params file: {message}' for message in _unknown(values)]
    for name, value in overrides:
        if name in NODE_SETTINGS:
            warnings.append(f'--set {name}: a plant-node setting, not used offline; ignored')
        elif name not in _simulator_names():
            raise InputError(f'--set {name}: unknown parameter{_suggestions(name)}')
        values[name] = value
    return Settings(params=effective_plant(values),
                    integration_step=_integration_step(values),
                    warnings=tuple(warnings))


def _simulator_names() -> frozenset[str]:
    return known_names() | patient_names() | {INTEGRATION_STEP}


def _unknown(values: dict[str, Any]) -> list[str]:
    unknown = set(values) - _simulator_names() - NODE_SETTINGS
    return [f'unknown parameter {name!r} ignored{_suggestions(name)}' for name in sorted(unknown)]


def _suggestions(name: str) -> str:
    return did_you_mean(name, _simulator_names() | NODE_SETTINGS)


def _integration_step(values: dict[str, Any]) -> float:
    return validate_integration_step(values.get(INTEGRATION_STEP, DEFAULT_INTEGRATION_STEP))
