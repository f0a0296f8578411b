"""A ROS client library of the twin: reach a plant (or any of our nodes) from a node of our own.

Used by the ``llrr`` command, the benchmarks and the integration tests; no ros2cli needed.
"""

from llrr_sim.client.matching import MatchingStatus, MatchingWait, wait_for_matching
from llrr_sim.client.plant import ClientError, ParameterRefused, PlantClient
from llrr_sim.client.session import Session

__all__ = ['ClientError', 'MatchingStatus', 'MatchingWait', 'ParameterRefused', 'PlantClient',
           'Session', 'wait_for_matching']
