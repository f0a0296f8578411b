"""A twin bag as aligned per-joint arrays: joint and motor states, telemetry, commands.

:func:`twin_series` reads a bag (directory or ``.mcap`` file) of the twin's topics, found by
their contract names in one namespace (the first one, in sorted order, with joint states),
and puts every quantity on one time axis, in contract joint order (hip, knee, ankle).

**Alignment rule** (how each topic gets its time):

* The axis is the plant's **simulated time** when the bag has joint states: a paused or
  stepped plant is shown as it evolved. Without joint states it is the **log time**
  (reception) since the start of the bag, for every topic.
* ``joint_states`` and ``motor_states``: their header stamps.
* ``telemetry`` has no stamp. The plant publishes one per joint state, so the two recorded
  sequences are matched by index, shifted by the offset that best agrees with their log
  times (:func:`index_offset`; reception order across topics is not reliable while a stepped
  plant publishes in bursts). Telemetry rows with no joint state to match are dropped.
  Row ``voltage`` at time ``t_k`` is the voltage *applied during the integration steps
  ending at* ``t_k`` (since the previous sample ``t_{k-1}``), so it belongs to the interval
  ``(t_{k-1}, t_k]``; ``command`` is the one held for the next step.
* Commands ``<joint>/voltage`` (``std_msgs/Float64``, no stamp) are placed at the stamp of
  the last joint state received before them (by log time): the plant applies a command from
  its next tick, that is from that sample on. A command received before the first joint state
  is placed at the first one. :attr:`TwinSeries.commands` holds them as held voltages: one row
  per command, each row the latest command of every joint (0 V before a joint's first), valid
  from its time to the next row's. The plant's watchdog (zero after ``command_timeout``) is
  not modelled here; telemetry ``command`` shows what the plant held.
* A ``voltages`` message (``std_msgs/Float64MultiArray``, one value per joint in contract
  order) is the three per-joint commands at its log time (:func:`command_events`); one that
  does not hold three finite values is dropped, as the plant rejects it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from llrr_sim.bag.errors import BagError, BagFormatError
from llrr_sim.bag.reader import BagReader
from llrr_sim.bag.series import BagSeries, TopicSeries, read_series

_NS_PER_S = 1e9
_COMMAND_TYPE = 'std_msgs/msg/Float64'
_VOLTAGES_TYPE = 'std_msgs/msg/Float64MultiArray'
Array = NDArray[np.float64]


@dataclass(frozen=True)
class StateSeries:
    """``JointState`` samples: ``time`` (N,) s and (N, 3) arrays, ``None`` for an empty field."""

    time: Array
    position: Array | None
    velocity: Array | None
    effort: Array | None


@dataclass(frozen=True)
class TelemetrySeries:
    """Telemetry samples: ``time`` (N,) s and, per telemetry field, an (N, 3) array."""

    time: Array
    fields: dict[str, Array]


@dataclass(frozen=True)
class CommandSeries:
    """Held voltage commands: from ``time[i]`` on, joint ``j`` is commanded ``voltage[i, j]``."""

    time: Array
    voltage: Array


@dataclass(frozen=True)
class TwinSeries:
    """A twin bag on one time axis (see the module's alignment rule).

    ``start`` is the axis origin of the bag: the first joint-state stamp (simulated time) or
    the bag's first log time, in the axis' seconds; plots start their x axis there.
    ``log_start`` is the bag's first log time, ns since the epoch (when it was recorded).
    """

    path: Path
    sim_time: bool
    start: float
    log_start: int
    joint_states: StateSeries | None = None
    motor_states: StateSeries | None = None
    telemetry: TelemetrySeries | None = None
    commands: CommandSeries | None = None
    topics: dict[str, str] = field(default_factory=dict)


def index_offset(log_a: NDArray[np.int64], log_b: NDArray[np.int64], search: int = 500) -> int:
    """Return ``k`` for which ``log_a[i]`` and ``log_b[i + k]`` agree best (median gap).

    Only shifts that pair at least half of the shorter sequence are considered, and only the
    first ``10 * search`` entries of each are compared: they fix the offset, and the cost
    stays small on long bags.
    """
    a = np.asarray(log_a, dtype=np.int64)[:10 * search]
    b = np.asarray(log_b, dtype=np.int64)[:10 * search]
    best, best_gap = 0, np.inf
    for k in range(-min(search, len(a) - 1), min(search, len(b) - 1) + 1):
        lo, hi = max(0, -k), min(len(a), len(b) - k)
        if hi - lo < min(len(a), len(b)) // 2:
            continue
        gap = float(np.median(np.abs(a[lo:hi] - b[lo + k:hi + k])))
        if gap < best_gap:
            best, best_gap = k, gap
    return best


def _leaf(topic: str) -> str:
    return topic.rstrip('/').rsplit('/', 1)[-1]


def _namespace(topic: str) -> str:
    return topic.rstrip('/').rsplit('/', 1)[0]


def twin_topics(topics: list[str]) -> dict[str, str]:
    """Pick the twin's topics from a bag's ``topics``: role -> topic name.

    Roles: ``joint_states``, ``motor_states``, ``telemetry``, ``voltages`` and
    ``<joint>/voltage``, all in
    one plant's namespace: that of the first joint-state topic (in sorted order), else that of
    the first twin topic.
    """
    from llrr_msgs_py import names

    roles: dict[str, tuple[str, str]] = {}  # topic -> (role, plant namespace)
    for topic in sorted(topics):
        leaf, parent = _leaf(topic), _namespace(topic)
        if leaf in (names.JOINT_STATES, names.MOTOR_STATES, names.TELEMETRY, names.VOLTAGES):
            roles[topic] = (leaf, parent)
        elif leaf == 'voltage' and _leaf(parent) in names.JOINT_NAMES:
            roles[topic] = (names.voltage_topic(_leaf(parent)), _namespace(parent))
    if not roles:
        return {}
    homes = [home for role, home in roles.values() if role == names.JOINT_STATES]
    home = (homes or [home for _, home in roles.values()])[0]
    chosen: dict[str, str] = {}
    for topic, (role, namespace) in roles.items():
        if namespace == home:
            chosen.setdefault(role, topic)
    return chosen


def _states(series: TopicSeries, time: Array) -> StateSeries:
    from llrr_msgs_py.names import JOINT_NAMES

    names = series.fields.get('name')
    if names is None or names.dtype == object or names.shape[1:] != (len(JOINT_NAMES),):
        raise BagFormatError(f'{series.topic}: every message must name the three joints')
    order = np.array([[list(row).index(j) if j in row else -1 for j in JOINT_NAMES]
                      for row in names.tolist()])
    if (order < 0).any():
        raise BagFormatError(f'{series.topic}: a message lacks a joint of {JOINT_NAMES}')

    def pick(name: str) -> Array | None:
        values = series.fields.get(name)
        if values is None or values.dtype == object or values.shape[1:] != order.shape[1:]:
            return None  # empty (or not one value per joint) in some message
        return np.take_along_axis(values.astype(np.float64), order, axis=1)

    return StateSeries(time, pick('position'), pick('velocity'), pick('effort'))


def _telemetry(series: TopicSeries, time: Array) -> TelemetrySeries:
    from llrr_msgs_py.conversions import TELEMETRY_FIELDS
    from llrr_msgs_py.names import JOINT_NAMES

    data = series.fields.get('data')
    shape = (len(TELEMETRY_FIELDS), len(JOINT_NAMES))
    if data is None or data.dtype == object or data.shape[1:] != (shape[0] * shape[1],):
        raise BagFormatError(f'{series.topic}: telemetry must hold {shape[0]} x {shape[1]} '
                             'values per message')
    table = data.astype(np.float64).reshape(len(data), *shape)
    return TelemetrySeries(time, {f: table[:, i, :] for i, f in enumerate(TELEMETRY_FIELDS)})


def twin_columns(series: TopicSeries) -> TopicSeries:
    """Return the series with ``data`` of telemetry and ``voltages`` named by joint.

    Telemetry's ``data`` becomes ``<field>.<joint>`` fields; ``voltages``' (three values in
    every message) ``voltage.<joint>``, as telemetry names the voltage. Any other topic is
    returned as it is. Used by ``llrr bag export``.
    """
    from llrr_msgs_py.conversions import TELEMETRY_FIELDS
    from llrr_msgs_py.names import JOINT_NAMES, TELEMETRY, VOLTAGES

    data = series.fields.get('data')
    fields = {k: v for k, v in series.fields.items() if k != 'data'}
    if data is None:
        return series
    if _leaf(series.topic) == TELEMETRY:
        rows = _telemetry(series, np.zeros(len(series))).fields
        fields.update({f'{f}.{joint}': rows[f][:, j] for f in TELEMETRY_FIELDS
                       for j, joint in enumerate(JOINT_NAMES)})
    elif _leaf(series.topic) == VOLTAGES and data.shape[1:] == (len(JOINT_NAMES),):
        fields.update({f'voltage.{joint}': data[:, j] for j, joint in enumerate(JOINT_NAMES)})
    else:
        return series
    return series.with_fields(fields)


def joint_voltages(values: Sequence[float] | NDArray[Any]) -> Array | None:
    """Return the per-joint commands of one ``voltages`` message, or ``None`` if unusable.

    As the plant takes it: all or nothing, by the model's one voltage rule (one finite value
    per joint, contract order; the supply limit is the plant's, not the bag's).
    """
    from llrr_sim.model.simulator import clamp_to_supply

    try:
        row, _ = clamp_to_supply(values, math.inf)
    except (TypeError, ValueError):
        return None
    return row


#: One topic's commands: log times (N,) int64 ns and values (N,).
Commands = tuple[NDArray[np.int64], Array]


def command_events(per_joint: Sequence[Commands | None],
                   voltages: tuple[NDArray[np.int64], Sequence[Any]] | None
                   ) -> tuple[NDArray[np.int64], NDArray[np.int64], Array]:
    """Every voltage command of a bag: log times, joint indices and volts, in log-time order.

    :param per_joint: per joint (contract order) its ``<joint>/voltage`` commands, or ``None``.
    :param voltages: the ``voltages`` messages' log times and data, or ``None``; each is
        the three per-joint commands at its log time (:func:`joint_voltages`).
    Equal log times keep their order: per joint in joint order, then ``voltages``.
    """
    times: list[NDArray[np.int64]] = []
    joints: list[NDArray[np.int64]] = []
    volts: list[Array] = []
    for j, commands in enumerate(per_joint):
        if commands is not None:
            times.append(np.asarray(commands[0], dtype=np.int64))
            joints.append(np.full(len(commands[0]), j, dtype=np.int64))
            volts.append(np.asarray(commands[1], dtype=np.float64))
    if voltages is not None:
        rows = [(int(t), row) for t, data in zip(voltages[0], voltages[1], strict=True)
                if (row := joint_voltages(data)) is not None]
        width = len(per_joint)
        times.append(np.repeat(np.array([t for t, _ in rows], dtype=np.int64), width))
        joints.append(np.tile(np.arange(width, dtype=np.int64), len(rows)))
        volts.append(np.array([row for _, row in rows], dtype=np.float64).reshape(-1))
    if not times:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    log_time = np.concatenate(times)
    order = np.argsort(log_time, kind='stable')
    return log_time[order], np.concatenate(joints)[order], np.concatenate(volts)[order]


def _commands(bag: BagSeries, topics: dict[str, str], state_log: NDArray[np.int64] | None,
              state_time: Array | None) -> CommandSeries | None:
    from llrr_msgs_py.names import JOINT_NAMES, VOLTAGES, voltage_topic

    def recorded(role: str, type_name: str) -> TopicSeries | None:
        topic = topics.get(role)
        if topic is None or not len(bag[topic]) or bag[topic].type != type_name:
            return None
        return bag[topic]

    per_joint = [(s.log_time, s.fields['data']) if (s := recorded(voltage_topic(j),
                                                                  _COMMAND_TYPE)) else None
                 for j in JOINT_NAMES]
    combined = recorded(VOLTAGES, _VOLTAGES_TYPE)
    log_time, joints, volts = command_events(
        per_joint, (combined.log_time, list(combined.fields['data'])) if combined else None)
    if not len(log_time):
        return None
    if state_log is None or state_time is None:
        times = (log_time - bag.start) / _NS_PER_S
    else:
        index = np.searchsorted(state_log, log_time, side='right') - 1
        times = state_time[np.maximum(index, 0)]
    held = np.zeros(len(JOINT_NAMES))
    rows = []
    for joint_index, value in zip(joints.tolist(), volts.tolist(), strict=True):
        held[joint_index] = value
        rows.append(held.copy())
    return CommandSeries(np.asarray(times, dtype=np.float64), np.array(rows))


def twin_series(bag: Path | str) -> TwinSeries:
    """Read a twin bag into a :class:`TwinSeries` (alignment rule: module docstring).

    :param bag: the bag directory, or one ``.mcap`` file of it.
    :raises BagError: if the bag cannot be read or holds none of the twin's topics.
    """
    from llrr_msgs_py import names

    with BagReader(bag) as reader:
        topics = twin_topics(list(reader.topics))
    if not topics:
        raise BagError(f'{bag}: no joint_states, motor_states, telemetry or voltage topics')
    data = read_series(bag, list(topics.values()))

    def recorded(role: str) -> TopicSeries | None:
        series = data[topics[role]] if role in topics else None
        return series if series is not None and len(series) else None

    def log_seconds(series: TopicSeries) -> Array:
        return np.asarray((series.log_time - data.start) / _NS_PER_S, dtype=np.float64)

    joints, motors = recorded(names.JOINT_STATES), recorded(names.MOTOR_STATES)
    telemetry = recorded(names.TELEMETRY)
    joint_stamp = joints.stamp if joints is not None else None
    if joints is None or joint_stamp is None:
        return TwinSeries(
            path=data.path, sim_time=False, start=0.0, log_start=data.start, topics=topics,
            motor_states=_states(motors, log_seconds(motors)) if motors else None,
            telemetry=_telemetry(telemetry, log_seconds(telemetry)) if telemetry else None,
            commands=_commands(data, topics, None, None))
    state_time = joint_stamp / _NS_PER_S
    motor_stamp = motors.stamp if motors is not None else None
    return TwinSeries(
        path=data.path, sim_time=True, start=float(state_time[0]), log_start=data.start,
        topics=topics,
        joint_states=_states(joints, state_time),
        motor_states=(_states(motors, motor_stamp / _NS_PER_S)
                      if motors is not None and motor_stamp is not None else None),
        telemetry=_matched_telemetry(telemetry, joints, state_time) if telemetry else None,
        commands=_commands(data, topics, joints.log_time, state_time))


def _matched_telemetry(telemetry: TopicSeries, joints: TopicSeries,
                       state_time: Array) -> TelemetrySeries:
    """Telemetry on the joint states' stamps, matched by index (:func:`index_offset`)."""
    offset = index_offset(telemetry.log_time, joints.log_time)
    rows = np.arange(len(telemetry))
    rows = rows[(rows + offset >= 0) & (rows + offset < len(state_time))]
    kept = TopicSeries(telemetry.topic, telemetry.type, telemetry.log_time[rows],
                       telemetry.publish_time[rows],
                       {k: v[rows] for k, v in telemetry.fields.items()})
    return _telemetry(kept, state_time[rows + offset])
