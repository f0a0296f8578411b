"""The order in which our nodes appear in the ROS graph: their parameter services last.

``llrr`` calls a node's service as soon as the node is in the graph, and says a service is
missing once the node is *up* without it (``llrr_sim.client.plant``). rclpy
creates a node's parameter services in ``Node.__init__``, before the plant loads its
kernels (seconds at load) and creates ``~/resume``: ``llrr resume`` right after a start
then said ``no such service``. Our nodes pass ``start_parameter_services=False`` and call
:func:`start_parameter_services` at the end of their ``__init__``, so that a node showing
``~/get_parameters`` has every service it will have.
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.parameter_service import ParameterService


def start_parameter_services(node: Node) -> None:
    """Create ``node``'s parameter services: call it last in the node's ``__init__``."""
    node._parameter_service = ParameterService(node)  # where rclpy's Node keeps its own
