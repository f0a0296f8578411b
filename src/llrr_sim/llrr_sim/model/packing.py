"""Parameters packed into flat float arrays for the compiled kernels.

The numba kernels take a ``(3, N_JOINT_COLUMNS)`` joint table and a plant vector; the column
constants below are the only place that knows the layout. Each joint row also carries the
link's resolved inertia and its passive-moment coefficients (:mod:`llrr_sim.model.passive`);
the plant vector carries the passive switch and the external torque held over the current
step (an input, written by the integrator, zero after packing).

Inside the kernels the tables travel as tuples (:func:`joint_rows`, :func:`plant_row`,
:func:`held_torque`, unpacked once at an entry point): arrays passed between compiled
functions are reference-counted with atomic instructions, a third of a step's time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Final, cast

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic
from numpy.typing import NDArray

from llrr_sim.model.params import JointParams, PlantParams
from llrr_sim.model.passive import MAX_TERMS, PassiveMoments
from llrr_sim.model.vec3 import Vec

ALPHA: Final = 0
LENGTH: Final = 1
D: Final = 2
THETA_OFFSET: Final = 3
MASS: Final = 4
COM: Final = 5
STATIC: Final = 6
COULOMB: Final = 7
VISCOUS: Final = 8
KM: Final = 9
KE: Final = 10
INDUCTANCE: Final = 11
RESISTANCE: Final = 12
ROTOR: Final = 13
GEAR: Final = 14
QMIN: Final = 15
QMAX: Final = 16
COS_ALPHA: Final = 17
SIN_ALPHA: Final = 18
INERTIA: Final = 19
PASSIVE_OFFSET: Final = 20
PASSIVE_SCALE: Final = 21  # MAX_TERMS columns s_jk
PASSIVE_EXPONENT: Final = PASSIVE_SCALE + MAX_TERMS  # MAX_TERMS columns a_jk
PASSIVE_GAIN: Final = PASSIVE_EXPONENT + MAX_TERMS  # MAX_TERMS x 3 columns b_jk, k major
PASSIVE_DAMPING: Final = PASSIVE_GAIN + 3 * MAX_TERMS
SPASTIC_GAIN_POS: Final = PASSIVE_DAMPING + 1
SPASTIC_GAIN_NEG: Final = PASSIVE_DAMPING + 2
SPASTIC_THRESHOLD_POS: Final = PASSIVE_DAMPING + 3
SPASTIC_THRESHOLD_NEG: Final = PASSIVE_DAMPING + 4
N_JOINT_COLUMNS: Final = PASSIVE_DAMPING + 5

GX: Final = 0
GY: Final = 1
GZ: Final = 2
SUPPLY: Final = 3
LIMITS: Final = 4
PASSIVE: Final = 5  # 1.0 when the passive moments are enabled
EXTERNAL: Final = 6  # 3 columns: external joint torque held over the current step
N_PLANT_COLUMNS: Final = 9

#: One joint row as a tuple (:data:`N_JOINT_COLUMNS` floats), the three rows, and the plant
#: vector's constants (its columns before :data:`EXTERNAL`).
JointRow = tuple[float, ...]
JointRows = tuple[JointRow, JointRow, JointRow]
PlantRow = tuple[float, ...]
# numba's code-generation helpers carry no annotations.
_cgutils: Any = cgutils


@intrinsic
def _leading_items(typingctx: object, array: types.Type, length: types.Type) -> object:
    # The first ``length`` (a compile-time constant) items of a 1-D array as a tuple, one
    # load each (numba's to_fixed_tuple copies the tuple per item: 1.4 us for a joint table).
    if not (isinstance(array, types.Array) and array.ndim == 1
            and isinstance(length, types.IntegerLiteral)):
        return None
    tuple_type = types.UniTuple(array.dtype, length.literal_value)  # type: ignore[no-untyped-call]

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        array_type = signature.args[0]
        view = context.make_array(array_type)(context, builder, args[0])
        shape = _cgutils.unpack_tuple(builder, view.shape)
        strides = _cgutils.unpack_tuple(builder, view.strides)
        items = [context.unpack_value(builder, array_type.dtype, _cgutils.get_item_pointer2(
            context, builder, view.data, shape, strides, array_type.layout,
            [context.get_constant(types.intp, i)])) for i in range(tuple_type.count)]
        return context.make_tuple(builder, tuple_type, items)

    return tuple_type(array, length), codegen


#: ``as_tuple(array, n)``: the first ``n`` (a constant, at most ``len(array)``) items of a 1-D
#: array as a tuple, in compiled code.
as_tuple = cast(Callable[[NDArray[np.float64], int], tuple[float, ...]], _leading_items)


@njit(cache=True, inline='always')
def joint_rows(joints: NDArray[np.float64]) -> JointRows:
    """Return the joint table as :data:`JointRows`."""
    return (as_tuple(joints[0], N_JOINT_COLUMNS), as_tuple(joints[1], N_JOINT_COLUMNS),
            as_tuple(joints[2], N_JOINT_COLUMNS))


@njit(cache=True, inline='always')
def plant_row(plant: NDArray[np.float64]) -> PlantRow:
    """Return the plant vector's constants as :data:`PlantRow` (without the external torque)."""
    return as_tuple(plant, EXTERNAL)


