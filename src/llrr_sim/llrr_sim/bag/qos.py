"""QoS profiles as rosbag2 stores them, and the profiles the recorder and replayer choose.

A profile is kept as the plain dict of rosbag2 metadata version 9 (policy names as strings,
durations as ``{sec, nsec}``). ``metadata.yaml`` holds the list of dicts; the MCAP channel
metadata ``offered_qos_profiles`` holds the same list dumped to a YAML string. Version 8 bags
store integer policies; :func:`normalize_profiles` reads both.
"""

from __future__ import annotations

import json
from typing import Any

import yaml

from llrr_sim.bag.errors import BagFormatError

QosDict = dict[str, Any]

INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE
_POLICIES = {
    'history': ('system_default', 'keep_last', 'keep_all', 'unknown'),
    'reliability': ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available'),
    'durability': ('system_default', 'transient_local', 'volatile', 'unknown',
                   'best_available'),
    'liveliness': ('system_default', 'automatic', 'manual_by_node', 'manual_by_topic',
                   'unknown', 'best_available'),
}
_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')
# Endpoint depth is not discoverable; replay publishers keep this many messages for slow peers.
REPLAY_DEPTH = 1000
RECORD_DEPTH = 10000


def _duration(nanoseconds: int) -> dict[str, int]:
    return {'sec': nanoseconds // 10**9, 'nsec': nanoseconds % 10**9}


def _nanoseconds(value: Any) -> int:
    nanoseconds = int(value['sec']) * 10**9 + int(value['nsec'])
    # Foxy-era "infinite" values of the DDS vendors all mean RMW_DURATION_INFINITE.
    foxy_infinite = {(0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF)}
    if nanoseconds >= INFINITE_NS or (int(value['sec']), int(value['nsec'])) in foxy_infinite:
        return INFINITE_NS
    return nanoseconds


def normalize_profiles(value: str | list[Any] | None) -> list[QosDict]:
    """Return the version-9 dicts of stored profiles (a YAML string or a list, v8 or v9).

    :raises BagFormatError: if a profile lacks a key or holds an unknown policy.
    """
    if not value:
        return []
    try:
        items = yaml.safe_load(value) if isinstance(value, str) else value
        profiles = []
        for item in items or []:
            profile: QosDict = {}
            for key in ('history', 'depth', 'reliability', 'durability', 'deadline',
                        'lifespan', 'liveliness', 'liveliness_lease_duration',
                        'avoid_ros_namespace_conventions'):
                raw = item[key]
                if key in _POLICIES:
                    names = _POLICIES[key]
                    # v8 integers follow the rmw enum order; liveliness 2 is manual_by_node.
                    profile[key] = names[raw] if isinstance(raw, int) else str(raw).lower()
                    if profile[key] not in names:
                        raise ValueError(f'{key} {raw!r}')
                elif key in _DURATIONS:
                    profile[key] = _duration(_nanoseconds(raw))
                elif key == 'depth':
                    profile[key] = int(raw)
                else:
                    profile[key] = bool(raw)
            profiles.append(profile)
        return profiles
    except (yaml.YAMLError, TypeError, KeyError, IndexError, ValueError) as exc:
        raise BagFormatError(f'invalid offered_qos_profiles: {exc}') from None


def dump_profiles(profiles: list[QosDict]) -> str:
    """Return the YAML string of ``profiles`` stored in the MCAP channel metadata."""
    text: str = yaml.safe_dump(profiles, sort_keys=False, default_flow_style=False)
    return text.rstrip('\n')


def profile_to_dict(qos: Any) -> QosDict:
    """Return the dict of an rclpy ``QoSProfile`` (as a publisher's endpoint info offers it)."""
    return {
        'history': qos.history.name.lower(),
        'depth': int(qos.depth),
        'reliability': qos.reliability.name.lower(),
        'durability': qos.durability.name.lower(),
        'deadline': _duration(min(qos.deadline.nanoseconds, INFINITE_NS)),
        'lifespan': _duration(min(qos.lifespan.nanoseconds, INFINITE_NS)),
        'liveliness': qos.liveliness.name.lower(),
        'liveliness_lease_duration': _duration(
            min(qos.liveliness_lease_duration.nanoseconds, INFINITE_NS)),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }


def subscription_qos(offered: list[QosDict]) -> Any:
    """Return the rclpy profile a recorder subscribes with to receive from all ``offered``.

    Reliable only if every publisher is reliable, transient local only if every publisher is
    (so latched messages are received); deadline and liveliness stay unspecified, which matches
    any offer. The deep queue absorbs bursts while the recorder writes a chunk.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    all_reliable = bool(offered) and all(p['reliability'] == 'reliable' for p in offered)
    all_latched = bool(offered) and all(p['durability'] == 'transient_local' for p in offered)
    return QoSProfile(  # type: ignore[no-untyped-call]
        history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if all_reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if all_latched
                    else DurabilityPolicy.VOLATILE))


def _compatibility_key(profile: QosDict) -> str:
    keys = ('reliability', 'durability', 'deadline', 'liveliness', 'liveliness_lease_duration')
    return json.dumps([profile[k] for k in keys], sort_keys=True)


def publisher_qos(recorded: list[QosDict]) -> Any:
    """Return the rclpy profile a replayer offers for a topic recorded with ``recorded``.

    The recorded offer when all recorded publishers agree on the policies that matter for
    compatibility, else the ROS default (reliable, volatile); history is always keep-last.
    """
    from rclpy.duration import Duration
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        LivelinessPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )

    usable = [p for p in recorded if 'unknown' not in (p['reliability'], p['durability'])]
    if not usable or len({_compatibility_key(p) for p in usable}) != 1:
        return QoSProfile(depth=REPLAY_DEPTH)  # type: ignore[no-untyped-call]
    first = usable[0]

    def duration(key: str) -> Duration:
        return Duration(nanoseconds=_nanoseconds(first[key]))

    liveliness = first['liveliness']
    return QoSProfile(  # type: ignore[no-untyped-call]
        history=HistoryPolicy.KEEP_LAST, depth=REPLAY_DEPTH,
        reliability=ReliabilityPolicy[first['reliability'].upper()],
        durability=DurabilityPolicy[first['durability'].upper()],
        deadline=duration('deadline'), lifespan=duration('lifespan'),
        liveliness=(LivelinessPolicy.SYSTEM_DEFAULT if liveliness in ('unknown', 'manual_by_node')
                    else LivelinessPolicy[liveliness.upper()]),
        liveliness_lease_duration=duration('liveliness_lease_duration'),
        avoid_ros_namespace_conventions=first['avoid_ros_namespace_conventions'])
