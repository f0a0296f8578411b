"""The Foxglove messages' numbers (llrr_sim.scene.foxglove_sink), without ROS: quaternions
against the rotation matrices they came from, plot messages against json; and which outputs
the server says a plain WebSocket client subscribed to."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

pytest.importorskip('foxglove')
from llrr_sim.scene.foxglove_sink import FoxgloveSink, joints_json, quaternion  # noqa: E402
from llrr_sim.scene.live import OUTPUTS  # noqa: E402


def rotation_of(x, y, z, w):
    """The rotation matrix of a unit quaternion (the textbook formula, not the inverse)."""
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def axis_angle(axis, angle):
    """Rodrigues' formula: the rotation by ``angle`` about the unit ``axis``."""
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * cross + (1 - math.cos(angle)) * cross @ cross


@pytest.mark.parametrize('axis, angle', [
    ((0, 0, 1), 0.3),        # trace > 0
    ((1, 0, 0), 3.0),        # near a half turn: the largest diagonal element is x's
    ((0, 1, 0), -2.9),       # ... y's
    ((0, 0, 1), math.pi),    # ... z's
    ((1, 2, -3), 2.5),
])
def test_quaternion_turns_back_into_its_rotation(axis, angle):
    matrix = axis_angle(axis, angle)
    q = quaternion(matrix)
    assert math.isclose(sum(v * v for v in q), 1.0, rel_tol=1e-12)
    np.testing.assert_allclose(rotation_of(*q), matrix, atol=1e-12)
    assert all(type(v) is float for v in q)


@pytest.mark.parametrize('values', [(0.1, -2.5e-7, 1e300), np.array([1 / 3, 0.0, -7.25])])
def test_plot_message_is_json_of_the_values(values):
    assert json.loads(joints_json(values)) == dict(
        zip(('hip', 'knee', 'ankle'), (float(v) for v in values), strict=True))


def test_plot_message_writes_non_finite_values_as_null():
    for values in ((math.nan, 1.0, 2.0), (1.0, math.inf, -math.inf), (1e308, 1e308, 0.5)):
        expected = [v if math.isfinite(v) else None for v in values]
        assert list(json.loads(joints_json(values)).values()) == expected


def wait_until(predicate, timeout=30.0):
    """Poll ``predicate`` until it holds (the server handles a client's ops on its own
    threads); fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, 'never held'
        time.sleep(0.01)


def test_sink_tells_which_outputs_viewers_are_subscribed_to():
    connect = pytest.importorskip('websockets.sync.client').connect
    sink = FoxgloveSink(port=0)
    try:
        assert sink.subscribed() == frozenset()
        with connect(f'ws://127.0.0.1:{sink.port}', subprotocols=['foxglove.sdk.v1']) as socket:
            channels: dict[str, int] = {}
            while len(channels) < len(OUTPUTS):
                message = json.loads(socket.recv(timeout=30))
                if message['op'] == 'advertise':
                    channels.update({c['topic']: c['id'] for c in message['channels']})
            # The outputs by the channels that carry them (docs/view.md, Channels).
            output_of = {'/llrr/transforms': 'frames', '/llrr/scene': 'entities',
                         '/llrr/angles': 'angles', '/llrr/voltages': 'voltages',
                         '/llrr/currents': 'currents',
                         '/llrr/tracking_error': 'tracking_error'}
            assert set(channels) == set(output_of)

            def subscribe(topics, first_id):
                socket.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                    {'id': first_id + k, 'channelId': channels[topic]}
                    for k, topic in enumerate(topics)]}))

            subscribe(['/llrr/currents'], 0)
            wait_until(lambda: sink.subscribed() == {'currents'})
            others = [topic for topic in output_of if topic != '/llrr/currents']
            subscribe(others, 1)
            wait_until(lambda: sink.subscribed() == set(output_of.values()))
            assert sink.subscribed() == set(OUTPUTS)
            socket.send(json.dumps({'op': 'unsubscribe', 'subscriptionIds': [0]}))
            wait_until(lambda: sink.subscribed() == set(OUTPUTS) - {'currents'})
        wait_until(lambda: sink.subscribed() == frozenset())  # the viewer went
    finally:
        sink.stop()
