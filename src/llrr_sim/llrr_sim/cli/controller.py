"""``llrr controller`` (the verbs of ``llrr-controller``) and ``llrr call`` (any Trigger service).

``start``, ``stop``, ``reset-fault``, ``emergency-stop`` and ``protective-stop`` call the
controller's ``std_srvs/Trigger`` services,
``status`` reads its latched ``~/safety`` state, ``move`` sends one ``JointTrajectory`` to a
posture and reports what the controller made of it (its log line on ``/rosout``: following,
or refused with the reason). ``llrr call SERVICE`` calls any Trigger service by name.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Final, TextIO

from llrr_msgs_py import names
from llrr_sim.argtypes import UsageError, positive
from llrr_sim.cli.actions import plant_client, trigger
from llrr_sim.client import ClientError, Session

#: verb -> (service, help).
TRIGGERS: Final = {
    'start': (names.START_SERVICE, 'start the configured exercise from the current posture'),
    'stop': (names.STOP_SERVICE, 'a controlled stop (within controller.stop_time)'),
    'reset-fault': (names.RESET_FAULT_SERVICE,
                    'leave a latched safety fault once no violation is present'),
    'emergency-stop': (names.EMERGENCY_STOP, 'an emergency stop of '
                       'safety.emergency_stop_category (0 or 1), latched until reset-fault'),
    'protective-stop': (names.PROTECTIVE_STOP_SERVICE,
                        'a protective stop: hold the leg under power until reset-fault'),
}
#: How the controller's log lines about a trajectory start (nodes/controller_node.py).
FOLLOWING: Final = 'following a trajectory'
REFUSED: Final = 'joint_trajectory refused: '


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``controller`` (start, stop, reset-fault, the two stops, status, move), ``call``."""
    controller = commands.add_parser(
        'controller', help='the controller node: start, stop, reset-fault, emergency-stop, '
        'protective-stop, status, move',
        description='Drive llrr-controller (docs/control.md) without ros2cli.',
        epilog='examples: llrr controller reset-fault; llrr controller start; '
        'llrr controller status; llrr controller move hip=-55 knee=-70 --time 3')
    controller.add_argument('--controller', default=names.CONTROLLER_NODE, metavar='NODE',
                            help=f'controller node name (default {names.CONTROLLER_NODE})')
    verbs = controller.add_subparsers(dest='verb', required=True, metavar='VERB')
    for verb, (service, text) in TRIGGERS.items():
        verbs.add_parser(verb, help=text).set_defaults(func=trigger(service, 'controller'))
    verbs.add_parser('status', help='its safety state (waiting, holding, tracking, fault: ...)'
                     ).set_defaults(func=status)
    move = verbs.add_parser(
        'move', help='a trajectory to a posture (joints not named hold)',
        description='Send one trajectory_msgs/JointTrajectory point on joint_trajectory: '
        'reach the posture at --time from now (quintic, at rest at the end), checked by '
        'the controller like an exercise. Angles are the joint positions of joint_states '
        '(the paper\'s frames, docs/model.md; knee flexion = -knee).')
    move.add_argument('posture', nargs='+', type=_joint_angle, metavar='JOINT=DEG',
                      help='target angle of a joint, degrees (hip=-55 knee=-70)')
    move.add_argument('--time', type=positive, default=2.0, metavar='SECONDS',
                      help='time to reach it (default %(default)s)')
    move.add_argument('--rad', action='store_true', help='the angles are in radians')
    move.set_defaults(func=move_to)

    call = commands.add_parser(
        'call', help='call a std_srvs/Trigger service by name',
        description='Call the std_srvs/Trigger service SERVICE and print its message; a '
        'refusal is an error with the node\'s reason. A relative name is in the namespace '
        '(-n).', epilog='examples: llrr call /llrr_controller/reset_fault | '
        'llrr -n /llrr_1 call llrr_plant/pause')
    call.add_argument('service', metavar='SERVICE')
    call.set_defaults(func=call_service)


