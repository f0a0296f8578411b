"""State messages kept serialized: one CDR buffer per topic, patched in place per sample.

A publisher at 1 kHz spent a tenth of its time turning Python messages into C ones and
serializing them. With the joint names and the telemetry layout fixed, the serialized bytes
of two samples differ only in the stamp and the float arrays, always at the same offsets:
each class here serializes one message once (:func:`rclpy.serialization.serialize_message`),
finds the offsets from marker values, and then only writes numbers into its buffer.
``Publisher.publish`` takes the bytes as they are. Each class checks at construction that
its bytes deserialize to the message they stand for, so a different CDR layout fails at
start-up rather than publishing wrong data. (Bytes are not compared: the CDR serializer
leaves its alignment padding unwritten, so two serializations of one message may differ
there.)
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from typing import Any, Final

import numpy as np
from numpy.typing import ArrayLike, NDArray
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock  # type: ignore[import-untyped]
from std_msgs.msg import Float64, Float64MultiArray  # type: ignore[import-untyped]

from llrr_msgs_py.cdr import STAMP, STAMP_OFFSET, is_little_endian, joint_state_layout
from llrr_msgs_py.conversions import (
    TELEMETRY_FIELDS,
    JointArrays,
    joint_state,
    seconds,
    stamp,
    stamp_fields,
    telemetry,
    telemetry_rows,
)
from llrr_msgs_py.names import JOINT_NAMES

#: Values of one message's array, one per joint, as Python floats.
Floats = tuple[float, ...]
#: Marker stamp: its 8 bytes occur nowhere else in the templates.
_MARKER_STAMP: Final = (1_234_567_891, 987_654_321)
_CHECK_TIME: Final = 12.345678901


class LayoutError(RuntimeError):
    """The serialized message does not have the layout the template expects."""


def _markers(count: int) -> list[float]:
    """Return ``count`` distinct doubles whose bytes do not occur by chance in a message."""
    return [-(1234.5678 + k) * 1e200 for k in range(count)]


def _find_once(buffer: bytes, pattern: bytes, what: str) -> int:
    offset = buffer.find(pattern)
    if offset < 0 or buffer.find(pattern, offset + 1) >= 0:
        raise LayoutError(f'cannot locate {what} in the serialized message')
    return offset


def _marked_stamp() -> Any:
    marked = stamp(0.0)
    marked.sec, marked.nanosec = _MARKER_STAMP
    return marked


class _Template:
    """A serialized message whose float arrays (and stamp) sit at fixed offsets.

    :param marked: the message, with :func:`_markers` in its arrays (and
        :data:`_MARKER_STAMP` as its stamp when ``stamped``).
    :param markers: the marker values of each array, to locate them.
    """

    def __init__(self, marked: Any, markers: Sequence[Sequence[float]], *,
                 stamped: bool) -> None:
        serialized = serialize_message(marked)
        self._buffer = bytearray(serialized)
        self._stamp = _find_once(serialized, STAMP.pack(*_MARKER_STAMP), 'the stamp') \
            if stamped else -1
        #: Views of the arrays inside the buffer: write into them.
        self.arrays: list[NDArray[np.float64]] = [
            np.frombuffer(self._buffer, '<f8', len(values), _find_once(
                serialized, np.asarray(values, '<f8').tobytes(), f'array {index}'))
            for index, values in enumerate(markers)]

    def pack(self, time: float | None = None) -> bytes:
        """Return the message's bytes, stamped with ``time`` (seconds) if given."""
        if time is not None:
            STAMP.pack_into(self._buffer, self._stamp, *stamp_fields(time))
        return bytes(self._buffer)


def _check(packed: bytes, expected: Any) -> None:
    if deserialize_message(packed, type(expected)) != expected:
        raise LayoutError(f'{type(expected).__name__}: the patched template does not '
                          'deserialize to the message it stands for')


class JointStateBytes:
    """A ``sensor_msgs/JointState`` of hip, knee, ankle, serialized (see the module)."""

    def __init__(self) -> None:
        """Build the template and check it against a serialized message."""
        n = len(JOINT_NAMES)
        markers = _markers(3 * n)
        arrays = [markers[k * n:(k + 1) * n] for k in range(3)]
        marked = joint_state(0.0, *arrays)
        marked.header.stamp = _marked_stamp()
        self._template = _Template(marked, arrays, stamped=True)
        self._position, self._velocity, self._effort = self._template.arrays
        values = np.arange(3.0 * n).reshape(3, n) / 7.0
        _check(self.pack(_CHECK_TIME, *values), joint_state(_CHECK_TIME, *values))

    def pack(self, time: float, position: ArrayLike, velocity: ArrayLike,
             effort: ArrayLike) -> bytes:
        """Return the bytes of :func:`~llrr_msgs_py.conversions.joint_state` of the same."""
        self._position[:] = position
        self._velocity[:] = velocity
        self._effort[:] = effort
        return self._template.pack(time)


