"""Allocation-free 3-vector arithmetic on tuples for the compiled kernels."""

from __future__ import annotations

from typing import Final

from numba import njit

Vec = tuple[float, float, float]

# Floating-point contraction (FMA) and reassociation, but no assumption that values are
# finite: the kernels compare with infinities.
FAST_MATH: Final = {'contract', 'reassoc', 'nsz', 'arcp'}


@njit(cache=True, inline='always', fastmath=FAST_MATH)
def add(a: Vec, b: Vec) -> Vec:
    """Return ``a + b``."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit(cache=True, inline='always', fastmath=FAST_MATH)
def sub(a: Vec, b: Vec) -> Vec:
    """Return ``a - b``."""
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(cache=True, inline='always', fastmath=FAST_MATH)
def scale(s: float, a: Vec) -> Vec:
    """Return ``s a``."""
    return (s * a[0], s * a[1], s * a[2])


@njit(cache=True, inline='always', fastmath=FAST_MATH)
def dot(a: Vec, b: Vec) -> float:
    """Return ``a . b``."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, inline='always', fastmath=FAST_MATH)
def cross(a: Vec, b: Vec) -> Vec:
    """Return ``a x b``."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
