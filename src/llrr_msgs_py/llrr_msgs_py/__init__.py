"""Interface contract of the LLRR digital twin: names, topics, QoS and conversions.

Everything a real motor driver must honour to replace the plant node lives here; it uses
standard ROS 2 message types only. See ``docs/interface.md``.
"""

from llrr_msgs_py.names import (
    CLOCK,
    DIAGNOSTICS,
    JOINT_NAMES,
    JOINT_STATES,
    MOTOR_STATES,
    PAUSE_SERVICE,
    PLANT_NODE,
    RESET_SERVICE,
    RESUME_SERVICE,
    ROBOT_DESCRIPTION,
    STEP_COUNT_PARAMETER,
    STEP_SERVICE,
    TELEMETRY,
    private_service,
    voltage_topic,
)

__all__ = [
    'CLOCK', 'DIAGNOSTICS', 'JOINT_NAMES', 'JOINT_STATES', 'MOTOR_STATES', 'PAUSE_SERVICE',
    'PLANT_NODE', 'RESET_SERVICE', 'RESUME_SERVICE', 'ROBOT_DESCRIPTION',
    'STEP_COUNT_PARAMETER', 'STEP_SERVICE', 'TELEMETRY', 'private_service', 'voltage_topic',
]
