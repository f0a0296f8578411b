"""``llrr view`` on a running twin (or a real driver): its topics into a :class:`LiveView`.

A thin adapter. The states come from subscriptions no executor dispatches
(:class:`~llrr_sim.nodes.polled.PolledSubscription`, newest message only): a
timer at the display rate takes the newest ``joint_states``, ``motor_states`` (currents),
``telemetry`` (voltages, external torques) and the controller's ``~/reference``, so a
1 kHz twin costs 60 takes a second, not 1000 dispatches. All but ``joint_states`` are
subscribed only while a viewer is shown what they carry (:meth:`LiveView.demand`): DDS
delivering a 1 kHz topic costs the process about 1 % of a core, read or not, and a
plant or controller publishes a topic only while someone subscribes it. The leg's
parameters are the plant node's: read once through its ``~/get_parameters`` service, then
followed on ``/parameter_events`` (a patient's height set at run time redraws the leg). The
safety state is the controller's ``~/safety`` text (namespaced, unlike ``/diagnostics``).
Deciding what to send and when is :class:`~llrr_sim.scene.live.LiveView`'s.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Final

import numpy as np
from rcl_interfaces.msg import ParameterEvent
from rcl_interfaces.srv import GetParameters
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from llrr_msgs_py import names
from llrr_msgs_py.conversions import MessageError
from llrr_msgs_py.qos import DESCRIPTION_QOS, STATE_QOS
from llrr_msgs_py.serialized import Floats, JointStateReader, TelemetryReader
from llrr_sim.model.errors import ParameterError
from llrr_sim.model.params import known_names as plant_names
from llrr_sim.nodes.polled import PolledSubscription, read_joint_state
from llrr_sim.nodes.shutdown import events_executor, start_node
from llrr_sim.nodes.startup import start_parameter_services
from llrr_sim.patient.params import known_names as patient_names
from llrr_sim.scene.leg import leg_from_values
from llrr_sim.scene.live import LiveView, Sink, safety_from_text

VIEW_NODE: Final = 'llrr_view'
#: Seconds between asks for the plant's parameters until it answers.
PARAMETER_RETRY: Final = 1.0
#: Seconds without an answer after which the leg is drawn from Table 2 (a driver that
#: serves no parameters); an answer later still replaces it.
PARAMETER_PATIENCE: Final = 10.0


class ViewNode(Node):
    """Feeds ``view`` from the twin in this node's namespace; sends at the view's rate."""

    def __init__(self, view: LiveView, *, plant_node: str = names.PLANT_NODE,
                 controller_node: str = names.CONTROLLER_NODE, **kwargs: Any) -> None:
        """Subscribe; ask the plant for its parameters; draw nothing until they arrive."""
        super().__init__(VIEW_NODE, start_parameter_services=False, **kwargs)
        self._view = view
        self._values: dict[str, Any] | None = None
        self._reader = JointStateReader()
        self._telemetry = TelemetryReader()
        self._polled = {
            'joints': PolledSubscription(self, JointState, names.JOINT_STATES, STATE_QOS)}
        #: The other topics: the view's inputs each gives, its type and its name.
        self._on_demand: dict[str, tuple[frozenset[str], type, str]] = {
            'motors': (frozenset({'currents'}), JointState, names.MOTOR_STATES),
            'telemetry': (frozenset({'voltages', 'torque'}), Float64MultiArray,
                          names.TELEMETRY),
            'reference': (frozenset({'reference'}), JointState,
                          f'{controller_node}/reference')}
        namespace = self.get_namespace().rstrip('/')
        self._plant = f'{namespace}/{plant_node}'
        self._get = self.create_client(GetParameters, f'{self._plant}/get_parameters')
        self._asked: Future | None = None
        self._asked_at = -float('inf')
        self._started = time.monotonic()
        self._defaults = False
        events = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(ParameterEvent, names.PARAMETER_EVENTS, self._on_parameters,
                                 events)
        self.create_subscription(String, f'{controller_node}/safety', self._on_safety,
                                 DESCRIPTION_QOS)
        self.create_timer(view.period_ns / 1e9, self._on_timer)
        start_parameter_services(self)  # last: the sign that every service is up

    def destroy_node(self) -> None:
        """Destroy the polled subscriptions, then the node."""
        for subscription in self._polled.values():
            subscription.destroy()
        super().destroy_node()

    def _on_timer(self) -> None:
        if self._values is None:
            self._ask_parameters()
            if time.monotonic() - self._started < PARAMETER_PATIENCE:
                return
            if not self._defaults:
                self._defaults = True
                self.get_logger().warning(
                    f'{self._plant} has not answered ~/get_parameters: drawing the leg of '
                    'Table 2 until it does')
        self._follow_demand()
        self._take('joints', self._on_joint_state)
        self._take('motors', lambda data: self._view.currents(self._effort(data)))
        self._take('telemetry', self._on_telemetry)
        self._take('reference', lambda data: self._view.reference(self._positions(data)))
        self._view.tick(time.monotonic_ns())

    def _follow_demand(self) -> None:
        """Subscribe the topics whose values a viewer is shown, drop the others."""
        wanted = self._view.demand()
        for which, (inputs, msg_type, topic) in self._on_demand.items():
            polled = self._polled.get(which)
            if polled is None and inputs & wanted:
                self._polled[which] = PolledSubscription(self, msg_type, topic, STATE_QOS)
            elif polled is not None and not inputs & wanted:
                del self._polled[which]
                polled.destroy()

    def _take(self, which: str, use: Callable[[bytes], None]) -> None:
        polled = self._polled.get(which)
        data = None if polled is None else polled.newest()
        if data is not None:
            use(data)

    def _joint_state(self, data: bytes) -> tuple[float, Floats | None, Floats | None] | None:
        """Return the stamp, positions and efforts of a ``JointState`` (None: unusable).

        As Python floats, read straight from the plant's bytes (nothing on the way to the
        viewer needs an array).
        """
        read = self._reader.floats(data)
        if read is not None:
            return read[0], read[1], read[3]
        try:  # another layout (a driver's names or order): deserialized
            arrays = read_joint_state(self._reader, data)
        except MessageError as error:
            self.get_logger().warning(f'joint state ignored: {error}', throttle_duration_sec=5)
            return None
        return arrays.time, _floats(arrays.position), _floats(arrays.effort)

    def _on_joint_state(self, data: bytes) -> None:
        state = self._joint_state(data)
        if state is not None and state[1] is not None:
            self._view.state(round(state[0] * 1e9), state[1])

    def _effort(self, data: bytes) -> Floats | None:
        state = self._joint_state(data)
        return None if state is None else state[2]

    def _positions(self, data: bytes) -> Floats | None:
        state = self._joint_state(data)
        return None if state is None else state[1]

    def _on_telemetry(self, data: bytes) -> None:
        try:
            rows = self._telemetry.floats(data)
        except MessageError:
            return
        self._view.voltages(rows['voltage'])
        self._view.torque(rows['external_torque'])

    def _on_safety(self, msg: String) -> None:
        self._view.safety(safety_from_text(msg.data))

    # -- the plant's parameters -----------------------------------------------------------
    def _ask_parameters(self) -> None:
        now = time.monotonic()
        if (self._asked is not None and not self._asked.done()
                and now - self._asked_at < PARAMETER_RETRY) or not self._get.service_is_ready():
            return
        request = GetParameters.Request(names=sorted(plant_names() | patient_names()))
        self._asked, self._asked_at = self._get.call_async(request), now
        self._asked.add_done_callback(lambda future: self._on_values(request.names, future))

    def _on_values(self, asked: list[str], future: Future) -> None:
        response = future.result()
        if response is None or self._values is not None:
            return
        values = {name: parameter_value_to_python(value)
                  for name, value in zip(asked, response.values, strict=True)
                  if value.type != 0}  # PARAMETER_NOT_SET: the plant has no such parameter
        self._use(values)

    def _on_parameters(self, event: ParameterEvent) -> None:
        if event.node != self._plant or self._values is None:
            return
        changed = {p.name: parameter_value_to_python(p.value)
                   for p in (*event.new_parameters, *event.changed_parameters)}
        if changed.keys() & (plant_names() | patient_names()):
            self._use({**self._values, **changed})

    def _use(self, values: dict[str, Any]) -> None:
        try:
            leg = leg_from_values(values)
        except ParameterError as error:
            self.get_logger().warning(f'parameters not drawn: {error}')
            return
        self._values = values
        self._view.set_leg(leg)


def _floats(values: np.ndarray | None) -> Floats | None:
    return None if values is None else tuple(values.tolist())


def run_view(sink: Sink, display_rate: float, *, namespace: str = '/',
             plant_node: str = names.PLANT_NODE,
             controller_node: str = names.CONTROLLER_NODE) -> int:
    """Show the twin in ``namespace`` through ``sink`` until SIGINT/SIGTERM; return 0.

    :raises SystemExit: with status 2 if rclpy refuses the namespace.
    """
    def build(context: Context) -> ViewNode:
        view = LiveView(leg_from_values({}), sink, display_rate)
        return ViewNode(view, plant_node=plant_node, controller_node=controller_node,
                        namespace=namespace, context=context)

    started = start_node(build, 'llrr view', [], (), executor=events_executor)
    return 1 if started is None else started.spin_until_stopped()
