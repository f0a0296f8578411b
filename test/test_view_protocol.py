"""``llrr view`` on a running twin, seen by a plain WebSocket client of the Foxglove protocol.

The client speaks the protocol as docs/spec.md of foxglove/ws-protocol gives it: JSON
``advertise`` and ``subscribe``, binary Message Data frames (opcode 0x01, uint32
subscription id, uint64 time, payload). It offers both subprotocol names: foxglove-sdk's
server accepts only ``foxglove.sdk.v1``, the same protocol as ``foxglove.websocket.v1``
under the name Foxglove gave it when the SDK replaced ws-protocol (it refuses the old name
with HTTP 400 "Missing expected sec-websocket-protocol header"). The payloads are the Foxglove
schemas in protobuf, read here by a wire-format reader of a dozen lines (field numbers of
foxglove-sdk's schemas/proto/foxglove/*.proto). The plant is paused and driven by ``~/step``,
so the joint states are known; the forward kinematics are Pinocchio's, of the URDF the plant
publishes on ``robot_description``.
"""

from __future__ import annotations

import contextlib
import json
import queue
import re
import struct
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
from rosharness import CONFIG, Harness, fresh_domain, node_process, script

pytestmark = pytest.mark.ros
pin = pytest.importorskip('pinocchio')
websockets_sync = pytest.importorskip('websockets.sync.client')

NAMESPACE = '/viewt'
SUBPROTOCOL = 'foxglove.sdk.v1'
OLD_SUBPROTOCOL = 'foxglove.websocket.v1'
LINK_FRAMES = ('hip_dh', 'knee_dh', 'ankle_dh')
#: The URDF frame at the distal end of each link: the next joint, then the foot tip.
URDF_FRAMES = ('knee', 'ankle', 'foot_tip')


def fields(data: bytes):
    """Yield ``(number, value)`` of a protobuf message: varints, doubles, length-delimited."""
    i = 0

    def varint():
        nonlocal i
        shift = result = 0
        while True:
            byte = data[i]
            i += 1
            result |= (byte & 0x7F) << shift
            shift += 7
            if not byte & 0x80:
                return result

    while i < len(data):
        key = varint()
        number, wire = key >> 3, key & 7
        if wire == 0:
            yield number, varint()
        elif wire == 1:
            yield number, struct.unpack_from('<d', data, i)[0]
            i += 8
        elif wire == 2:
            size = varint()
            yield number, data[i:i + size]
            i += size
        elif wire == 5:
            yield number, struct.unpack_from('<f', data, i)[0]
            i += 4
        else:
            raise ValueError(f'wire type {wire}')


def vector(data: bytes) -> np.ndarray:
    """foxglove.Vector3 (x = 1, y = 2, z = 3; proto3 leaves zeros out)."""
    values = dict(fields(data))
    return np.array([values.get(k, 0.0) for k in (1, 2, 3)])


def rotation(data: bytes) -> np.ndarray:
    """foxglove.Quaternion (x, y, z, w = 1..4) as a rotation matrix."""
    values = dict(fields(data))
    x, y, z, w = (values.get(k, 0.0) for k in (1, 2, 3, 4))
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def frame_transforms(payload: bytes) -> tuple[int, dict[str, tuple[str, np.ndarray]]]:
    """foxglove.FrameTransforms: transforms = 1; FrameTransform: timestamp 1 (sec 1, nsec 2),
    parent 2, child 3, translation 4, rotation 5. Returns (stamp ns, child -> (parent, 4x4))."""
    stamp, frames = None, {}
    for number, transform in fields(payload):
        assert number == 1
        values = {}
        for key, value in fields(transform):
            values[key] = value
        time_fields = dict(fields(values.get(1, b'')))
        stamp = time_fields.get(1, 0) * 1_000_000_000 + time_fields.get(2, 0)
        matrix = np.eye(4)
        matrix[:3, :3] = rotation(values.get(5, b''))
        matrix[:3, 3] = vector(values.get(4, b''))
        frames[values[3].decode()] = (values[2].decode(), matrix)
    return stamp, frames


def scene_cylinders(payload: bytes) -> dict[str, list[float]]:
    """foxglove.SceneUpdate: entities = 2; SceneEntity: id 3, cylinders 10; Cylinder size 2.
    Returns entity id -> the lengths (size.z) of its cylinders."""
    entities = {}
    for number, entity in fields(payload):
        if number != 2:
            continue
        name, lengths = '', []
        for key, value in fields(entity):
            if key == 3:
                name = value.decode()
            elif key == 10:
                lengths.append(vector(dict(fields(value)).get(2, b''))[2])
        entities[name] = lengths
    return entities


