"""Allocation-free 3-vector arithmetic on tuples for the compiled kernels."""

from __future__ import annotations

from numba import njit

Vec = tuple[float, float, float]

# No kernel of the model compiles with fastmath: contraction, reassociation and reciprocals
# let LLVM round differently wherever a function is inlined or linked, so the bits would
# depend on numba's cache state (docs/model.md, "Determinism").


@njit(cache=True, inline='always')
def add(a: Vec, b: Vec) -> Vec:
    """Return ``a + b``."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit(cache=True, inline='always')
def sub(a: Vec, b: Vec) -> Vec:
    """Return ``a - b``."""
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(cache=True, inline='always')
def scale(s: float, a: Vec) -> Vec:
    """Return ``s a``."""
    return (s * a[0], s * a[1], s * a[2])


@njit(cache=True, inline='always')
def dot(a: Vec, b: Vec) -> float:
    """Return ``a . b``."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, inline='always')
def cross(a: Vec, b: Vec) -> Vec:
    """Return ``a x b``."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
