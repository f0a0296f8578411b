"""The parameters of ``llrr-recorder`` and ``llrr-replay``: specs and typed configs (no ROS).

Each setting is a declared field of the node's config (:mod:`llrr_sim.schema`); its specs
declare the ROS parameters (:class:`~llrr_sim.nodes.declare.DeclaredParameters`) and write
each script's ``--help``; the builders turn typed values into a config or raise
:class:`~llrr_sim.schema.ParameterError` naming the rule. A parameter that can change
at run time is applied by its node; every other one is read-only (rclpy refuses a change).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, Final

from llrr_sim import schema
from llrr_sim.bag.writer import COMPRESSIONS, DEFAULT_CHUNK_SIZE
from llrr_sim.schema import NONNEGATIVE, POSITIVE, Kind, ParameterError, declare


def _topics(description: str, *, read_only: bool = False) -> Any:
    return declare((), '', schema.ANY, description, kind=Kind.STRING_ARRAY,
                   read_only=read_only)


def _without_empty_topics(config: Any) -> None:
    object.__setattr__(config, 'topics', tuple(t for t in config.topics if t))


@dataclass(frozen=True)
class RecorderConfig:
    """The recorder's parameters, validated."""

    bag_path: str = declare(
        '', '', schema.described('must not exist'),
        'bag directory to create; empty: bags/rosbag2_<date>-<time>', read_only=True)
    topics: tuple[str, ...] = _topics(
        "topics to record (\"['joint_states', 'hip/voltage']\"), subscribed as soon as the "
        'graph shows their type; empty: every topic, also ones appearing later, except '
        '/rosout and /parameter_events. Applied at run time')
    compression: str = declare('none', '', schema.one_of(COMPRESSIONS),
                               'MCAP chunk compression', read_only=True)
    chunk_size: int = declare(DEFAULT_CHUNK_SIZE, 'B', POSITIVE,
                              'bytes of messages per MCAP chunk (uncompressed)', read_only=True)
    flush_interval: float = declare(
        1.0, 's', POSITIVE, 'seconds between flushes to disk; bounds the loss on SIGKILL. '
        'Applied at run time')
    max_bag_size: int = declare(0, 'B', NONNEGATIVE, 'split into a new file at this many '
                                'bytes; 0: never', read_only=True)
    max_bag_duration: float = declare(
        0.0, 's', NONNEGATIVE, 'split into a new file when a message is this long after the '
        'file\'s first; 0: never', read_only=True)
    max_duration: float = declare(
        0.0, 's', NONNEGATIVE, 'stop once a message is this long after the first recorded one '
        '(the bag then spans this long); 0: never. Applied at run time')

    def __post_init__(self) -> None:
        schema.validate(self)
        _without_empty_topics(self)


RECORDER_SPECS: Final = schema.specs(RecorderConfig())


def recorder_config(values: Mapping[str, Any]) -> RecorderConfig:
    """Return the recorder's config from typed ``values``.

    :raises ParameterError: for a value breaking its rule.
    """
    return schema.from_flat(values, RecorderConfig())


def default_bag_path(now: datetime | None = None) -> Path:
    """Return ``bags/rosbag2_YYYY_MM_DD-HH_MM_SS`` (rosbag2's naming) for ``now``."""
    return Path('bags') / (now or datetime.now()).strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


@dataclass(frozen=True)
class ReplayConfig:
    """The replayer's parameters, validated (an empty ``bag_path``: :func:`replay_config`)."""

    bag_path: str = declare(
        '', '', schema.described('required'),
        'bag directory (any rosbag2 MCAP bag) or one of its .mcap files', read_only=True)
    rate: float = declare(
        1.0, '1', POSITIVE, 'playback speed factor (2.0: twice as fast). Applied at run time: '
        'the bag time playing now stays, the rest plays at the new rate')
    loop: bool = declare(False, '', schema.ANY,
                         'start again from start_offset at the end. Applied at run time')
    start_offset: float = declare(0.0, 's', NONNEGATIVE, 'seconds into the bag to start from',
                                  read_only=True)
    topics: tuple[str, ...] = _topics('topics to play; empty: all', read_only=True)
    clock_rate: float = declare(0.0, 'Hz', NONNEGATIVE, 'publish /clock in bag time at this '
                                'rate; 0: no /clock', read_only=True)
    wait_for_subscribers: int = declare(
        0, '1', NONNEGATIVE, 'before playing, wait (without a timeout) until every played '
        'topic has at least this many subscriptions matched (then discovery need not run its '
        'full window)', read_only=True)
    match_timeout: float = declare(
        5.0, 's', POSITIVE, 'before playing, wait up to this long for discovery to settle and '
        'every subscription then known on the played topics to match (docs/bags.md), then '
        'play anyway with a warning', read_only=True)
    start_delay: float = declare(0.0, 's', NONNEGATIVE,
                                 'seconds more between matching and the first message',
                                 read_only=True)

    def __post_init__(self) -> None:
        schema.validate(self)
        _without_empty_topics(self)


REPLAY_SPECS: Final = schema.specs(ReplayConfig())


def replay_config(values: Mapping[str, Any]) -> ReplayConfig:
    """Return the replayer's config from typed ``values``.

    :raises ParameterError: for a value breaking its rule (``bag_path`` is required).
    """
    if not values['bag_path']:
        raise ParameterError('bag_path', '', 'is required (-p bag_path:=<bag directory>)')
    return schema.from_flat(values, ReplayConfig())
