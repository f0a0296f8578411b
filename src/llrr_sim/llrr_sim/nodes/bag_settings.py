"""The parameters of ``llrr-recorder`` and ``llrr-replay``: specs and typed configs (no ROS).

The specs declare the ROS parameters (:class:`~llrr_sim.nodes.declare.DeclaredParameters`)
and write each script's ``--help``; the builders turn typed values into a config or raise
:class:`~llrr_sim.model.errors.ParameterError` naming the rule. A parameter that can change
at run time is applied by its node; every other one is read-only (rclpy refuses a change).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, Final

from llrr_sim.bag.writer import COMPRESSIONS, DEFAULT_CHUNK_SIZE
from llrr_sim.model.errors import ParameterError
from llrr_sim.parameters import Kind, ParameterSpec

_POSITIVE: Final = '> 0'
_NONNEGATIVE: Final = '>= 0'
_RULES: Final[dict[str, Callable[[float], bool]]] = {
    _POSITIVE: lambda v: v > 0, _NONNEGATIVE: lambda v: v >= 0}


def _checked(values: Mapping[str, Any], specs: tuple[ParameterSpec, ...]) -> None:
    """Raise ``ParameterError`` for the first value breaking its spec's numeric rule."""
    for spec in specs:
        test = _RULES.get(spec.rule.split(';')[0])
        if test is not None and not test(values[spec.name]):
            raise ParameterError(spec.name, values[spec.name], f'must be {spec.rule}')


def _topics(values: Mapping[str, Any]) -> tuple[str, ...]:
    return tuple(t for t in values['topics'] if t)


RECORDER_SPECS: Final = (
    ParameterSpec('bag_path', '', Kind.STRING, rule='must not exist',
                  description='bag directory to create; empty: bags/rosbag2_<date>-<time>',
                  read_only=True),
    ParameterSpec('topics', [], Kind.STRING_ARRAY,
                  description="topics to record (\"['joint_states', 'hip/voltage']\"), "
                  'subscribed as soon as the graph shows their type; empty: every topic, also '
                  'ones appearing later, except /rosout and /parameter_events. Applied at run '
                  'time'),
    ParameterSpec('compression', 'none', Kind.STRING, rule=f'one of {", ".join(COMPRESSIONS)}',
                  description='MCAP chunk compression', read_only=True),
    ParameterSpec('chunk_size', DEFAULT_CHUNK_SIZE, Kind.INTEGER, 'B', _POSITIVE,
                  'bytes of messages per MCAP chunk (uncompressed)', read_only=True),
    ParameterSpec('flush_interval', 1.0, Kind.DOUBLE, 's', _POSITIVE,
                  'seconds between flushes to disk; bounds the loss on SIGKILL. Applied at '
                  'run time'),
    ParameterSpec('max_bag_size', 0, Kind.INTEGER, 'B', f'{_NONNEGATIVE}; 0: never',
                  'split into a new file at this many bytes', read_only=True, minimum=0),
    ParameterSpec('max_bag_duration', 0.0, Kind.DOUBLE, 's', f'{_NONNEGATIVE}; 0: never',
                  'split into a new file when a message is this long after the file\'s first',
                  read_only=True, minimum=0.0),
    ParameterSpec('max_duration', 0.0, Kind.DOUBLE, 's', f'{_NONNEGATIVE}; 0: never',
                  'stop once a message is this long after the first recorded one (the bag '
                  'then spans this long). Applied at run time', minimum=0.0),
)


@dataclass(frozen=True)
class RecorderConfig:
    """The recorder's parameters, validated."""

    bag_path: str
    topics: tuple[str, ...]
    compression: str
    chunk_size: int
    flush_interval: float
    max_bag_size: int
    max_bag_duration: float
    max_duration: float


def recorder_config(values: Mapping[str, Any]) -> RecorderConfig:
    """Return the recorder's config from typed ``values``.

    :raises ParameterError: for a value breaking its rule.
    """
    _checked(values, RECORDER_SPECS)
    if values['compression'] not in COMPRESSIONS:
        raise ParameterError('compression', values['compression'],
                             f'must be one of {", ".join(COMPRESSIONS)}')
    return RecorderConfig(
        bag_path=values['bag_path'], topics=_topics(values), compression=values['compression'],
        chunk_size=values['chunk_size'], flush_interval=values['flush_interval'],
        max_bag_size=values['max_bag_size'], max_bag_duration=values['max_bag_duration'],
        max_duration=values['max_duration'])


def default_bag_path(now: datetime | None = None) -> Path:
    """Return ``bags/rosbag2_YYYY_MM_DD-HH_MM_SS`` (rosbag2's naming) for ``now``."""
    return Path('bags') / (now or datetime.now()).strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


REPLAY_SPECS: Final = (
    ParameterSpec('bag_path', '', Kind.STRING, rule='required',
                  description='bag directory (any rosbag2 MCAP bag) or one of its .mcap files',
                  read_only=True),
    ParameterSpec('rate', 1.0, Kind.DOUBLE, '1', _POSITIVE,
                  'playback speed factor (2.0: twice as fast). Applied at run time: the bag '
                  'time playing now stays, the rest plays at the new rate'),
    ParameterSpec('loop', False, Kind.BOOL,
                  description='start again from start_offset at the end. Applied at run time'),
    ParameterSpec('start_offset', 0.0, Kind.DOUBLE, 's', _NONNEGATIVE,
                  'seconds into the bag to start from', read_only=True, minimum=0.0),
    ParameterSpec('topics', [], Kind.STRING_ARRAY, description='topics to play; empty: all',
                  read_only=True),
    ParameterSpec('clock_rate', 0.0, Kind.DOUBLE, 'Hz', f'{_NONNEGATIVE}; 0: no /clock',
                  'publish /clock in bag time at this rate', read_only=True, minimum=0.0),
    ParameterSpec('wait_for_subscribers', 0, Kind.INTEGER, '1', _NONNEGATIVE,
                  'before playing, wait (without a timeout) until every played topic has at '
                  'least this many subscriptions matched (then discovery need not run its '
                  'full window)', read_only=True, minimum=0),
    ParameterSpec('match_timeout', 5.0, Kind.DOUBLE, 's', _POSITIVE,
                  'before playing, wait up to this long for discovery to settle and every '
                  'subscription then known on the played topics to match (docs/bags.md), '
                  'then play anyway with a warning',
                  read_only=True),
    ParameterSpec('start_delay', 0.0, Kind.DOUBLE, 's', _NONNEGATIVE,
                  'seconds more between matching and the first message', read_only=True,
                  minimum=0.0),
)


@dataclass(frozen=True)
class ReplayConfig:
    """The replayer's parameters, validated."""

    bag_path: Path
    rate: float
    loop: bool
    start_offset: float
    topics: tuple[str, ...]
    clock_rate: float
    wait_for_subscribers: int
    match_timeout: float
    start_delay: float


def replay_config(values: Mapping[str, Any]) -> ReplayConfig:
    """Return the replayer's config from typed ``values``.

    :raises ParameterError: for a value breaking its rule (``bag_path`` is required).
    """
    _checked(values, REPLAY_SPECS)
    if not values['bag_path']:
        raise ParameterError('bag_path', '', 'is required (-p bag_path:=<bag directory>)')
    return ReplayConfig(
        bag_path=Path(values['bag_path']), rate=values['rate'], loop=values['loop'],
        start_offset=values['start_offset'], topics=_topics(values),
        clock_rate=values['clock_rate'], wait_for_subscribers=values['wait_for_subscribers'],
        match_timeout=values['match_timeout'], start_delay=values['start_delay'])
