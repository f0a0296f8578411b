"""QoS profiles of the LLRR topics.

Commands and states are reliable: reliable publishers (``ros2 topic pub`` by default) match
the command subscriptions, and best-effort as well as reliable subscribers match the state
publishers. States keep the last
100 samples, so a reader may fall that far behind a burst (``~/step``, ``real_time_factor``
0) before it loses the oldest; command readers keep 10 (only the newest one matters), command
writers 1000 (a recorder must get every one).
``robot_description`` is transient local so late subscribers (robot_state_publisher)
receive the URDF; ``/clock`` is best effort, depth 1, like rosbag2's player.
"""

from __future__ import annotations

from typing import Final

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def _profile(depth: int, reliability: ReliabilityPolicy,
             durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> QoSProfile:
    return QoSProfile(  # type: ignore[no-untyped-call]
        history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
        durability=durability)


COMMAND_QOS: Final = _profile(10, ReliabilityPolicy.RELIABLE)
#: What command writers offer: COMMAND_QOS with a history that keeps each command until every
#: reader acknowledged it, so that a recorder which a loaded machine stalls for a moment
#: still gets every one (a reader's depth is its own; the plant keeps the newest 10).
COMMAND_WRITER_QOS: Final = _profile(1000, ReliabilityPolicy.RELIABLE)
STATE_QOS: Final = _profile(100, ReliabilityPolicy.RELIABLE)
DESCRIPTION_QOS: Final = _profile(1, ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_QOS: Final = _profile(1, ReliabilityPolicy.BEST_EFFORT)
DIAGNOSTICS_QOS: Final = STATE_QOS
