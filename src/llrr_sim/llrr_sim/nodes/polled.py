"""Reading 1 kHz states without an executor: the newest message, taken when a node needs it.

Used by the controller (``motor_states``, at each control period) and by ``llrr view``
(every state topic, once per display period): one take per period costs a fraction of one
executor dispatch per message, a few percent of a core at 1 kHz.
"""

from __future__ import annotations

from collections.abc import Iterator

from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile
from rclpy.serialization import deserialize_message
from rclpy.type_support import check_for_type_support
from sensor_msgs.msg import JointState

from llrr_msgs_py.conversions import JointArrays, joint_arrays
from llrr_msgs_py.serialized import JointStateReader


class PolledSubscription:
    """A subscription no executor dispatches: its node takes the messages when needed.

    It is the node's own rcl subscription (remapped and listed with the node) with rclpy's
    ``Subscription`` handle, minus the executor. It keeps the last ``depth`` messages
    (history depth), the newest only by default.
    """

    def __init__(self, node: Node, msg_type: type, topic: str, qos: QoSProfile,
                 depth: int = 1) -> None:
        """Subscribe ``node`` to ``topic`` with ``qos``'s reliability and durability."""
        self._msg_type = msg_type
        check_for_type_support(msg_type)  # rclpy's create_subscription does it; we bypass it
        kept = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                          reliability=qos.reliability, durability=qos.durability)
        with node.handle:
            self._handle = rclpy_implementation.Subscription(
                node.handle, msg_type, topic, kept.get_c_qos_profile())

    def _take(self) -> bytes | None:
        with self._handle:
            taken = self._handle.take_message(self._msg_type, True)
        return None if taken is None else taken[0]

    def taken(self) -> Iterator[bytes]:
        """Yield the bytes of the messages not taken yet, oldest first."""
        while (data := self._take()) is not None:
            yield data

    def newest(self) -> bytes | None:
        """Return the bytes of the newest message not taken yet (None if none)."""
        newest = None
        for data in self.taken():
            newest = data
        return newest

    def destroy(self) -> None:
        """Destroy the subscription (before its node)."""
        self._handle.destroy_when_not_in_use()


def read_joint_state(reader: JointStateReader, data: bytes) -> JointArrays:
    """Return the arrays of a serialized ``JointState``, read from the bytes if possible.

    Laid out as the plant's, it is read straight from them; anything else (other names,
    order, a frame) is deserialized.

    :raises MessageError: if a joint is missing or a field's length differs from the names.
    """
    arrays = reader.read(data)
    return joint_arrays(deserialize_message(data, JointState)) if arrays is None else arrays