def _joint_angle(text: str) -> tuple[str, float]:
    joint, _, value = text.partition('=')
    if joint not in names.JOINT_NAMES:
        raise argparse.ArgumentTypeError(
            f'{text!r}: expected JOINT=ANGLE with JOINT one of {", ".join(names.JOINT_NAMES)}')
    try:
        angle = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r}: the angle is not a number') from None
    if not math.isfinite(angle):
        raise argparse.ArgumentTypeError(f'{text!r}: the angle must be finite')
    return joint, angle


def call_service(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr call SERVICE``: call a Trigger service, print its message."""
    with Session('llrr_call') as session:
        client = plant_client(session, args)
        print(client.call_trigger(client.topic(args.service)), file=out)


def status(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr controller status``: print the controller's latched safety state."""
    from std_msgs.msg import String

    from llrr_msgs_py.qos import DESCRIPTION_QOS

    with Session('llrr_controller_status') as session:
        client = plant_client(session, args, args.controller)
        topic = client.service(names.SAFETY_TOPIC)
        texts: list[str] = []
        session.node.create_subscription(String, topic, lambda msg: texts.append(msg.data),
                                         DESCRIPTION_QOS)
        client.spin_until(lambda: texts, what=f'the safety state on {topic} (is '
                          f'{args.controller} running on this ROS_DOMAIN_ID?)')
        print(f'{args.controller}: {texts[-1]}', file=out)


def move_to(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr controller move JOINT=DEG ...``: one trajectory point, and the controller's word.

    :raises ClientError: if the controller does not subscribe or refuses the motion.
    """
    from builtin_interfaces.msg import Duration
    from rcl_interfaces.msg import Log
    from rclpy.duration import Duration as RclDuration
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from llrr_msgs_py.qos import COMMAND_QOS
    from llrr_sim.client.matching import MatchingWait

    posture = dict(args.posture)
    if len(posture) != len(args.posture):
        raise UsageError('name each joint once')
    targets = {j: a if args.rad else math.radians(a) for j, a in posture.items()}
    seconds, nanoseconds = divmod(round(args.time * 1e9), 10**9)
    msg = JointTrajectory(joint_names=list(targets), points=[JointTrajectoryPoint(
        positions=list(targets.values()), time_from_start=Duration(sec=seconds,
                                                                   nanosec=nanoseconds))])
    with Session('llrr_controller_move') as session:
        client = plant_client(session, args, args.controller)
        node = session.node
        topic = client.topic(names.JOINT_TRAJECTORY)
        publisher = node.create_publisher(JointTrajectory, topic, COMMAND_QOS)
        # The controller's answer is a log line; rosout is transient local, so the line
        # reaches us even if our subscription matches after it was written.
        answers: list[str] = []
        logger = args.controller
        sent_at = math.inf

        def heard(log: Log) -> None:
            if log.name.rsplit('.', 1)[-1] == logger and log.stamp.sec + \
                    log.stamp.nanosec * 1e-9 >= sent_at and log.msg.startswith(
                        (FOLLOWING, REFUSED)):
                answers.append(log.msg)

        node.create_subscription(Log, names.ROSOUT, heard, QoSProfile(
            depth=100, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        wait = MatchingWait(node, [publisher])
        client.spin_until(wait.done, what=lambda: f'{args.controller} to subscribe {topic} '
                          f'({wait.status().describe()})')
        sent_at = time.time()
        publisher.publish(msg)
        publisher.wait_for_all_acked(RclDuration(seconds=args.timeout))
        answer = client.spin_until(lambda: answers and answers[0],
                                   what=f'{args.controller} to log its answer on /rosout')
    if answer.startswith(REFUSED):
        raise ClientError(f'{args.controller} refused the motion: {answer.removeprefix(REFUSED)}')
    print(f'{args.controller}: {answer}', file=out)
