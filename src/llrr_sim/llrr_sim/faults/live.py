"""The live twin's faults: injected at a simulated time, applied around each integration chunk.

:class:`LiveFaults` holds the fault table of a running :class:`~llrr_sim.model.simulator.
Simulator` and applies it with the compiled functions of :mod:`llrr_sim.faults.kernels`, the
ones the offline closed loop runs: before a chunk, :meth:`~LiveFaults.before_chunk` brings the
plant's tables up to date and returns the voltages the motors get and the torque added;
each sample to publish goes through :meth:`~LiveFaults.sense`. :attr:`~LiveFaults.acted`
keeps when the faults first changed anything, as the offline loop's ``fault_acted`` does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from llrr_sim.faults import kernels
from llrr_sim.faults.spec import NO_FAULTS, Fault, fault_table, parse_fault
from llrr_sim.model import sampling
from llrr_sim.model.params import PlantParams
from llrr_sim.model.simulator import Simulator, pack_plant

FloatArray = NDArray[np.float64]


class LiveFaults:
    """The faults of one simulator, on its simulated time.

    :param sim: the simulator the faults act on.
    :param nominal: its joint table without faults (as packed).
    :param period: seconds between two chunks (sizes the delay ring).
    """

    def __init__(self, sim: Simulator, nominal: FloatArray, period: float) -> None:
        self._sim = sim
        self._period = period
        self._faults: tuple[Fault, ...] = ()
        self._table = NO_FAULTS.copy()
        self._work = np.zeros(0)
        self._acted = math.nan
        self.rebase(nominal)

    @property
    def faults(self) -> tuple[Fault, ...]:
        """The faults injected so far (onsets in simulated seconds), in order."""
        return self._faults

    @property
    def acted(self) -> float:
        """Simulated s of the first chunk or sample a fault changed; NaN: none since a clear.

        Changed: the plant's joint table, a voltage, the torque or a reading (one that does
        not arrive too), as in the offline loop (``ExerciseRun.fault_acted``): an
        obstruction acts once the leg reaches it, most faults at their onset.
        """
        return self._acted

    def _note(self, t: float, changed: bool) -> None:
        if changed and math.isnan(self._acted):
            self._acted = t

    def __bool__(self) -> bool:
        return bool(self._faults) or self._signature != 0

    def rebase(self, nominal: FloatArray) -> None:
        """Take ``nominal`` as the joint table without faults (after a change of parameters)."""
        self._nominal = nominal.copy()
        self._faulted = nominal.copy()
        self._signature = -1 if self._faults else 0

    def inject(self, faults: Sequence[Fault], now: float) -> None:
        """Add ``faults``, their onsets and ends counted from ``now`` (simulated s)."""
        shifted = tuple(fault.shifted(now) for fault in faults)
        self._faults += shifted
        self._table = np.concatenate([self._table, fault_table(shifted)])
        size = kernels.work_size(self._table, self._period)
        if size != len(self._work):
            self._work = np.zeros(size)

    def clear(self) -> None:
        """Remove every fault; the plant's own tables apply again from the next chunk."""
        self._faults = ()
        self._table = NO_FAULTS.copy()
        self._work = np.zeros(0)
        self._acted = math.nan

    def before_chunk(self, t: float, command: FloatArray, external: FloatArray, supply: float
                     ) -> tuple[FloatArray, FloatArray]:
        """Return the voltages the motors get and the external torque, for a chunk from ``t``.

        Brings the simulator's joint table and state up to the faults active at ``t`` first.
        """
        signature = kernels.plant_signature(self._table, t)
        if signature != self._signature:
            x = self._sim.state
            kernels.fault_plant(self._table, t, self._nominal, self._faulted, x)
            self._sim.override(self._faulted, x)
            self._signature = signature
            self._note(t, bool(np.any(self._faulted != self._nominal)))
        x = self._sim.state
        voltage = np.array(kernels.actuated(self._table, self._work, t,
                                            (command[0], command[1], command[2]), supply))
        torque = np.array(kernels.fault_torque(self._table, t, (x[0], x[1], x[2]),
                                               (x[3], x[4], x[5])))
        self._note(t, bool(np.any(voltage != command) or np.any(torque != 0.0)))
        return voltage, external + torque

    def sense(self, t: float, rows: FloatArray) -> bool:
        """Change the joint states of a sample block (:mod:`~llrr_sim.model.sampling`) in place.

        :return: whether the sample arrives at all (not during ``states_lost``).
        """
        q, qd, i = rows[sampling.POSITION], rows[sampling.VELOCITY], rows[sampling.CURRENT]
        position, velocity, current, arrived = kernels.sensed(
            self._table, t, (q[0], q[1], q[2]), (qd[0], qd[1], qd[2]), (i[0], i[1], i[2]))
        changed = np.array((position, velocity, current)) != np.array((q, qd, i))
        self._note(t, not arrived or bool(np.any(changed)))
        rows[sampling.POSITION], rows[sampling.VELOCITY] = position, velocity
        rows[sampling.CURRENT] = current
        return bool(arrived)


def warm_up() -> None:
    """Load or compile the kernels :class:`LiveFaults` calls: at start-up, not at a first fault."""
    packed = pack_plant(PlantParams())
    live = LiveFaults(Simulator(packed), packed.joints, 0.01)
    live.inject([parse_fault({'kind': 'command_delay', 'joint': 'all', 'onset': 0.0,
                              'delay': 0.01}),
                 parse_fault({'kind': 'open_circuit', 'joint': 'all', 'onset': 0.0})], 0.0)
    live.before_chunk(0.0, np.zeros(3), np.zeros(3), packed.params.supply_voltage)
    live.sense(0.0, sampling.new_block())