class TelemetryBytes:
    """The ``telemetry`` ``std_msgs/Float64MultiArray``, serialized (see the module).

    It has no stamp: the message goes out with the joint states of the same sample.
    """

    def __init__(self) -> None:
        """Build the template and check it against a serialized message."""
        n = len(JOINT_NAMES)
        markers = _markers(len(TELEMETRY_FIELDS) * n)
        self._template = _Template(
            telemetry({f: markers[k * n:(k + 1) * n] for k, f in enumerate(TELEMETRY_FIELDS)}),
            (markers,), stamped=False)
        self._rows = self._template.arrays[0].reshape(len(TELEMETRY_FIELDS), n)
        rows = {f: np.arange(n) / 7.0 + k for k, f in enumerate(TELEMETRY_FIELDS)}
        _check(self.pack(rows), telemetry(rows))

    def pack(self, rows: Mapping[str, ArrayLike]) -> bytes:
        """Return the bytes of :func:`~llrr_msgs_py.conversions.telemetry` of ``rows``.

        :raises KeyError: for a field of :data:`TELEMETRY_FIELDS` missing from ``rows``.
        """
        for row, field in zip(self._rows, TELEMETRY_FIELDS, strict=True):
            row[:] = rows[field]
        return self._template.pack()


class ClockBytes:
    """A ``rosgraph_msgs/Clock``, serialized (see the module)."""

    def __init__(self) -> None:
        """Build the template and check it against a serialized message."""
        self._template = _Template(Clock(clock=_marked_stamp()), (), stamped=True)
        _check(self.pack(_CHECK_TIME), Clock(clock=stamp(_CHECK_TIME)))

    def pack(self, time: float) -> bytes:
        """Return the bytes of a ``Clock`` at ``time`` (seconds)."""
        return self._template.pack(time)


class Float64Bytes:
    """A ``std_msgs/Float64``, serialized (see the module): a voltage command."""

    def __init__(self) -> None:
        """Build the template and check it against a serialized message."""
        marker = _markers(1)
        self._template = _Template(Float64(data=marker[0]), (marker,), stamped=False)
        self._data = self._template.arrays[0]
        _check(self.pack(_CHECK_TIME), Float64(data=_CHECK_TIME))

    def pack(self, value: float) -> bytes:
        """Return the bytes of a ``Float64`` holding ``value``."""
        self._data[0] = value
        return self._template.pack()


class VoltagesBytes:
    """The ``voltages`` ``std_msgs/Float64MultiArray``, serialized (see the module).

    One value per joint in :data:`JOINT_NAMES` order, no layout: all three commands in one
    write.
    """

    def __init__(self) -> None:
        """Build the template and check it against a serialized message."""
        markers = _markers(len(JOINT_NAMES))
        self._template = _Template(Float64MultiArray(data=markers), (markers,), stamped=False)
        self._data = self._template.arrays[0]
        values = np.arange(len(JOINT_NAMES)) / 7.0
        _check(self.pack(values), Float64MultiArray(data=values.tolist()))

    def pack(self, volts: ArrayLike) -> bytes:
        """Return the bytes of a ``Float64MultiArray`` whose data are ``volts``."""
        self._data[:] = volts
        return self._template.pack()


#: As :func:`~llrr_msgs_py.conversions.seconds` converts a stamp, to the same float.
_NS_PER_S: Final = 1_000_000_000


