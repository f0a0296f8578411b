"""The one way from params files and ``--set`` values to a checked twin (no ROS).

Every tool and node that reads params files builds from here, so the same files give the
same plant everywhere: the plant node's ``llrr_plant`` sections give the plant parameters,
the patient (``patient.*``, strapped in by :func:`llrr_sim.patient.apply`) and
``integration_step``; the ``llrr_controller`` sections give ``exercise.*``, ``controller.*``
and ``safety.*``. The order is always: the files in order, then the ``--set`` values, then
the patient applied, all in one builder of the plant (:func:`load_plant`'s): :func:`load`
and the plant node (:func:`node_config`) build theirs there, and a load reads each file
once. The plant node's own settings
(:data:`PLANT_NODE_SETTINGS`) mean nothing offline and are ignored with a warning.

Errors are of three kinds, all one line: :class:`~llrr_sim.paramfile.ParamsFileError` (a
file), :class:`~llrr_sim.model.errors.ParameterError` (a value breaks its rule) and
:class:`~llrr_sim.parameters.InputError` (a malformed ``--set``, or a name nothing has:
:class:`~llrr_sim.parameters.UnknownParameterError`, with did-you-mean, as the nodes say it);
:data:`LOAD_ERRORS` holds them. Unknown names in a file are warnings (the
file may serve newer nodes).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from llrr_msgs_py.names import CONTROLLER_NODE, PLANT_NODE
from llrr_sim import schema
from llrr_sim.control import config as control_config
from llrr_sim.control.config import SafetyConfig
from llrr_sim.control.controller import steps_per_period
from llrr_sim.model import params as plant_params
from llrr_sim.model.errors import ParameterError
from llrr_sim.model.params import PlantParams
from llrr_sim.model.simulator import DEFAULT_INTEGRATION_STEP, validate_integration_step
from llrr_sim.parameters import (
    InputError,
    UnknownParameterError,
    parse_value,
    split_assignment,
)
from llrr_sim.paramfile import ParamsFileError, load_node_sections
from llrr_sim.patient import PatientParams, apply
from llrr_sim.patient import known_names as patient_names
from llrr_sim.schema import did_you_mean
from llrr_sim.twin.config import RUNTIME_SETTINGS, TwinConfig, twin_config

INTEGRATION_STEP: Final = 'integration_step'
#: The plant node's own settings (read from its settings class so the two cannot drift) and
#: the parameter every ROS node has: they mean nothing offline.
PLANT_NODE_SETTINGS: Final = RUNTIME_SETTINGS - {INTEGRATION_STEP} | {'use_sim_time'}
#: What a load raises for wrong input: a tool prints it as one line and exits with status 2.
LOAD_ERRORS: Final = (ParamsFileError, ParameterError, InputError)

Assignment = tuple[str, Any]
#: The nodes whose params-file sections a load reads: the plant side, then the controller.
NODES: Final = (PLANT_NODE, CONTROLLER_NODE)


@dataclass(frozen=True)
class PlantSettings:
    """The plant the files describe (patient strapped in), its parts and integration step.

    ``params`` is ``apply(robot, patient)``: the robot alone if ``patient.enabled`` is false.
    """

    params: PlantParams
    integration_step: float
    warnings: tuple[str, ...] = ()
    robot: PlantParams = PlantParams()
    patient: PatientParams = PatientParams()


@dataclass(frozen=True)
class ExerciseSettings:
    """The plant and the control configuration of a closed loop."""

    plant: PlantSettings
    control: control_config.ControlConfig
    steps_per_period: int
    warnings: tuple[str, ...] = ()


def plant_names() -> frozenset[str]:
    """Return every name of the plant side: plant, patient and ``integration_step``."""
    return plant_params.known_names() | patient_names() | {INTEGRATION_STEP}


def known_names() -> frozenset[str]:
    """Return every name ``--set`` takes: the plant side's and the controller's."""
    return plant_names() | control_config.known_names()


def is_control_name(name: str) -> bool:
    """Return whether ``name`` belongs to the controller (``exercise.x``, ``safety.x``...)."""
    return name.partition('.')[0] in control_config.GROUPS


def parse_assignment(text: str) -> Assignment:
    """Split ``NAME=VALUE`` or ``NAME:=VALUE`` and type the value as YAML does.

    The split is :func:`~llrr_sim.parameters.split_assignment`'s. ``[0, 0, 0]``, ``false`` and
    ``2`` are typed as YAML types them. Scalars YAML leaves as
    strings but that read as numbers (``1e-3``, ``nan``) become floats, so exponent notation
    works and a non-finite value meets the parameter's rule instead of a confusing type error.

    :raises InputError: if ``text`` is neither spelling or the value is not YAML.
    """
    name, raw = split_assignment(text)
    return name, parse_value(raw, f'--set {name}')


def load_plant(params_files: Iterable[str | Path],
               overrides: Sequence[Assignment] = ()) -> PlantSettings:
    """Return the plant of ``params_files`` (``llrr_plant`` sections) after ``overrides``.

    The one builder of the plant side (:func:`load` shares it, with the files it read
    once for both sides; :func:`node_config` builds here). Without files the defaults apply
    (Table 2, :data:`DEFAULT_INTEGRATION_STEP`). A controller name among ``overrides`` is
    ignored with a warning, as a node setting is.

    :raises ParamsFileError, ParameterError, InputError: see the module.
    """
    values, _control = load_node_sections(params_files, NODES)
    return _plant(values, overrides)


def _plant(values: dict[str, Any], overrides: Sequence[Assignment]) -> PlantSettings:
    """Return the plant of the files' plant-side ``values`` (changed here) after ``overrides``."""
    warnings = [f'params file: unknown parameter {name!r} ignored{_suggestions(name)}'
                for name in sorted(set(values) - plant_names() - PLANT_NODE_SETTINGS)]
    for name, value in overrides:
        if name in PLANT_NODE_SETTINGS:
            warnings.append(f'--set {name}: a plant-node setting, not used offline; ignored')
        elif name in control_config.known_names():
            warnings.append(f'--set {name}: a controller setting, not used here; ignored')
        elif name not in plant_names():
            raise _unknown(name)
        else:
            values[name] = value
    robot = schema.from_flat(values, PlantParams())
    patient = schema.from_flat(values, PatientParams())
    step = validate_integration_step(values.get(INTEGRATION_STEP, DEFAULT_INTEGRATION_STEP))
    return PlantSettings(apply(robot, patient), step, tuple(warnings), robot, patient)


