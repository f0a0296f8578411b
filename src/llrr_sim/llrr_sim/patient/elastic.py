"""Passive elastic joint moments of Riener & Edrich (1999), mapped to the paper's frames.

Source: R. Riener, T. Edrich, "Identification of passive elastic joint moments in the lower
extremities", J. Biomech. 32(5):539-544, 1999, eq. (4)-(6). In their frames (angles in
degrees; hip flexion, knee flexion and ankle plantarflexion positive; each moment positive in
the direction of its joint's positive angle):

    M_H = exp(1.4655 - 0.0034 phi_K - 0.0750 phi_H) - exp(1.3403 - 0.0226 phi_K + 0.0305 phi_H)
          + 8.072
    M_K = exp(1.800 - 0.0460 phi_A - 0.0352 phi_K + 0.0217 phi_H)
          - exp(-3.971 - 0.0004 phi_A + 0.0495 phi_K - 0.0128 phi_H) - 4.820
          + exp(2.220 - 0.150 phi_K)
    M_A = exp(2.1016 - 0.0843 phi_A - 0.0176 phi_K) - exp(-7.9763 + 0.1949 phi_A + 0.0008 phi_K)
          - 1.792

The paper's frames (``docs/model.md``): hip flexion = q1 + pi/2, knee flexion = -q2, ankle
dorsiflexion = q3 - pi/2, so phi = (180/pi) (S q + O) with S = diag(1, -1, -1) and
O = (pi/2, 0, pi/2), and the joint torque is tau_j = S_jj M_j. Each term
exp(alpha + beta . phi) becomes exp(a + b . q) with a = alpha + (180/pi) beta . O and
b = (180/pi) beta * diag(S). The knee's last exponent is 0.150 per degree, not 1.50: see
``docs/patient.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

DEG: Final = 180.0 / math.pi
#: Joint-frame signs S and offsets O [rad]: phi_rad = S q + O (Riener & Edrich's angles).
FRAME_SIGN: Final = (1.0, -1.0, -1.0)
FRAME_OFFSET: Final = (math.pi / 2, 0.0, math.pi / 2)
#: What ``S q + O`` measures at each joint (:func:`anatomical_angles`).
ANATOMICAL: Final = ('hip flexion', 'knee flexion', 'ankle plantarflexion')


@dataclass(frozen=True)
class Term:
    """One term ``sign * exp(alpha + beta . phi)`` of Riener & Edrich, phi in degrees."""

    sign: float
    alpha: float
    beta: tuple[float, float, float]  # per degree of (phi_H, phi_K, phi_A)


@dataclass(frozen=True)
class JointMoment:
    """The elastic moment of one joint in Riener & Edrich's frame: terms plus a constant."""

    terms: tuple[Term, ...]
    constant: float


#: Eq. (4)-(6) of Riener & Edrich 1999, hip, knee, ankle.
RIENER_EDRICH: Final = (
    JointMoment((Term(1.0, 1.4655, (-0.0750, -0.0034, 0.0)),
                 Term(-1.0, 1.3403, (0.0305, -0.0226, 0.0))), 8.072),
    JointMoment((Term(1.0, 1.800, (0.0217, -0.0352, -0.0460)),
                 Term(-1.0, -3.971, (-0.0128, 0.0495, -0.0004)),
                 Term(1.0, 2.220, (0.0, -0.150, 0.0))), -4.820),
    JointMoment((Term(1.0, 2.1016, (0.0, -0.0176, -0.0843)),
                 Term(-1.0, -7.9763, (0.0, 0.0008, 0.1949))), -1.792),
)


def anatomical_angles(q: ArrayLike) -> FloatArray:
    """Return Riener & Edrich's (hip flexion, knee flexion, ankle plantarflexion) in degrees."""
    angles: FloatArray = DEG * (np.asarray(FRAME_SIGN) * np.asarray(q, dtype=float)
                                + np.asarray(FRAME_OFFSET))
    return angles


@dataclass(frozen=True)
class PaperTerm:
    """One term ``scale * exp(exponent_offset + exponent_gain . q)``, q in the paper's rad."""

    scale: float
    exponent_offset: float
    exponent_gain: tuple[float, float, float]


def paper_terms(joint: int) -> tuple[tuple[PaperTerm, ...], float]:
    """Return joint ``joint``'s terms and constant torque in the paper's frames (N m, rad)."""
    moment = RIENER_EDRICH[joint]
    terms = []
    for term in moment.terms:
        offset = term.alpha + DEG * sum(b * o for b, o in zip(term.beta, FRAME_OFFSET,
                                                             strict=True))
        gain = tuple(DEG * b * s for b, s in zip(term.beta, FRAME_SIGN, strict=True))
        terms.append(PaperTerm(FRAME_SIGN[joint] * term.sign, offset,
                               (gain[0], gain[1], gain[2])))
    return tuple(terms), FRAME_SIGN[joint] * moment.constant


def elastic_torque(q: ArrayLike) -> FloatArray:
    """Return the elastic joint torques [N m] on (q1, q2, q3) at posture ``q`` [rad].

    Evaluated from the paper-frame coefficients, as the model's kernels do. Accepts one
    posture ``(3,)`` or many ``(n, 3)``.
    """
    q = np.asarray(q, dtype=float)
    torque = np.zeros(q.shape)
    for joint in range(3):
        terms, constant = paper_terms(joint)
        total = np.full(q.shape[:-1], constant)
        for term in terms:
            total = total + term.scale * np.exp(term.exponent_offset
                                                + q @ np.asarray(term.exponent_gain))
        torque[..., joint] = total
    return torque