class FoxgloveClient:
    """Subscribes to topics by name on a connection, queues ``(topic, payload)`` from a thread."""

    def __init__(self, socket, topics: tuple[str, ...]) -> None:
        self.socket = socket
        assert socket.subprotocol == SUBPROTOCOL
        self.messages: queue.Queue = queue.Queue()
        self.server_info = None
        channels = {}
        deadline = time.monotonic() + 30
        while not set(topics) <= set(channels) and time.monotonic() < deadline:
            message = json.loads(self.socket.recv(timeout=30))
            if message['op'] == 'serverInfo':
                self.server_info = message
            elif message['op'] == 'advertise':
                for channel in message['channels']:
                    channels[channel['topic']] = channel
        assert set(topics) <= set(channels), f'advertised: {sorted(channels)}'
        self.channels = channels
        self.by_subscription: dict[int, str] = {}
        self.subscribe(topics)
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def subscribe(self, topics: tuple[str, ...]) -> None:
        """Subscribe to ``topics`` (advertised ones), a new subscription id each."""
        first = len(self.by_subscription)
        new = {first + k: topic for k, topic in enumerate(topics)}
        self.by_subscription.update(new)
        self.socket.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': k, 'channelId': self.channels[topic]['id']} for k, topic in new.items()]}))

    def unsubscribe(self, topic: str) -> None:
        """End every subscription to ``topic``."""
        ids = [k for k, subscribed in self.by_subscription.items() if subscribed == topic]
        self.socket.send(json.dumps({'op': 'unsubscribe', 'subscriptionIds': ids}))

    def _read(self) -> None:
        try:
            for frame in self.socket:
                if isinstance(frame, bytes) and frame[0] == 0x01:
                    subscription, _log_time = struct.unpack_from('<IQ', frame, 1)
                    self.messages.put((self.by_subscription[subscription], frame[13:]))
        except Exception:  # the connection closes at the end of the test
            pass

    def wait_for(self, predicate, timeout: float = 60.0):
        """Return the first queued ``(topic, payload)`` for which ``predicate`` holds."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                item = self.messages.get(timeout=0.5)
            except queue.Empty:
                continue
            found = predicate(*item)
            if found:
                return found
        raise TimeoutError('no such message')



@contextlib.contextmanager
def paused_twin_with_view(tmp_path) -> Iterator[tuple[Harness, str]]:
    """A paused plant with the median patient (the test steps it), ``llrr view`` on it and
    the test's harness; yields the harness and the view's ``ws://`` address."""
    domain = fresh_domain()
    plant_argv = [script('llrr-plant'), '--ros-args', '-r', f'__ns:={NAMESPACE}',
                  '--params-file', str(CONFIG / 'llrr.yaml'),
                  '--params-file', str(CONFIG / 'patient_median.yaml'),
                  '-p', 'start_paused:=true']
    view_log = tmp_path / 'view.log'
    with node_process(plant_argv, domain, log=tmp_path / 'plant.log'), \
            node_process([script('llrr'), 'view', '-n', NAMESPACE, '--port', '0'], domain,
                         log=view_log) as view, Harness(domain) as harness:
        def url():
            assert view.poll() is None, view_log.read_text()
            found = re.search(r'ws://[\d.]+:(\d+)', view_log.read_text())
            return found and f'ws://127.0.0.1:{found[1]}'

        yield harness, harness.spin_until(url, timeout=120)


def link_ends(urdf: str, q: np.ndarray) -> dict[str, np.ndarray]:
    """Pinocchio's forward kinematics of the URDF: each link's distal end in base_link."""
    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return {name: data.oMf[model.getFrameId(name)].translation.copy()
            for name in URDF_FRAMES}


