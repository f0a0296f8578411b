"""The twin runtime: the loop of the digital twin without ROS (see docs/architecture.md).

:mod:`~llrr_sim.twin.config` (typed configuration and its parameter specs),
:mod:`~llrr_sim.twin.commands` (command hold and watchdog), :mod:`~llrr_sim.twin.pacing`
(steps owed to a clock) and :mod:`~llrr_sim.twin.runtime` (:class:`TwinRuntime`, one
``tick()`` driven by an injected clock). Imports the model, :mod:`llrr_sim.schema`,
the patient and the contract's names only.
"""