@njit(cache=True, inline='always')
def held_torque(plant: NDArray[np.float64]) -> Vec:
    """Return the external torque the plant vector holds."""
    return plant[EXTERNAL], plant[EXTERNAL + 1], plant[EXTERNAL + 2]


def pack_joint(joint: JointParams) -> NDArray[np.float64]:
    """Return one row of the joint table, without passive moments."""
    row = np.zeros(N_JOINT_COLUMNS)
    row[ALPHA] = joint.dh_alpha
    row[LENGTH] = joint.length
    row[D] = joint.dh_d
    row[THETA_OFFSET] = joint.dh_theta_offset
    row[MASS] = joint.mass
    row[COM] = joint.com_distance
    row[STATIC] = joint.static_friction
    row[COULOMB] = joint.coulomb_friction
    row[VISCOUS] = joint.viscous_friction
    row[KM] = joint.torque_constant
    row[KE] = joint.back_emf_constant
    row[INDUCTANCE] = joint.inductance
    row[RESISTANCE] = joint.resistance
    row[ROTOR] = joint.rotor_inertia
    row[GEAR] = joint.gear_ratio
    row[QMIN] = joint.position_min
    row[QMAX] = joint.position_max
    row[COS_ALPHA] = math.cos(joint.dh_alpha)
    row[SIN_ALPHA] = math.sin(joint.dh_alpha)
    row[INERTIA] = joint.link_inertia
    return row


def pack_passive(joints: NDArray[np.float64], passive: PassiveMoments) -> None:
    """Write the coefficients of ``passive`` into the joint table ``joints`` in place."""
    for j, row in enumerate(joints):
        row[PASSIVE_OFFSET] = passive.offset[j]
        row[PASSIVE_SCALE:PASSIVE_SCALE + MAX_TERMS] = passive.scale[j]
        row[PASSIVE_EXPONENT:PASSIVE_EXPONENT + MAX_TERMS] = passive.exponent_offset[j]
        row[PASSIVE_GAIN:PASSIVE_DAMPING] = np.ravel(passive.exponent_gain[j])
        row[PASSIVE_DAMPING] = passive.damping[j]
        row[SPASTIC_GAIN_POS], row[SPASTIC_GAIN_NEG] = passive.spastic_gain[j]
        row[SPASTIC_THRESHOLD_POS], row[SPASTIC_THRESHOLD_NEG] = passive.spastic_threshold[j]


def pack(params: PlantParams) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return ``(joints, plant)``: the joint table and the plant vector of ``params``."""
    joints = np.array([pack_joint(joint) for joint in params.joints])
    pack_passive(joints, params.passive)
    plant = np.zeros(N_PLANT_COLUMNS)
    plant[GX:GZ + 1] = params.gravity
    plant[SUPPLY] = params.supply_voltage
    plant[LIMITS] = 1.0 if params.limits_enabled else 0.0
    plant[PASSIVE] = 1.0 if params.passive.enabled else 0.0
    return joints, plant
