"""Exceptions of the plant model: :class:`~llrr_sim.schema.ParameterError`, the schema's."""

from __future__ import annotations

from llrr_sim.schema import ParameterError

__all__ = ['ParameterError']
