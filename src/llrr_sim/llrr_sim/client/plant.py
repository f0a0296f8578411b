"""A small rclpy client of the plant node: services, parameters, topics (no ros2cli needed).

Every wait is a spin of the session's own executor until a condition holds or a deadline
passes. The parameter calls work on any node (``plant=names.REPLAY_NODE`` reaches the
replayer).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.client import Client
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.publisher import Publisher
from rclpy.task import Future
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from llrr_msgs_py import names
from llrr_msgs_py.qos import COMMAND_WRITER_QOS
from llrr_sim.client.matching import MatchingStatus, MatchingWait, wait_for_matching
from llrr_sim.schema import Kind, ParameterSpec, did_you_mean

T = TypeVar('T')
#: Seconds a node may show other services but not the one called before the call fails.
ABSENCE_SETTLE = 1.0


class ClientError(RuntimeError):
    """The plant did not answer, or refused what was asked; the message says which."""


class ParameterRefused(ClientError):
    """The node has no such parameter, or refused the value: the caller's mistake."""


class PlantClient:
    """Talks to one plant node (``llrr_plant`` by default) from a node of our own."""

    def __init__(self, node: Node, executor: SingleThreadedExecutor, *,
                 plant: str = names.PLANT_NODE, namespace: str = '/',
                 timeout: float = 10.0) -> None:
        """Use ``node`` (spun by ``executor``) to reach ``plant`` in ``namespace``."""
        self.node = node
        self.executor = executor
        self.plant = plant
        self.namespace = namespace
        self.timeout = timeout
        self._publishers: dict[str, Publisher] | None = None
        self._clients: dict[str, Client] = {}

    @property
    def _voltage(self) -> dict[str, Publisher]:
        # Made on first use: a parameter or service call has no voltage publishers for the
        # plant and every other process to discover.
        if self._publishers is None:
            self._publishers = {
                j: self.node.create_publisher(Float64, self.topic(names.voltage_topic(j)),
                                              COMMAND_WRITER_QOS) for j in names.JOINT_NAMES}
        return self._publishers

    def topic(self, relative: str) -> str:
        """Return ``relative`` resolved in the plant's namespace."""
        return relative if relative.startswith('/') else \
            f'{self.namespace.rstrip("/")}/{relative}'

    def service(self, private: str) -> str:
        """Return the absolute name of the plant's private service ``private``."""
        return names.private_service(self.plant, private, self.namespace)

    def spin_until(self, predicate: Callable[[], T | None], timeout: float | None = None,
                   what: str | Callable[[], str] = 'condition') -> T:
        """Spin until ``predicate()`` returns a truthy value and return it.

        :param what: what is waited for, for the error; a callable is asked at the timeout.
        :raises ClientError: when ``timeout`` (default: the session's) passes first.
        """
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        while True:
            result = predicate()
            if result:
                return result
            if time.monotonic() > deadline:
                raise ClientError(f'timed out waiting for {what() if callable(what) else what}')
            self.executor.spin_once(timeout_sec=0.02)

    def prepare(self, service_type: Any, name: str) -> Client:
        """Return our client of service ``name``, made once.

        Made early, it is discovered while other calls run (``llrr param set`` describes,
        then sets).
        """
        client = self._clients.get(name)
        if client is None:
            client = self._clients[name] = self.node.create_client(service_type, name)
        return client

    def _call(self, service_type: Any, name: str, request: Any) -> Any:
        client = self.prepare(service_type, name)
        missing = _Absence(self.node, name, _type_name(service_type), self._plants_seen)
        self.spin_until(lambda: client.service_is_ready() or missing.settled(),
                        what=missing.describe)
        if not client.service_is_ready():
            raise ClientError(missing.describe())
        future: Future = client.call_async(request)
        self.spin_until(future.done, what=f'an answer from {name}')
        if future.exception() is not None:
            raise ClientError(f'{name} failed: {future.exception()}')
        return future.result()

    def _plants_seen(self, node_name: str) -> str:
        """Return :meth:`plants_hint` for our plant's name, else ``''``."""
        return self.plants_hint() if node_name == self.plant else ''

    def call_trigger(self, name: str, refusal: str = '') -> str:
        """Call the ``std_srvs/Trigger`` service ``name`` (absolute); return its message.

        :param refusal: how a refusal's message starts (default ``'<name> refused'``).
        :raises ClientError: if it does not exist (with near names), is of another type,
            or refuses (its message says why).
        """
        response = self._call(Trigger, name, Trigger.Request())
        if not response.success:
            raise ClientError(f'{refusal or name + " refused"}: {response.message}')
        return str(response.message)

    def trigger(self, private: str) -> str:
        """Call the plant's ``std_srvs/Trigger`` service ``private``; return its message.

        :raises ClientError: if the plant refuses (its message says why).
        """
        return self.call_trigger(self.service(private),
                                 f'{self.plant} refused {private.removeprefix("~/")}')

    def step(self, count: int) -> str:
        """Set ``step_count``, call ``~/step`` and wait for the state after the last step.

        :raises ClientError: if the plant is not paused or does not get there in time.
        """
        from sensor_msgs.msg import JointState

        from llrr_msgs_py.conversions import seconds
        from llrr_msgs_py.qos import STATE_QOS

        step = float(self.get_parameters(['integration_step'])['integration_step'])
        times: list[float] = []
        subscription = self.node.create_subscription(
            JointState, self.topic(names.JOINT_STATES),
            lambda msg: times.append(seconds(msg.header.stamp)), STATE_QOS)
        try:
            self.spin_until(lambda: times, what=f'{names.JOINT_STATES} from {self.plant}')
            self.set_parameters({names.STEP_COUNT_PARAMETER: count})
            # Before the call: the stepped state may arrive while we wait for its answer.
            target = times[-1] + count * step
            message = self.trigger(names.STEP_SERVICE)
            self.spin_until(lambda: times[-1] >= target - step / 2,
                            what=f'the state at t = {target:.9g} s')
        finally:
            self.node.destroy_subscription(subscription)
        return message

    def get_parameters(self, parameter_names: Sequence[str]) -> dict[str, Any]:
        """Return the node's values of ``parameter_names``.

        :raises ClientError: for a name the node does not declare (with a did-you-mean).
        """
        request = GetParameters.Request(names=list(parameter_names))
        response = self._call(GetParameters, self.service(names.GET_PARAMETERS_SERVICE), request)
        if len(response.values) != len(parameter_names):  # rclpy answers [] for an unknown
            self._raise_unknown(parameter_names)
        values = {}
        for name, value in zip(parameter_names, response.values, strict=True):
            if value.type == ParameterType.PARAMETER_NOT_SET:
                self._raise_unknown([name])
            values[name] = parameter_value_to_python(value)
        return values

    def parameter_names(self) -> list[str]:
        """Return every parameter the node declares."""
        response = self._call(ListParameters, self.service(names.LIST_PARAMETERS_SERVICE),
                              ListParameters.Request())
        return sorted(response.result.names)

    def _raise_unknown(self, parameter_names: Sequence[str]) -> None:
        known = self.parameter_names()
        for name in parameter_names:
            if name not in known:
                hint = did_you_mean(name, known) or (
                    f' (it has {len(known)}; llrr param list shows them)')
                raise ParameterRefused(f'{self.plant} has no parameter {name!r}{hint}')

    def describe(self, parameter_names: Sequence[str]) -> dict[str, ParameterDescriptor]:
        """Return the descriptor of each of ``parameter_names``.

        :raises ClientError: for a name the node does not declare (with a did-you-mean).
        """
        request = DescribeParameters.Request(names=list(parameter_names))
        response = self._call(DescribeParameters, self.service(names.DESCRIBE_PARAMETERS_SERVICE),
                              request)
        found = {d.name: d for d in response.descriptors}
        if any(n not in found for n in parameter_names):  # rclpy answers with all of them
            self._raise_unknown(parameter_names)
        return {n: found[n] for n in parameter_names}

    def set_parameters(self, values: Mapping[str, Any]) -> None:
        """Set parameters one by one, as ``ros2 param set`` does.

        :raises ClientError: with the node's reason for the first refused value.
        """
        request = SetParameters.Request(parameters=[
            ParameterMsg(name=n, value=Parameter(n, value=v).get_parameter_value())
            for n, v in values.items()])
        response = self._call(SetParameters, self.service(names.SET_PARAMETERS_SERVICE), request)
        result: SetParametersResult
        for name, result in zip(values, response.results, strict=True):
            if not result.successful:
                raise ParameterRefused(f'{self.plant} refused {name}: {result.reason}')

    def voltage_topics(self) -> dict[str, str]:
        """Return each joint's resolved command topic (``{'hip': '/hip/voltage', ...}``)."""
        return {j: p.topic_name for j, p in self._voltage.items()}

    def wait_for_command_subscribers(self, minimum: int = 1,
                                     joints: Sequence[str] = names.JOINT_NAMES, *,
                                     required: bool = False) -> MatchingStatus:
        """Wait until discovery has settled and every subscription on ``<joint>/voltage`` matched.

        The rule of :mod:`llrr_sim.client.matching`, on the topics of ``joints``, at least
        ``minimum`` each (1: the plant's), within the session's timeout. A ``minimum`` above
        1 says how many there are: the discovery window then ends once they have matched.

        :param required: a timeout with the minimum reached but not everything else is an
            error too (else the status says so: ``status.complete(minimum)`` is False).
        :return: the status at the end (``describe()``: ``'/hip/voltage 2 of 2, ...'``).
        :raises ClientError: if fewer than ``minimum`` subscriptions (the plant's) matched
            within the timeout.
        """
        wait = MatchingWait(self.node, [self._voltage[j] for j in joints], minimum=minimum,
                            minimum_is_all=minimum > 1)
        status = wait_for_matching(wait, self.timeout,
                                   lambda: self.executor.spin_once(timeout_sec=0.02))
        if not all(status.matched.values()):
            raise ClientError(f'timed out waiting for {self.plant} to subscribe '
                              f'{status.describe()} ({self._is_it_running()})')
        if not status.has_minimum(minimum):
            raise ClientError(f'timed out waiting for {minimum} subscriptions of each voltage '
                              f'topic: {status.missing(minimum)}')
        if required and not status.complete(minimum):
            raise ClientError('timed out waiting for every subscription of the voltage topics '
                              f'to match: {status.missing(minimum)}')
        return status

    def _is_it_running(self) -> str:
        hint = self.plants_hint()
        return f'is {self.plant} running on this ROS_DOMAIN_ID?' + (f' {hint}' if hint else '')

    def plants_hint(self) -> str:
        """Return ``'plants seen: /llrr/llrr_plant, use -n /llrr'`` or ``''``.

        Lists the nodes named like ours, and the publishers of any ``joint_states``, in other
        namespaces than ours.
        """
        ours = self.namespace.rstrip('/') or '/'
        seen = {(ns, n) for n, ns in self.node.get_node_names_and_namespaces()
                if n == self.plant}
        for topic, _ in self.node.get_topic_names_and_types():
            if topic.rsplit('/', 1)[-1] == names.JOINT_STATES:
                seen.update((p.node_namespace, p.node_name)
                            for p in self.node.get_publishers_info_by_topic(topic))
        others = sorted((ns, n) for ns, n in seen if ns != ours)
        if not others:
            return ''
        plants = ', '.join(f'{ns.rstrip("/")}/{n}' for ns, n in others)
        return f'plants seen: {plants}, use -n {others[0][0]}'

    def occupants(self, node_names: Sequence[str] = (names.PLANT_NODE, names.RECORDER_NODE)
                  ) -> list[str]:
        """Return the nodes already using our names: a plant's, its topics (``/ns/node``).

        Waits for discovery to settle first (:class:`~llrr_sim.client.matching.MatchingWait`
        without publishers). Counted: nodes named ``node_names`` in our namespace, and any
        other node publishing the plant's sample topics or its voltage commands there.
        """
        wait_for_matching(MatchingWait(self.node, [], minimum=0), self.timeout,
                          lambda: self.executor.spin_once(timeout_sec=0.02))
        ours = self.namespace.rstrip('/') or '/'
        me = (self.node.get_namespace(), self.node.get_name())
        found = {(ns, n) for n, ns in self.node.get_node_names_and_namespaces()
                 if ns == ours and n in node_names}
        topics = [names.JOINT_STATES, names.MOTOR_STATES, names.TELEMETRY, names.VOLTAGES,
                  *map(names.voltage_topic, names.JOINT_NAMES)]
        for topic in topics:
            found.update((p.node_namespace, p.node_name)
                         for p in self.node.get_publishers_info_by_topic(self.topic(topic)))
        return sorted(f'{ns.rstrip("/")}/{n}' for ns, n in found - {me})

    def wait_for_delivery(self, timeout: float = 2.0) -> None:
        """Wait until every subscription acknowledged what we published (reliable QoS)."""
        from rclpy.duration import Duration

        for publisher in self._voltage.values():
            publisher.wait_for_all_acked(Duration(seconds=timeout))

    def publish_voltages(self, volts: Mapping[str, float]) -> None:
        """Publish one voltage command per joint named in ``volts``."""
        for joint, value in volts.items():
            self._voltage[joint].publish(Float64(data=float(value)))


