"""Faults injected into the twin: sensors, drivers and power, mechanics, communication, patient.

ROS-free (numpy, numba). :mod:`~llrr_sim.faults.spec` reads faults (YAML, ``--fault``
entries) into a fault table; :mod:`~llrr_sim.faults.kernels` applies it, compiled, in the
offline closed loop and in the live twin (:mod:`~llrr_sim.faults.live`). See
``docs/safety.md``, Faults.
"""
