"""A bag as the identification needs it: samples on one clean time axis, checked.

:func:`load_recording` reads a bag of the robot (or the twin), its topics found as
:func:`~llrr_sim.analysis.twin.twin_topics` finds them, and returns a :class:`Recording`:
per sample the joint positions and velocities (``joint_states``), the motor currents
(``motor_states`` effort, when recorded and sampled with the joint states) and the voltage
held over the interval that follows the sample. That voltage is what the driver applied
when the bag has it: the ``voltage`` row of ``telemetry`` (the twin publishes one per joint
state, the voltage applied in the steps ending at that sample; a real driver publishes the
same row, docs/interface.md). Without it, the ``<joint>/voltage`` and ``voltages`` commands
are taken by the twin alignment rule of :mod:`llrr_sim.analysis.twin` at the times the
recorder heard them (:attr:`Recording.voltage_source` says which). What cannot be used is
one :class:`~llrr_sim.identify.errors.IdentifyError` line.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import NDArray

from llrr_msgs_py.cdr import (
    ENCAPSULATION,
    STAMP,
    STAMP_OFFSET,
    align,
    is_little_endian,
    joint_state_layout,
)
from llrr_msgs_py.conversions import TELEMETRY_FIELDS
from llrr_msgs_py.names import JOINT_NAMES, TELEMETRY, VOLTAGES, voltage_topic
from llrr_sim.analysis.twin import command_events, index_offset, twin_topics
from llrr_sim.bag.errors import BagError
from llrr_sim.bag.reader import BagReader
from llrr_sim.identify.errors import IdentifyError

FloatArray = NDArray[np.float64]

#: A joint whose angle spans less than this over a recording did not move (rad, about 70
#: counts of a 4096-count encoder behind a 19:1 gearbox).
MIN_MOTION: Final = 0.005
#: :attr:`Recording.voltage_source` values.
APPLIED: Final = 'applied (telemetry voltage)'
COMMANDED: Final = 'commanded (command log times)'


@dataclass(frozen=True)
class Recording:
    """One bag's samples; ``time`` (N,) s, the others (N, 3) in hip, knee, ankle order.

    ``voltage[k]`` is held from ``time[k]`` to ``time[k + 1]`` (the last row is unused).
    ``current`` is ``None`` when the bag has no ``motor_states``. ``voltage_source`` is
    :data:`APPLIED` (the driver's own report) or :data:`COMMANDED` (the commands as heard).
    """

    name: str
    time: FloatArray
    position: FloatArray
    velocity: FloatArray
    current: FloatArray | None
    voltage: FloatArray
    voltage_source: str = COMMANDED
    #: Per sample, whether the interval after it is as recorded (``None``: all are). Not
    #: where the recorder lost a joint state, motor state or telemetry message (their
    #: values are filled in from neighbours, for filters; the fit's segments skip them).
    intact: NDArray[np.bool_] | None = None

    @property
    def period(self) -> float:
        """The sample period, s."""
        return float(np.median(np.diff(self.time)))

    @property
    def duration(self) -> float:
        """Seconds from the first to the last sample."""
        return float(self.time[-1] - self.time[0])

    def moving(self) -> NDArray[np.bool_]:
        """Per joint, whether its angle spans at least :data:`MIN_MOTION`."""
        span: NDArray[np.bool_] = np.ptp(self.position, axis=0) >= MIN_MOTION
        return span

    def window(self, start: int, stop: int) -> Recording:
        """Return samples ``start:stop`` as a recording of their own."""
        current = None if self.current is None else self.current[start:stop]
        return Recording(self.name, self.time[start:stop], self.position[start:stop],
                         self.velocity[start:stop], current, self.voltage[start:stop],
                         self.voltage_source,
                         None if self.intact is None else self.intact[start:stop])


def regular_times(stamps: FloatArray) -> FloatArray:
    """Return the sample times with stamp jitter removed, when the samples are periodic.

    A driver samples on a fixed period but stamps each sample a little late or early; a
    straight line through (sample index, stamp) recovers the sampling instants. Sample
    indices are the message numbers, or, when messages were lost, each gap counted in median
    periods (then the jitter must stay within a quarter period; else within one). Stamps a
    period or more from the line are not jitter: then the stamps are returned as they are.
    """
    if len(stamps) < 3:
        return stamps
    gaps = np.diff(stamps)
    counted = np.concatenate(([0.0], np.cumsum(np.rint(gaps / float(np.median(gaps))))))
    for index, tolerance in ((np.arange(len(stamps), dtype=np.float64), 1.0),
                             (counted, 0.5)):
        slope, offset = np.polyfit(index, stamps - stamps[0], 1)
        line: FloatArray = stamps[0] + offset + slope * index
        if slope > 0 and np.max(np.abs(line - stamps)) < tolerance * slope:
            return line
    return stamps


def load_recording(bag: Path | str) -> Recording:
    """Read and check one bag.

    :raises IdentifyError: for an unreadable bag, missing topics, non-monotonic stamps, joint
        names of another robot, or a bag in which nothing moves.
    """
    name = str(bag)
    try:
        raw, sequences = _read(bag)
    except BagError as error:
        raise IdentifyError(f'{name}: {error}') from None
    states = raw.get(JOINT_STATES_ROLE)
    if not states:
        found = _topic_list(raw)
        raise IdentifyError(f'{name}: no joint_states topic (topics found: {found})')
    stamps, position, velocity, _ = _joint_states(states, name, 'joint_states')
    if position is None or velocity is None:
        raise IdentifyError(f'{name}: joint_states without positions and velocities')
    time = stamps / 1e9
    backwards = np.flatnonzero(np.diff(stamps) <= 0)
    if backwards.size:
        k = int(backwards[0])
        raise IdentifyError(f'{name}: joint_states stamps not increasing at message {k + 1} '
                            f'({time[k]:.6f} s then {time[k + 1]:.6f} s)')
    if len(stamps) < 10:
        raise IdentifyError(f'{name}: only {len(stamps)} joint states')
    log_times = np.array([m[0] for m in states], dtype=np.int64)
    current, matched = None, np.ones(len(stamps), dtype=np.bool_)
    if raw.get(MOTOR_STATES_ROLE):
        motor_stamps, _, _, effort = _joint_states(raw[MOTOR_STATES_ROLE], name,
                                                   'motor_states')
        current, matched = _matched(motor_stamps, effort, stamps)
    applied = _applied(raw.get(TELEMETRY, []), sequences.get(TELEMETRY), log_times,
                       sequences[JOINT_STATES_ROLE])
    if applied is None:
        recording = Recording(name, regular_times(time), position, velocity, current,
                              _voltages(raw, log_times, name), COMMANDED)
    else:
        kept = np.asarray(np.isfinite(applied).all(axis=1), dtype=np.bool_)
        recording = Recording(name, regular_times(time), position, velocity, current,
                              _filled(applied), APPLIED, kept)
    recording = _with_losses(recording, matched)
    if not recording.moving().any():
        raise IdentifyError(f'{name}: no motion (every joint spans less than '
                            f'{MIN_MOTION} rad)')
    return recording


JOINT_STATES_ROLE: Final = 'joint_states'
MOTOR_STATES_ROLE: Final = 'motor_states'
_Raw = dict[str, list[tuple[int, bytes]]]


def _read(bag: Path | str) -> tuple[_Raw, dict[str, NDArray[np.int64]]]:
    """Return the raw messages of the twin's roles (as ``twin_topics`` finds them).

    Key ``''`` lists every topic of the bag (for error messages). Second, per role, the
    publisher's sequence numbers and publish times of its messages, (N, 2), in the same
    order (0 where not recorded).
    """
    with BagReader(bag) as reader:
        roles = twin_topics(list(reader.topics))
        by_topic = {topic: role for role, topic in roles.items()}
        found: dict[str, list[tuple[int, int, int, bytes]]] = {role: [] for role in roles}
        for message in reader.messages(list(by_topic), ordered=False):
            found[by_topic[message.topic]].append((message.log_time, message.sequence,
                                                   message.publish_time, message.data))
        topics = list(reader.topics)
    raw: _Raw = {'': [(0, topic.encode()) for topic in topics]}
    numbers = {}
    for role, messages in found.items():
        messages.sort(key=lambda m: m[0])  # log-time order (stable: ties keep file order)
        raw[role] = [(log, data) for log, _, _, data in messages]
        numbers[role] = np.array([(number, sent) for _, number, sent, _ in messages],
                                 dtype=np.int64).reshape(-1, 2)
    return raw, numbers


def _topic_list(raw: _Raw) -> str:
    return ', '.join(topic.decode() for _, topic in raw.get('', [])) or 'none'


def _joint_states(messages: list[tuple[int, bytes]], name: str, topic: str
                  ) -> tuple[NDArray[np.int64], FloatArray | None, FloatArray | None,
                             FloatArray | None]:
    datas = [data for _, data in messages]
    parsed = _uniform_joint_states(datas) or _each_joint_state(datas, f'{name}: {topic}')
    stamps, names, arrays = parsed
    if sorted(names) != sorted(JOINT_NAMES):
        raise IdentifyError(f'{name}: {topic} names joints {", ".join(names) or "none"}, not '
                            f'this robot\'s ({", ".join(JOINT_NAMES)}): a bag from another '
                            'robot?')
    order = [names.index(j) for j in JOINT_NAMES]
    columns = [None if values is None else values[:, order] for values in arrays]
    return stamps, columns[0], columns[1], columns[2]


#: Decoded joint states: stamps (N,) ns, the joint names, and position, velocity, effort
#: (N, joints) each, ``None`` where a message lacks it.
_States = tuple[NDArray[np.int64], list[str], list[FloatArray | None]]


def _each_joint_state(datas: list[bytes], where: str) -> _States:
    """Decode message by message (any layout, any encoding).

    :raises IdentifyError: if the joint names change between messages (``where`` first).
    """
    parsed = [joint_state_from_cdr(data) for data in datas]
    names = parsed[0][1]
    if any(p[1] != names for p in parsed):
        raise IdentifyError(f'{where} changes its joint names between messages')
    stamps = np.array([p[0] for p in parsed], dtype=np.int64)
    arrays: list[FloatArray | None] = []
    for column in ([p[2] for p in parsed], [p[3] for p in parsed], [p[4] for p in parsed]):
        full = all(len(values) == len(names) for values in column)
        arrays.append(np.array(column) if full else None)
    return stamps, names, arrays


def _uniform_joint_states(datas: list[bytes]) -> _States | None:
    """Decode all at once when every message is laid out as the first; else ``None``.

    A driver sends the same names and array lengths in every message, so the messages
    differ only in the stamp, the array values and the padding: one (N, size) byte table,
    read by column (a hundred times faster than message by message).
    """
    first = datas[0]
    size = len(first)
    if not is_little_endian(first) or any(len(data) != size for data in datas):
        return None
    layout = joint_state_layout(first)
    table = np.frombuffer(b''.join(datas), np.uint8).reshape(len(datas), size)
    for begin, stop in layout.fixed:  # names, lengths: as in the first message
        if not np.array_equal(table[:, begin:stop],
                              np.broadcast_to(table[0, begin:stop], (len(datas), stop - begin))):
            return None
    sec, nanosec = (np.ascontiguousarray(table[:, at:at + 4]).view(kind)[:, 0].astype(np.int64)
                    for at, kind in ((STAMP_OFFSET, '<i4'), (STAMP_OFFSET + 4, '<u4')))
    arrays: list[FloatArray | None] = [
        np.ascontiguousarray(table[:, offset:offset + 8 * count]).view('<f8').astype(np.float64)
        if count == len(layout.names) else None for offset, count in layout.arrays]
    return sec * 10**9 + nanosec, list(layout.names), arrays


def joint_state_from_cdr(data: bytes) -> tuple[int, list[str], FloatArray, FloatArray,
                                                 FloatArray]:
    """Decode a ``sensor_msgs/JointState``: stamp ns, names, position, velocity, effort.

    The recorder stores the bytes the middleware delivered; little-endian CDR is decoded
    here with numpy, about 50 times faster than ``rclpy.serialization.deserialize_message``
    (and a whole bag of one layout at once, :func:`_uniform_joint_states`, faster still),
    which matters for an hour of 1 kHz samples. Other encodings go through rclpy.
    """
    if not is_little_endian(data):
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import JointState  # type: ignore[import-untyped]

        msg = deserialize_message(data, JointState)
        return (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, list(msg.name),
                np.array(msg.position), np.array(msg.velocity), np.array(msg.effort))
    layout = joint_state_layout(data)
    sec, nanosec = STAMP.unpack_from(data, STAMP_OFFSET)
    arrays = [np.frombuffer(data, '<f8', count, offset).copy()
              for offset, count in layout.arrays]
    return sec * 10**9 + nanosec, list(layout.names), arrays[0], arrays[1], arrays[2]


def _float64_from_cdr(data: bytes) -> float:
    if not is_little_endian(data):
        from rclpy.serialization import deserialize_message
        from std_msgs.msg import Float64  # type: ignore[import-untyped]

        return float(deserialize_message(data, Float64).data)
    return float(np.frombuffer(data, '<f8', 1, ENCAPSULATION)[0])


def _float64s_from_cdr(data: bytes) -> FloatArray:
    """Decode the ``data`` of a ``std_msgs/Float64MultiArray`` (numpy when it has no layout)."""
    if is_little_endian(data) and int.from_bytes(data[ENCAPSULATION:ENCAPSULATION + 4],
                                                 'little') == 0:
        count_at = ENCAPSULATION + 8  # after the empty dim sequence and data_offset
        count = int.from_bytes(data[count_at:count_at + 4], 'little')
        return np.frombuffer(data, '<f8', count, align(count_at + 4, 8)).copy()
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    return np.array(deserialize_message(data, Float64MultiArray).data, dtype=np.float64)


def _voltages(raw: _Raw, state_log: NDArray[np.int64], name: str) -> FloatArray:
    """Per sample, the commanded voltage held until the next sample.

    The twin alignment rule (:mod:`llrr_sim.analysis.twin`): a command applies from the
    joint state received just before it (0 V before a joint's first command); a
    ``voltages`` message is the three joints' commands (:func:`command_events`).
    """
    per_joint = [(np.array([t for t, _ in messages], dtype=np.int64),
                  np.array([_float64_from_cdr(data) for _, data in messages]))
                 if (messages := raw.get(voltage_topic(joint))) else None
                 for joint in JOINT_NAMES]
    combined = raw.get(VOLTAGES)
    log_time, joints, volts = command_events(
        per_joint, (np.array([t for t, _ in combined], dtype=np.int64),
                    [_float64s_from_cdr(d) for _, d in combined])
        if combined else None)
    if not len(log_time):
        raise IdentifyError(f'{name}: no <joint>/voltage or {VOLTAGES} commands (topics '
                            f'found: {_topic_list(raw)})')
    indices = np.maximum(np.searchsorted(state_log, log_time, side='right') - 1, 0)
    held = np.zeros((len(state_log), len(JOINT_NAMES)))
    current = np.zeros(len(JOINT_NAMES))
    last = 0
    for index, joint_index, value in zip(indices.tolist(), joints.tolist(), volts.tolist(),
                                         strict=True):
        held[last:index] = current
        current = current.copy()
        current[joint_index] = value
        last = index
    held[last:] = current
    return held


def _applied(telemetry: list[tuple[int, bytes]], telemetry_numbers: NDArray[np.int64] | None,
             state_log: NDArray[np.int64], state_numbers: NDArray[np.int64]
             ) -> FloatArray | None:
    """Return the voltage held after each sample, from telemetry (NaN where none was kept).

    Telemetry has no stamp: the driver publishes one right after each joint state. The
    publishers' sequence numbers (``*_numbers[:, 0]``) find the messages the recorder lost
    (a busy machine: its queue overflowed) and pair the two topics at one offset: the most
    common one between a telemetry message and the last joint state published before it
    (``*_numbers[:, 1]``; one message alone may be a sample off either way on a busy
    machine, and so may the log times). Without sequence numbers, by index at the offset
    the log times give. The ``voltage`` row at sample ``k + 1`` was applied over
    ``(t_k, t_k+1]``: the voltage held after sample ``k``.
    """
    if len(telemetry) < 10 or telemetry_numbers is None:
        return None
    table = _telemetry_table([data for _, data in telemetry], 'telemetry')
    voltage = table[:, TELEMETRY_FIELDS.index('voltage')]
    tele_index, state_index = telemetry_numbers[:, 0], state_numbers[:, 0]
    if np.all(np.diff(tele_index) > 0) and np.all(np.diff(state_index) > 0):
        owner = np.searchsorted(state_numbers[:, 1], telemetry_numbers[:, 1], side='right') - 1
        known = owner >= 0
        gaps = state_index[owner[known]] - tele_index[known]
        values, counts = np.unique(gaps, return_counts=True)
        offset = int(values[np.argmax(counts)]) if len(values) else 0
    else:
        tele_index = np.arange(len(voltage))
        state_index = np.arange(len(state_log))
        offset = index_offset(np.array([t for t, _ in telemetry], dtype=np.int64), state_log)
    applied = np.full((len(state_log), len(JOINT_NAMES)), np.nan)
    at = np.searchsorted(state_index, tele_index + offset)
    found = at < len(state_index)
    found[found] = state_index[at[found]] == tele_index[found] + offset
    applied[at[found]] = voltage[found]
    held: FloatArray = np.vstack((applied[1:], np.full((1, len(JOINT_NAMES)), np.nan)))
    return held if np.isfinite(held).all(axis=1).sum() >= 10 else None


def _telemetry_table(datas: list[bytes], where: str) -> FloatArray:
    """Decode ``telemetry`` messages: (N, fields, joints).

    The first goes through rclpy (the layout checked by the contract's ``telemetry_rows``);
    when every message has its size, the values are the last ``8 * fields * joints`` bytes
    of each (``data`` ends a ``Float64MultiArray``): one byte table, read at once.

    :raises IdentifyError: for a layout that is not ``TELEMETRY_FIELDS`` x joints.
    """
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    from llrr_msgs_py.conversions import MessageError, telemetry_rows

    shape = (len(TELEMETRY_FIELDS), len(JOINT_NAMES))
    count = shape[0] * shape[1]
    try:
        telemetry_rows(deserialize_message(datas[0], Float64MultiArray))
    except MessageError as error:
        raise IdentifyError(f'{where}: {error}') from None
    size = len(datas[0])
    if is_little_endian(datas[0]) and all(len(data) == size for data in datas):
        table = np.frombuffer(b''.join(datas), np.uint8).reshape(len(datas), size)
        values = np.ascontiguousarray(table[:, size - 8 * count:]).view('<f8')
        return values.astype(np.float64).reshape(len(datas), *shape)
    return np.array([np.asarray(deserialize_message(d, Float64MultiArray).data,
                                dtype=np.float64).reshape(shape) for d in datas])


def _matched(motor_stamps: NDArray[np.int64], effort: FloatArray | None,
             stamps: NDArray[np.int64]) -> tuple[FloatArray | None, NDArray[np.bool_]]:
    """Motor currents at the joint states' stamps, if both are sampled together.

    Second, per joint state, whether its motor state was recorded (a lost one is filled
    with its neighbour's current). Sampled together: at least 99 % of the joint states
    while motor states were recorded have one of their stamp. The recorder may begin them
    later (on a loaded machine one live bag had its first 0.55 s of joint states without
    motor states, 2.2 % of it): those samples are lost, not the currents of the bag.
    """
    index = np.clip(np.searchsorted(motor_stamps, stamps), 0, len(motor_stamps) - 1)
    matched: NDArray[np.bool_] = motor_stamps[index] == stamps
    recorded = (stamps >= motor_stamps[0]) & (stamps <= motor_stamps[-1])
    if effort is None or not recorded.any() or np.mean(matched[recorded]) < 0.99:
        return None, np.ones(len(stamps), dtype=np.bool_)  # not sampled with the states
    current: FloatArray = effort[index]
    return current, matched


def _filled(held: FloatArray) -> FloatArray:
    """Return ``held`` with each NaN row replaced by the last finite one (the first: next)."""
    rows = np.isfinite(held).all(axis=1)
    last = np.maximum.accumulate(np.where(rows, np.arange(len(held)), -1))
    first = int(np.argmax(rows))
    filled: FloatArray = held[np.where(last < 0, first, last)]
    return filled


def _with_losses(recording: Recording, matched: NDArray[np.bool_]) -> Recording:
    """Mark the intervals the recorder lost messages in (:attr:`Recording.intact`)."""
    intact = np.ones(len(recording.time), dtype=np.bool_) if recording.intact is None \
        else recording.intact.copy()
    intact[:-1] &= np.diff(recording.time) < 1.5 * recording.period  # a lost joint state
    intact &= matched
    intact[:-1] &= matched[1:]  # a lost motor state: its sample ends no interval either
    intact[-1] = True  # the last sample starts no interval
    if intact.all():
        return dataclasses.replace(recording, intact=None)
    return dataclasses.replace(recording, intact=intact)
