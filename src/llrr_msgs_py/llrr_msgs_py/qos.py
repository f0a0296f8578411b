"""QoS profiles of the LLRR topics.

Commands and states are reliable: every publisher (``ros2 topic pub`` is reliable by
default) and every subscriber (best-effort ones included) match them. States keep the last
100 samples, so a reader may fall that far behind a burst (``~/step``, ``real_time_factor``
0) before it loses the oldest; commands keep 10 (only the newest one matters).
``robot_description`` is transient local so late subscribers (robot_state_publisher)
receive the URDF; ``/clock`` is best effort, depth 1, like rosbag2's player.
"""

from __future__ import annotations

from typing import Final

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

COMMAND_QOS: Final = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE)
STATE_QOS: Final = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE)
DESCRIPTION_QOS: Final = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_QOS: Final = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE)
DIAGNOSTICS_QOS: Final = STATE_QOS