class JointStateReader:
    """Reads a hip, knee, ankle ``sensor_msgs/JointState`` straight from its CDR bytes.

    A message as the plant publishes it (no ``frame_id``, the contract's names in contract
    order, three values in each array) has one layout: the reader checks a message's bytes
    against it, padding excepted (one integer mask), and unpacks the stamp and the arrays at
    their fixed offsets, skipping the Python message. Any other message (a driver naming
    other joints, another order, a frame) does not match: :meth:`read` returns ``None`` and
    the caller deserializes it. At construction the layout is found in a message that
    :func:`~rclpy.serialization.serialize_message` wrote, by
    :func:`~llrr_msgs_py.cdr.joint_state_layout` (the rule the identification reads bags
    with), and checked by reading that message back.
    """

    def __init__(self) -> None:
        """Find the layout in a serialized message and check it by reading the message.

        :raises LayoutError: if the CDR serializer lays the message out differently.
        """
        n = len(JOINT_NAMES)
        values = np.arange(3.0 * n).reshape(3, n) / 7.0
        message = joint_state(_CHECK_TIME, *values)
        data = serialize_message(message)
        try:
            layout = joint_state_layout(data) if is_little_endian(data) else None
        except struct.error:
            layout = None
        if layout is None or layout.size != len(data):
            raise LayoutError('JointState: the serializer does not write little-endian CDR '
                              'as the reader expects')
        significant = bytearray(len(data))
        for begin, stop in layout.fixed:
            significant[begin:stop] = b'\xff' * (stop - begin)
        self._size = layout.size
        self._mask = int.from_bytes(significant, 'little')
        self._expected = int.from_bytes(data, 'little') & self._mask
        self._arrays = [offset for offset, _ in layout.arrays]
        # The arrays as rows of one pick from the doubles spanning them (each array is
        # 8-aligned, so they sit a whole number of doubles apart).
        first = self._arrays[0]
        self._span = (self._arrays[-1] - first) // 8 + n
        self._pick = np.array([[(offset - first) // 8 + k for k in range(n)]
                               for offset in self._arrays])
        self._doubles = struct.Struct(f'<{self._span}d')
        self._starts = [(offset - first) // 8 for offset in self._arrays]
        read = self.read(data)
        if read is None or read.time != seconds(message.header.stamp) or not np.array_equal(
                np.array((read.position, read.velocity, read.effort)), values):
            raise LayoutError('JointState: the serialized message does not have the layout '
                              'the reader expects')

    def read(self, data: bytes) -> JointArrays | None:
        """Return the arrays of the message in ``data``, or None if it has another layout."""
        read = self.rows(data)
        if read is None:
            return None
        time, rows = read
        return JointArrays(time, rows[0], rows[1], rows[2])

    def rows(self, data: bytes) -> tuple[float, NDArray[np.float64]] | None:
        """Return the stamp (s) and the rows position, velocity, effort, or None as :meth:`read`.

        The rows of one new array: what :meth:`read` returns, without building its
        :class:`~llrr_msgs_py.conversions.JointArrays` (a 1 kHz reader's cheapest way).
        """
        if not self._matches(data):
            return None
        sec, nanosec = STAMP.unpack_from(data, STAMP_OFFSET)
        # Indexed by a (3, n) array of positions: one copy, and its rows cost no unpacking.
        rows = np.frombuffer(data, '<f8', self._span, self._arrays[0])[self._pick]
        return sec + nanosec / _NS_PER_S, rows

    def floats(self, data: bytes) -> tuple[float, Floats, Floats, Floats] | None:
        """Return the stamp (s), position, velocity and effort as Python floats, or None.

        None as :meth:`read`. One unpacking and no arrays: for a reader that only formats a
        few values now and then (a viewer at the display rate), where each numpy call on a
        cold cache cost tens of microseconds.
        """
        if not self._matches(data):
            return None
        sec, nanosec = STAMP.unpack_from(data, STAMP_OFFSET)
        values = self._doubles.unpack_from(data, self._arrays[0])
        n = len(JOINT_NAMES)
        position, velocity, effort = (values[start:start + n] for start in self._starts)
        return sec + nanosec / _NS_PER_S, position, velocity, effort

    def _matches(self, data: bytes) -> bool:
        return len(data) == self._size and \
            int.from_bytes(data, 'little') & self._mask == self._expected


class TelemetryReader:
    """Reads the rows of ``telemetry`` messages, deserializing only when their layout changes.

    Every message of one publisher has the same bytes before its values (the layout, the
    sequence length, the padding: :class:`TelemetryBytes` patches only the values). The
    first message is deserialized and checked, and the offset of its values found; a next
    one of the same size whose bytes up to there are the same is read there, skipping the
    Python message (a viewer of a 1 kHz twin spent a fifth of its time deserializing it).
    Any other message is deserialized and becomes the reference.
    """

    def __init__(self) -> None:
        """Know no layout yet."""
        self._prefix: bytes | None = None
        self._size = 0
        self._values = struct.Struct(f'<{len(TELEMETRY_FIELDS) * len(JOINT_NAMES)}d')

    def floats(self, data: bytes) -> dict[str, Floats]:
        """Return the rows of the message in ``data`` by field name, as Python floats.

        The rows of ``telemetry_rows``, unpacked in one go (no arrays: a viewer at the
        display rate formats a few of them).

        :raises MessageError: if the layout is not :data:`TELEMETRY_FIELDS` x joints.
        """
        n = len(JOINT_NAMES)
        prefix = self._prefix
        if prefix is not None and len(data) == self._size and data.startswith(prefix):
            values = self._values.unpack_from(data, len(prefix))
        else:
            self._prefix = None
            rows = telemetry_rows(deserialize_message(data, Float64MultiArray))
            table = np.array([rows[field] for field in TELEMETRY_FIELDS])
            offset = data.find(table.astype('<f8').tobytes())
            if offset >= 0:
                self._prefix, self._size = bytes(data[:offset]), len(data)
            values = tuple(table.ravel().tolist())
        return {field: values[n * i:n * (i + 1)] for i, field in enumerate(TELEMETRY_FIELDS)}
