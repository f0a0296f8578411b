"""Where the fields of a little-endian CDR ``sensor_msgs/JointState`` lie (no ROS imports).

One rule for both readers of joint states as bytes: the controller's
:class:`~llrr_msgs_py.serialized.JointStateReader` builds its checked template from the
layout of one serialized message, and the identification reads a whole bag of one layout at
once (``llrr_sim.identify.recording``). CDR aligns a primitive to its size, counted from the
end of the 4-byte encapsulation header; a string or a sequence starts with its uint32 length
(a string's counts its closing NUL).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Final

#: Bytes of the encapsulation header (representation id, options).
ENCAPSULATION: Final = 4
#: The header stamp, int32 sec and uint32 nanosec, at :data:`STAMP_OFFSET` (after the
#: encapsulation header).
STAMP: Final = struct.Struct('<iI')
STAMP_OFFSET: Final = ENCAPSULATION
_UINT32: Final = struct.Struct('<I')


def is_little_endian(data: bytes) -> bool:
    """Return whether ``data`` is little-endian CDR (the encapsulation ``CDR_LE``)."""
    return data[1] == 1


def align(offset: int, size: int) -> int:
    """Return ``offset`` (in the whole buffer) aligned as CDR aligns a ``size``-byte value."""
    return ENCAPSULATION + -(-(offset - ENCAPSULATION) // size) * size


@dataclass(frozen=True)
class JointStateLayout:
    """Where the fields of one serialized ``JointState`` lie, as byte offsets into it.

    ``fixed``: byte ranges of the header, the frame id, the names and the array lengths:
    everything but the stamp, the array values and the padding. ``arrays``: offset and
    length of the position, velocity and effort arrays. ``size``: bytes up to the end of the
    effort array (the whole message).
    """

    names: tuple[str, ...]
    fixed: tuple[tuple[int, int], ...]
    arrays: tuple[tuple[int, int], ...]
    size: int


def joint_state_layout(data: bytes) -> JointStateLayout:
    """Return the layout of one little-endian CDR ``sensor_msgs/JointState``.

    :raises struct.error: if ``data`` ends before its fields do.
    """
    fixed = [(0, ENCAPSULATION)]

    def length(offset: int) -> tuple[int, int]:
        """Return the uint32 length aligned from ``offset``, and the offset after it."""
        start = align(offset, 4)
        fixed.append((start, start + 4))
        return int(_UINT32.unpack_from(data, start)[0]), start + 4

    def string(offset: int) -> tuple[str, int]:
        size, start = length(offset)
        fixed[-1] = (fixed[-1][0], start + size)
        return bytes(data[start:start + size - 1]).decode(), start + size

    _, offset = string(STAMP_OFFSET + 8)  # frame_id
    count, offset = length(offset)
    names = []
    for _ in range(count):
        name, offset = string(offset)
        names.append(name)
    arrays = []
    for _ in range(3):  # position, velocity, effort
        count, offset = length(offset)
        if count:
            offset = align(offset, 8)
        arrays.append((offset, count))
        offset += 8 * count
    return JointStateLayout(tuple(names), tuple(fixed), tuple(arrays), offset)
