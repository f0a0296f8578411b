"""The twin's typed configuration: plant parameters and the runtime's own settings (no ROS).

Plant parameters come from :mod:`llrr_sim.model.params` (names, units and rules from their
declarations, :mod:`llrr_sim.schema`); the runtime adds its own settings
(:class:`TwinSettings`), declared the same way.
:data:`PARAMETER_SPECS` lists them all under their flat ROS names, and :func:`build_config`
validates a whole set of values at once: the plant node calls it once per parameter change.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final

from llrr_sim import schema
from llrr_sim.model import params as model_params
from llrr_sim.model.simulator import (
    DEFAULT_INTEGRATION_STEP,
    MAX_ELECTRICAL_STEP_FACTOR,
    MAX_INTEGRATION_STEP,
    MIN_INTEGRATION_STEP,
    PackedPlant,
    pack_plant,
    validate_integration_step,
)
from llrr_sim.patient.params import PatientParams, effective_plant
from llrr_sim.schema import COUNT, NONNEGATIVE, POSITIVE, ParameterError, declare
from llrr_sim.twin.pacing import NS_PER_S


@dataclass(frozen=True)
class TwinSettings:
    """Settings of the twin runtime itself (not of the model); seconds and hertz."""

    integration_step: float = declare(
        DEFAULT_INTEGRATION_STEP, 's', schema.described(
            f'within [{MIN_INTEGRATION_STEP:g}, {MAX_INTEGRATION_STEP:g}], at most '
            f'{MAX_ELECTRICAL_STEP_FACTOR:g} L/R of every motor'),
        'fixed integration step of the model', read_only=True)
    publish_rate: float = declare(
        100.0, 'Hz', POSITIVE, 'rate of joint_states, motor_states, telemetry and /clock in '
        'simulated time; 1/(publish_rate*integration_step) must be whole')
    command_timeout: float = declare(
        0.5, 's', NONNEGATIVE, 'watchdog per joint: voltage 0 when no command arrived for this '
        'long (0 = off)')
    real_time_factor: float = declare(
        1.0, '1', NONNEGATIVE, 'simulated seconds per wall second (0 = as fast as possible)')
    start_paused: bool = declare(False, '', schema.ANY, 'start paused (see ~/resume and '
                                 '~/step)', read_only=True)
    step_count: int = declare(
        1, '1', COUNT, 'integration steps one call of ~/step advances while paused')

    def __post_init__(self) -> None:
        validate_integration_step(self.integration_step)
        schema.validate(self)
        ratio = 1.0 / (self.publish_rate * self.integration_step)
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
            raise ParameterError(
                'publish_rate', self.publish_rate,
                f'1/(publish_rate * integration_step) = {ratio:.6g} must be a whole number '
                f'of integration steps (integration_step = {self.integration_step})')

    @property
    def steps_per_publish(self) -> int:
        """Integration steps between two published samples."""
        return round(1.0 / (self.publish_rate * self.integration_step))

    @property
    def step_ns(self) -> int:
        """The integration step, ns."""
        return round(self.integration_step * NS_PER_S)

    @property
    def command_timeout_ns(self) -> int:
        """The watchdog timeout, ns (0 = off)."""
        return round(self.command_timeout * NS_PER_S)

    @property
    def publish_period_ns(self) -> int:
        """Clock time between re-published samples while paused, ns."""
        return round(NS_PER_S / self.publish_rate)


#: Every parameter of the twin, model ones first.
PARAMETER_SPECS: Final = (*schema.specs(model_params.PlantParams()),
                          *schema.specs(PatientParams()), *schema.specs(TwinSettings()))
#: The runtime's own settings: they mean nothing to the offline simulator.
RUNTIME_SETTINGS: Final = schema.flat_names(TwinSettings())


@dataclass(frozen=True)
class TwinConfig:
    """The whole typed configuration of the twin.

    ``packed`` is the plant packed and checked for the integration step; the runtime's
    simulator uses these tables, so a change is validated and applied from one result.
    """

    packed: PackedPlant
    settings: TwinSettings

    @property
    def plant(self) -> model_params.PlantParams:
        """The plant parameters, the patient strapped in if ``patient.enabled``."""
        return self.packed.params


def build_config(values: Mapping[str, Any]) -> TwinConfig:
    """Build and validate the configuration from flat parameter values.

    :raises ParameterError: naming the first value that breaks a rule.
    """
    return twin_config(effective_plant(values), values)  # the patient strapped in, if enabled


def twin_config(plant: model_params.PlantParams, values: Mapping[str, Any]) -> TwinConfig:
    """Return the configuration of ``plant`` with the runtime settings among ``values``.

    :raises ParameterError: naming the first setting that breaks a rule, or an integration
        step these motors cannot take.
    """
    settings = TwinSettings(**{k: v for k, v in values.items() if k in RUNTIME_SETTINGS})
    # Packed and checked here (motors too fast for the step are refused) so a runtime change
    # is refused instead of failing inside the running twin, and applied from this result.
    return TwinConfig(pack_plant(plant, settings.integration_step), settings)
