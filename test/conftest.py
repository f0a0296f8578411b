"""Test-wide settings: DDS stays on this machine, on a domain of this test run."""

import os
import sys

# Network rule: set before anything loads rclpy, also inherited by every node subprocess.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
os.environ['AMENT_PREFIX_PATH'] = os.pathsep.join(
    p for p in (sys.prefix, os.environ.get('AMENT_PREFIX_PATH')) if p)
os.environ.setdefault('MPLBACKEND', 'Agg')


def pytest_sessionstart(session):
    """Compile (or load from numba's cache) the model kernels before any node is started.

    A node subprocess started on a cold cache would spend its first ~25 s compiling, longer
    than the integration tests wait for its first message.
    """
    from llrr_sim.model.params import PlantParams
    from llrr_sim.model.simulator import Simulator

    Simulator(PlantParams()).advance((0.0, 0.0, 0.0), 1)