def load(params_files: Iterable[str | Path],
         overrides: Sequence[Assignment] = ()) -> ExerciseSettings:
    """Return the plant and the control configuration of ``params_files`` after ``overrides``.

    The plant side is :func:`load_plant`'s; the control side comes from the
    ``llrr_controller`` sections; each override goes to the side its name belongs to.

    :raises ParamsFileError, ParameterError, InputError: see the module; also a
        control period that is not a whole number of integration steps.
    """
    plant_values, control_values = load_node_sections(params_files, NODES)  # each file once
    plant = _plant(plant_values, [item for item in overrides if not is_control_name(item[0])])
    known = control_config.known_names()
    warnings = [f'params file: unknown controller parameter {name!r} ignored'
                f'{did_you_mean(name, known)}' for name in sorted(set(control_values) - known)]
    for name, value in overrides:
        if is_control_name(name):
            if name not in known:
                raise _unknown(name)
            control_values[name] = value
    control = control_config.from_flat(control_values)
    steps = steps_per_period(control.controller.control_rate, plant.integration_step)
    return ExerciseSettings(plant=plant, control=control, steps_per_period=steps,
                            warnings=(*plant.warnings, *warnings,
                                      *rule_warnings(control.safety)))


def rule_warnings(safety: SafetyConfig) -> tuple[str, ...]:
    """Return a line per joint whose unexpected-torque limit is not below its interaction cap.

    Not refused: a limit at or above the cap leaves the unexpected-torque rule out (the cap
    guards alone; tests do it to see another rule), but then the residual reaches the cap
    before its own limit, the patient's passive moments aside. Meant or not, it is said.
    """
    return tuple(
        f'safety.max_unexpected_torque of the {joint} ({limit:g} N m) is not below '
        f'safety.max_interaction_torque ({cap:g} N m): the cap fires first, the '
        'unexpected-torque rule adds nothing there (below the cap it sees a push or an '
        'obstruction before the cap does)'
        for joint, limit, cap in zip(plant_params.JOINT_NAMES, safety.max_unexpected_torque,
                                     safety.max_interaction_torque, strict=True)
        if limit >= cap)


def node_config(values: Mapping[str, Any]) -> TwinConfig:
    """Return the plant node's configuration from its typed ROS parameters.

    rcl has merged the node's params files and ``-p`` values: their plant side goes to
    :func:`load_plant` as ``--set`` values do (no files), so the node's plant is the tools'
    plant; the runtime settings are the node's own.

    :raises ParameterError: naming the first value that breaks a rule.
    """
    plant = load_plant((), [(name, value) for name, value in values.items()
                            if name in plant_names()])
    return twin_config(plant.params, values)


def known_values(params_files: Iterable[str | Path]) -> tuple[Assignment, ...]:
    """Return the values ``params_files`` give to known names, plant side first (a base).

    :raises ParamsFileError: for an unreadable or malformed file.
    """
    plant, control = load_node_sections(params_files, NODES)
    return (*[(k, v) for k, v in plant.items() if k in plant_names()],
            *[(k, v) for k, v in control.items() if k in control_config.known_names()])


def _unknown(name: str) -> UnknownParameterError:
    return UnknownParameterError(f'--set {name}: unknown parameter{_suggestions(name)}', [name])


def _suggestions(name: str) -> str:
    return did_you_mean(name, known_names() | PLANT_NODE_SETTINGS)
