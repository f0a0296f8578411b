"""Interface contract of the LLRR digital twin: names, topics, QoS and conversions.

Everything a real motor driver must honour to replace the plant node lives here; it uses
standard ROS 2 message types only. See ``docs/interface.md``.
"""

from llrr_msgs_py.names import (
    CLOCK,
    DESCRIBE_PARAMETERS_SERVICE,
    DIAGNOSTICS,
    GET_PARAMETERS_SERVICE,
    JOINT_NAMES,
    JOINT_STATES,
    LIST_PARAMETERS_SERVICE,
    MOTOR_STATES,
    PARAMETER_EVENTS,
    PAUSE_SERVICE,
    PLANT_NODE,
    RECORDER_NODE,
    REPLAY_NODE,
    RESET_SERVICE,
    RESUME_SERVICE,
    ROBOT_DESCRIPTION,
    ROSOUT,
    SET_PARAMETERS_SERVICE,
    STEP_COUNT_PARAMETER,
    STEP_SERVICE,
    TELEMETRY,
    VOLTAGES,
    private_service,
    voltage_topic,
)

__all__ = [
    'CLOCK', 'DESCRIBE_PARAMETERS_SERVICE', 'DIAGNOSTICS', 'GET_PARAMETERS_SERVICE',
    'JOINT_NAMES', 'JOINT_STATES', 'LIST_PARAMETERS_SERVICE', 'MOTOR_STATES',
    'PARAMETER_EVENTS', 'PAUSE_SERVICE', 'PLANT_NODE', 'RECORDER_NODE', 'REPLAY_NODE',
    'RESET_SERVICE', 'RESUME_SERVICE', 'ROBOT_DESCRIPTION', 'ROSOUT', 'SET_PARAMETERS_SERVICE',
    'STEP_COUNT_PARAMETER', 'STEP_SERVICE', 'TELEMETRY', 'VOLTAGES', 'private_service',
    'voltage_topic',
]
