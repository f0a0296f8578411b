"""Joint, topic and service names of the LLRR interface (no ROS imports).

Topic names are relative, so they resolve in the node's namespace (``-r __ns:=/llrr``) and
can be remapped; ``/clock`` and ``/diagnostics`` are absolute by ROS convention. Service
names starting with ``~/`` are private to the plant node (``/llrr_plant/reset``).
"""

from __future__ import annotations

from typing import Final

#: Joint order of every array and message: the chain from the pelvis to the foot.
JOINT_NAMES: Final = ('hip', 'knee', 'ankle')

#: Default node name of the plant (and of a real driver standing in for it).
PLANT_NODE: Final = 'llrr_plant'
#: Default node name of the joint controller (``llrr-controller``).
CONTROLLER_NODE: Final = 'llrr_controller'
#: Default node names of the bag recorder (``llrr-recorder``) and player (``llrr-replay``).
RECORDER_NODE: Final = 'llrr_recorder'
REPLAY_NODE: Final = 'llrr_replay'

#: Default node name of the shadow twin (``llrr-shadow``) and its topics: the twin's
#: prediction beside the robot, and measured minus predicted (positions, currents as effort).
SHADOW_NODE: Final = 'llrr_shadow'
SHADOW_JOINT_STATES: Final = 'shadow/joint_states'
SHADOW_RESIDUALS: Final = 'shadow/residuals'

JOINT_STATES: Final = 'joint_states'
#: All three motor voltages in one ``std_msgs/Float64MultiArray`` (V, :data:`JOINT_NAMES`
#: order), beside the per-joint ``<joint>/voltage`` topics: one write per control period,
#: and the three land in the same integration step (ros2_control's forward command
#: controllers take a group's commands the same way).
VOLTAGES: Final = 'voltages'
MOTOR_STATES: Final = 'motor_states'
TELEMETRY: Final = 'telemetry'
ROBOT_DESCRIPTION: Final = 'robot_description'
DIAGNOSTICS: Final = '/diagnostics'
CLOCK: Final = '/clock'
#: Topics every ROS node has (log and parameter changes): infrastructure, not experiment data.
ROSOUT: Final = '/rosout'
PARAMETER_EVENTS: Final = '/parameter_events'

RESET_SERVICE: Final = '~/reset'
PAUSE_SERVICE: Final = '~/pause'
RESUME_SERVICE: Final = '~/resume'
STEP_SERVICE: Final = '~/step'
#: rclpy's parameter services of every node (``ros2 param`` uses them).
GET_PARAMETERS_SERVICE: Final = '~/get_parameters'
SET_PARAMETERS_SERVICE: Final = '~/set_parameters'
DESCRIBE_PARAMETERS_SERVICE: Final = '~/describe_parameters'
LIST_PARAMETERS_SERVICE: Final = '~/list_parameters'
#: Trajectories for the controller (``trajectory_msgs/JointTrajectory``, the topic interface of
#: ros2_control's joint_trajectory_controller).
JOINT_TRAJECTORY: Final = 'joint_trajectory'
#: The controller's services (``std_srvs/Trigger``) and its latched safety state
#: (``std_msgs/String``, transient local).
START_SERVICE: Final = '~/start'
STOP_SERVICE: Final = '~/stop'
RESET_FAULT_SERVICE: Final = '~/reset_fault'
SAFETY_TOPIC: Final = '~/safety'
#: The controller's stops (docs/safety.md): the emergency stop as a service (``Trigger``)
#: and a topic of the same name (``std_msgs/Bool``: true engages and holds it, false
#: releases it; it stays latched until ``~/reset_fault``), the protective stop (``Trigger``).
EMERGENCY_STOP: Final = '~/emergency_stop'
PROTECTIVE_STOP_SERVICE: Final = '~/protective_stop'

#: The twin's faults (docs/safety.md, Faults): faults in (``std_msgs/String``, YAML or JSON:
#: one fault, or a list; onsets count from their arrival), their removal (``std_srvs/
#: Trigger``) and the faults in force (``std_msgs/String``, JSON, transient local).
INJECT_FAULT_TOPIC: Final = '~/inject_fault'
CLEAR_FAULTS_SERVICE: Final = '~/clear_faults'
FAULTS_TOPIC: Final = '~/faults'

#: Integer parameter of the plant node: integration steps one call of ``~/step`` advances.
STEP_COUNT_PARAMETER: Final = 'step_count'


def voltage_topic(joint: str) -> str:
    """Return the command topic of ``joint`` (``'hip/voltage'``).

    :raises ValueError: if ``joint`` is not one of :data:`JOINT_NAMES`.
    """
    if joint not in JOINT_NAMES:
        raise ValueError(f'unknown joint {joint!r}; expected one of {", ".join(JOINT_NAMES)}')
    return f'{joint}/voltage'


def external_torque_topic(joint: str) -> str:
    """Return the twin's disturbance input of ``joint`` (``'knee/external_torque'``).

    ``std_msgs/Float64``, N m on the joint side (a patient's spasm, a therapist's hand): an
    input of the twin only; a real motor driver has no such topic.

    :raises ValueError: if ``joint`` is not one of :data:`JOINT_NAMES`.
    """
    return voltage_topic(joint).replace('/voltage', '/external_torque')


def private_service(node_name: str, service: str, namespace: str = '/') -> str:
    """Return the absolute name of a private service (``'~/reset'``) of ``node_name``."""
    prefix = namespace.rstrip('/')
    return f'{prefix}/{node_name}/{service.removeprefix("~/")}'