def test_link_frames_follow_the_forward_kinematics_and_a_height_change(tmp_path):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from llrr_msgs_py.qos import DESCRIPTION_QOS, STATE_QOS
    from llrr_sim.client import PlantClient

    with paused_twin_with_view(tmp_path) as (harness, address):
        states: dict[int, np.ndarray] = {}
        descriptions: list[str] = []
        harness.node.create_subscription(
            JointState, f'{NAMESPACE}/joint_states',
            lambda msg: states.__setitem__(msg.header.stamp.sec * 1_000_000_000
                                           + msg.header.stamp.nanosec, np.array(msg.position)),
            STATE_QOS)
        harness.node.create_subscription(
            String, f'{NAMESPACE}/robot_description',
            lambda msg: descriptions.append(msg.data), DESCRIPTION_QOS)
        plant = PlantClient(harness.node, harness.executor, namespace=NAMESPACE, timeout=60.0)
        with websockets_sync.connect(address, subprotocols=[SUBPROTOCOL, OLD_SUBPROTOCOL],
                                     max_size=None, open_timeout=30) as socket:
            client = FoxgloveClient(socket, ('/llrr/transforms', '/llrr/scene'))
            # Move every joint: voltages held while paused, then 400 integration steps.
            plant.publish_voltages({'hip': 12.0, 'knee': -9.0, 'ankle': 6.0})
            plant.wait_for_delivery()
            plant.step(400)
            harness.spin_until(lambda: descriptions, timeout=30)
            newest = max(states)
            q = states[newest]
            assert np.ptp(q - np.array((-np.pi / 2, 0.0, np.pi / 2))) > 0.01  # it moved

            def stepped(topic, payload):
                if topic != '/llrr/transforms':
                    return None
                stamp, frames = frame_transforms(payload)
                return frames if stamp == newest else None

            frames = client.wait_for(stepped)
            world_from_base = frames['paper_base'][1]
            assert frames['paper_base'][0] == 'world'
            expected = link_ends(descriptions[-1], q)
            for link, end in zip(LINK_FRAMES, URDF_FRAMES, strict=True):
                parent, matrix = frames[link]
                assert parent == 'paper_base'
                translation = (world_from_base @ matrix)[:3, 3]
                np.testing.assert_allclose(translation, expected[end], rtol=0, atol=1e-9)

            def thigh_length(topic, payload):
                if topic != '/llrr/scene':
                    return None
                lengths = scene_cylinders(payload).get('hip_link')
                return lengths and max(lengths)  # the thigh, beside the thinner robot link

            before = client.wait_for(thigh_length)
            plant.set_parameters({'patient.height': 1.95})
            after = client.wait_for(lambda topic, payload: (
                (length := thigh_length(topic, payload)) and abs(length - before) > 1e-9
                and length))
            # The segment lengths follow the height (de Leva's fractions): 1.95 / 1.75.
            assert after == pytest.approx(before * 1.95 / 1.75, rel=1e-12)
            harness.spin_until(lambda: len(descriptions) > 1, timeout=30)
            taller = link_ends(descriptions[-1], q)

            def refreshed(topic, payload):
                if topic != '/llrr/transforms':
                    return None
                _, frames = frame_transforms(payload)
                knee = (frames['paper_base'][1] @ frames['hip_dh'][1])[:3, 3]
                return frames if np.allclose(knee, taller['knee'], atol=1e-9) else None

            frames = client.wait_for(refreshed)
            for link, end in zip(LINK_FRAMES, URDF_FRAMES, strict=True):
                translation = (frames['paper_base'][1] @ frames[link][1])[:3, 3]
                np.testing.assert_allclose(translation, taller[end], rtol=0, atol=1e-9)


def test_currents_flow_once_a_viewer_plots_them_and_only_then_is_motor_states_read(tmp_path):
    """The view subscribes ``motor_states`` (and ``telemetry``) only while a viewer is
    subscribed to a channel showing them; the currents plot then carries the plant's
    currents, exactly as its ``motor_states`` had them."""
    from sensor_msgs.msg import JointState

    from llrr_msgs_py.qos import STATE_QOS
    from llrr_sim.client import PlantClient

    with paused_twin_with_view(tmp_path) as (harness, address):
        currents: set[tuple[float, ...]] = set()  # every motor state's efforts (A)
        harness.node.create_subscription(
            JointState, f'{NAMESPACE}/motor_states',
            lambda msg: currents.add(tuple(msg.effort)), STATE_QOS)
        plant = PlantClient(harness.node, harness.executor, namespace=NAMESPACE, timeout=60.0)

        def view_reads(topic: str) -> bool:
            return any(info.node_name == 'llrr_view' for info in
                       harness.node.get_subscriptions_info_by_topic(f'{NAMESPACE}/{topic}'))
        with websockets_sync.connect(address, subprotocols=[SUBPROTOCOL],
                                     max_size=None, open_timeout=30) as socket:
            client = FoxgloveClient(socket, ('/llrr/angles',))

            def plotted(topic: str, accept=lambda values: True) -> None:
                """Step the plant until the view has sent ``topic`` with accepted values.

                Each check comes after the harness spun: the view may send a state
                before the harness has taken it in.
                """
                sent: list[tuple[float, ...]] = []

                def found() -> bool:
                    if any(map(accept, sent)):
                        return True
                    # Voltages before each step: the plant holds a command only so long.
                    plant.publish_voltages({'hip': 12.0, 'knee': -9.0, 'ankle': 6.0})
                    plant.wait_for_delivery()
                    plant.step(400)
                    try:
                        sent.append(client.wait_for(lambda t, payload: t == topic and tuple(
                            json.loads(payload).values()), timeout=2.0))
                    except TimeoutError:
                        pass
                    return False
                harness.spin_until(found, timeout=90)

            plotted('/llrr/angles')  # the view is live and ticking, a viewer connected
            # Its last service is in the graph, so all it subscribed at start is too.
            harness.spin_until(lambda: any(
                name == 'llrr_view' and f'{NAMESPACE}/llrr_view/set_parameters' in {
                    n for n, _ in harness.node.get_service_names_and_types_by_node(
                        name, namespace)}
                for name, namespace in harness.node.get_node_names_and_namespaces()),
                timeout=30)
            assert view_reads('joint_states')
            assert not view_reads('motor_states') and not view_reads('telemetry')

            client.subscribe(('/llrr/currents',))
            harness.spin_until(lambda: view_reads('motor_states'), timeout=30)
            assert not view_reads('telemetry')
            # Voltages on every joint: currents, not the zeros of the start.
            plotted('/llrr/currents',
                    lambda values: values in currents and max(map(abs, values)) > 0.01)

            client.unsubscribe('/llrr/currents')
            harness.spin_until(lambda: not view_reads('motor_states'), timeout=30)