class _Absence:
    """Whether a service's node is in the graph without it; what to say while it is missing.

    A node is up once it shows its parameter services: our nodes create them last
    (:mod:`llrr_sim.nodes.startup`), and rclpy's default creates them first, so another
    node counts as up at once, as before. A node that is up without this service for
    :data:`ABSENCE_SETTLE` seconds (the rest of its announcements arriving) lacks it: the
    call fails then, not at the timeout. Before it is up (the plant loads its kernels
    between its first services and ``~/resume``: seconds at load), the call waits.
    """

    def __init__(self, node: Node, name: str, type_name: str,
                 hint: Callable[[str], str], clock: Callable[[], float] = time.monotonic
                 ) -> None:
        """Watch service ``name`` of type ``type_name``; ``hint(node)`` adds to a missing node."""
        self._node = node
        self._hint = hint
        self.name = name
        self._type_name = type_name
        self._clock = clock
        self.node_path, _, self.service = name.rpartition('/')
        namespace, _, self.node_name = self.node_path.rpartition('/')
        self._namespace = namespace or '/'
        self._since: float | None = None

    def _services(self) -> dict[str, list[str]] | None:
        """Return the node's services and their types, or None while it is not in the graph."""
        if (self.node_name, self._namespace) not in self._node.get_node_names_and_namespaces():
            return None
        return dict(self._node.get_service_names_and_types_by_node(self.node_name,
                                                                   self._namespace))

    def settled(self) -> bool:
        """Tell whether the node has been up without this service for a while."""
        services = self._services()
        if (not services or f'{self.node_path}/get_parameters' not in services
                or (self.name in services and self._type_name in services[self.name])):
            self._since = None
            return False
        now = self._clock()
        self._since = now if self._since is None else self._since
        return now - self._since >= ABSENCE_SETTLE

    def describe(self) -> str:
        """Say what is missing: the node, its service (with near names), or the type."""
        services = self._services()
        if services is None:
            hint = self._hint(self.node_name)
            return (f'service {self.name} (is {self.node_name} running on this ROS_DOMAIN_ID?'
                    + (f' {hint}' if hint else '') + ')')
        if self.name in services and self._type_name not in services[self.name]:
            return (f'service {self.name}: it is a {", ".join(services[self.name])}, not a '
                    f'{self._type_name}')
        return f'service {self.name}: {self.node_path} has no such service' + (
            did_you_mean(self.name, services)
            or f' (it has {", ".join(sorted(services)) or "none yet"})')


