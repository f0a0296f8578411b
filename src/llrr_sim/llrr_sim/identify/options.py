"""The identification layer's settings, importable without numba or scipy.

The ``llrr identify`` and ``llrr excite`` parsers show these defaults; the modules that use
them (:mod:`~llrr_sim.identify.excite`, :mod:`~llrr_sim.identify.fit`,
:mod:`~llrr_sim.identify.shadow`) import them from here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

from llrr_sim.identify.errors import IdentifyError

#: The control layer's default ``safety.rom_margin`` (5 degrees).
DEFAULT_ROM_MARGIN: Final = math.radians(5.0)
#: Seconds of the smooth entry from the initial pose into the multisine.
BLEND: Final = 2.0


@dataclass(frozen=True)
class ExcitationSpec:
    """What to design; seconds, hertz, rad, V."""

    duration: float = 60.0
    stick_fraction: float = 0.3
    period: float = 10.0
    band: tuple[float, float] = (0.1, 1.2)
    amplitude_fraction: float = 0.3
    centre_bias: float = 0.3
    max_speed: float = 1.5
    max_voltage: float = 18.0
    rom_margin: float = DEFAULT_ROM_MARGIN
    command_rate: float = 100.0
    ramp_speed: float = 0.08
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.duration > 2 * BLEND + 3 * 4.0:
            raise IdentifyError(f'excitation duration {self.duration} s: must be longer than '
                                f'{2 * BLEND + 12:g} s')
        low, high = self.band
        if not 0.0 < low < high:
            raise IdentifyError(f'band {self.band}: expected 0 < low < high Hz')
        if self.period * low < 1.0 - 1e-9:
            raise IdentifyError(f'band starts at {low} Hz, below 1 / period = '
                                f'{1.0 / self.period:g} Hz')
        for name in ('max_speed', 'max_voltage', 'command_rate', 'ramp_speed'):
            if not getattr(self, name) > 0.0:
                raise IdentifyError(f'{name} must be > 0')


@dataclass(frozen=True)
class FitOptions:
    """How the fit runs."""

    segment: float = 1.0
    integration_step: float = 1.0e-3
    #: trf's evaluations per stage of the coarse fit. On live bags trf converged in 13-47
    #: (78 from one start); at 25 it had stopped on the way, once 6 % off in a static
    #: friction.
    max_evaluations: int = 60
    residual_period: float = 0.01
    #: Evaluations of the fit on all segments, after the coarse fit on short ones.
    final_evaluations: int = 8
    #: Seconds from a command's place in a bag (the joint state heard before it) to when
    #: the driver applied it; bags with applied voltages ignore it.
    command_delay: float = 0.0


#: The shadow twin's defaults, s: resync period and residual window.
DEFAULT_RESYNC_PERIOD: Final = 1.0
DEFAULT_WINDOW: Final = 0.5
