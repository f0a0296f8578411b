"""Test-wide settings: DDS stays on this machine, on a domain of this test run."""

import os
import sys

# Network rule: set before anything loads rclpy, also inherited by every node subprocess.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
os.environ['AMENT_PREFIX_PATH'] = os.pathsep.join(
    p for p in (sys.prefix, os.environ.get('AMENT_PREFIX_PATH')) if p)
os.environ.setdefault('MPLBACKEND', 'Agg')