def _type_name(service_type: Any) -> str:
    """Return ``'std_srvs/srv/Trigger'`` for the class ``std_srvs.srv.Trigger``."""
    return f'{service_type.__module__.split(".")[0]}/srv/{service_type.__name__}'


_KINDS: dict[int, Kind] = {
    ParameterType.PARAMETER_BOOL: Kind.BOOL,
    ParameterType.PARAMETER_INTEGER: Kind.INTEGER,
    ParameterType.PARAMETER_DOUBLE: Kind.DOUBLE,
    ParameterType.PARAMETER_STRING: Kind.STRING,
    ParameterType.PARAMETER_DOUBLE_ARRAY: Kind.DOUBLE_ARRAY,
    ParameterType.PARAMETER_STRING_ARRAY: Kind.STRING_ARRAY,
}


def typed_value(name: str, value: Any, kind: int) -> Any:
    """Return ``value`` as a parameter of ``ParameterType`` ``kind`` takes it (5 -> 5.0).

    Checked here, before sending, with the nodes' own rule (:meth:`ParameterSpec.check`), so
    a mistyped value gets the words of ``llrr-simulate`` (``must be a number``) whichever
    node it is sent to. Types our specs do not use pass unchanged.

    :raises ParameterError: if ``value`` cannot be of that type.
    """
    spec_kind = _KINDS.get(kind)
    return value if spec_kind is None else ParameterSpec(name, None, spec_kind).check(value)
