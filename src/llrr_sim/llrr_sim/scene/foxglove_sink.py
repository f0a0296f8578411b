"""The scene description as Foxglove messages, served over the Foxglove WebSocket protocol.

Needs the ``view`` extra (``foxglove-sdk``). :class:`FoxgloveSink` is a
:class:`~llrr_sim.scene.live.Sink`: frames go out as ``foxglove.FrameTransforms`` on
:data:`TRANSFORMS_TOPIC` (each link's frame relative to ``paper_base``, and ``paper_base``
in ``world``), entities as ``foxglove.SceneUpdate`` on :data:`SCENE_TOPIC` (capsules as
cylinders with spheres at their ends, lines, spheres, billboard texts), the plot values as
JSON on :data:`PLOT_TOPICS`. Nothing here knows ROS.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Final

import foxglove
import numpy as np
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from foxglove.messages import (
    Color,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector3,
)
from foxglove.websocket import (
    Capability,
    ChannelView,
    Client,
    PlaybackCommand,
    PlaybackControlRequest,
    PlaybackState,
    PlaybackStatus,
    WebSocketServer,
)

from llrr_sim.scene.leg import (
    RGBA,
    Ball,
    Capsule,
    Entity,
    FloatArray,
    Frame,
    Label,
    Polyline,
    Values,
)
from llrr_sim.scene.live import NS_PER_S, Player, PlotValues

TRANSFORMS_TOPIC: Final = '/llrr/transforms'
SCENE_TOPIC: Final = '/llrr/scene'
#: Plot channel -> its unit, one number per joint (hip, knee, ankle).
PLOT_TOPICS: Final = {'/llrr/angles': 'deg', '/llrr/voltages': 'V', '/llrr/currents': 'A',
                      '/llrr/tracking_error': 'deg'}
#: Each channel's output, by its name in live.OUTPUTS (a plot's: its topic's last part).
OUTPUT_OF: Final = {TRANSFORMS_TOPIC: 'frames', SCENE_TOPIC: 'entities',
                    **{topic: topic.rsplit('/', 1)[1] for topic in PLOT_TOPICS}}
DEFAULT_HOST: Final = '127.0.0.1'
DEFAULT_PORT: Final = 8765
_JOINT_SCHEMA: Final = {'type': 'object', 'properties': {
    joint: {'type': 'number'} for joint in ('hip', 'knee', 'ankle')}}


def quaternion(rotation: FloatArray) -> tuple[float, float, float, float]:
    """Return the unit quaternion ``(x, y, z, w)`` of a rotation matrix (3, 3)."""
    return _quaternion(np.asarray(rotation, dtype=float).tolist())


def _quaternion(m: list[list[float]]) -> tuple[float, float, float, float]:
    """Return :func:`quaternion` of the rows ``m`` (only the upper-left 3 x 3 is read).

    On Python floats: reading single elements of an array cost more than the arithmetic,
    and the live view computes this for every frame of every update.
    """
    trace = m[0][0] + m[1][1] + m[2][2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        return ((m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s,
                0.25 * s)
    i = max(range(3), key=lambda k: m[k][k])
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * math.sqrt(1.0 + m[i][i] - m[j][j] - m[k][k])
    q = [0.0, 0.0, 0.0, 0.0]
    q[i] = 0.25 * s
    q[j] = (m[j][i] + m[i][j]) / s
    q[k] = (m[k][i] + m[i][k]) / s
    q[3] = (m[k][j] - m[j][k]) / s
    return q[0], q[1], q[2], q[3]


def _vector(v: FloatArray) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _pose(position: FloatArray, rotation: FloatArray | None = None) -> Pose:
    x, y, z, w = quaternion(np.eye(3) if rotation is None else rotation)
    return Pose(position=_vector(position), orientation=Quaternion(x=x, y=y, z=z, w=w))


def _color(rgba: RGBA) -> Color:
    return Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def frame_transforms(frames: tuple[Frame, ...], stamp_ns: int) -> FrameTransforms:
    """Return the frames as one ``FrameTransforms`` message stamped ``stamp_ns``."""
    stamp = Timestamp(stamp_ns // NS_PER_S, stamp_ns % NS_PER_S)
    transforms = []
    for frame in frames:
        rows = frame.matrix.tolist()  # one conversion; the elements are read as floats
        x, y, z, w = _quaternion(rows)
        transforms.append(FrameTransform(
            timestamp=stamp, parent_frame_id=frame.parent, child_frame_id=frame.name,
            translation=Vector3(x=rows[0][3], y=rows[1][3], z=rows[2][3]),
            rotation=Quaternion(x=x, y=y, z=z, w=w)))
    return FrameTransforms(transforms=transforms)


def _cylinder(shape: Capsule) -> CylinderPrimitive:
    """Return a capsule's body: a cylinder (z along its axis) between the end centres."""
    axis = shape.end - shape.start
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 0 else np.array((0.0, 0.0, 1.0))
    helper = np.array((1.0, 0.0, 0.0)) if abs(z[0]) < 0.9 else np.array((0.0, 1.0, 0.0))
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    rotation = np.column_stack((x, np.cross(z, x), z))
    diameter = 2.0 * shape.radius
    return CylinderPrimitive(pose=_pose(0.5 * (shape.start + shape.end), rotation),
                             size=Vector3(x=diameter, y=diameter, z=length),
                             bottom_scale=1.0, top_scale=1.0, color=_color(shape.colour))


def _sphere(centre: FloatArray, radius: float, colour: RGBA) -> SpherePrimitive:
    diameter = 2.0 * radius
    return SpherePrimitive(pose=_pose(centre), size=Vector3(x=diameter, y=diameter, z=diameter),
                           color=_color(colour))


def scene_update(entities: tuple[Entity, ...]) -> SceneUpdate:
    """Return the entities as one ``SceneUpdate`` replacing every earlier one."""
    messages = []
    for entity in entities:
        cylinders, spheres, lines, texts = [], [], [], []
        for shape in entity.shapes:
            if isinstance(shape, Capsule):
                cylinders.append(_cylinder(shape))
                spheres += [_sphere(end, shape.radius, shape.colour)
                            for end in (shape.start, shape.end)]
            elif isinstance(shape, Ball):
                spheres.append(_sphere(shape.centre, shape.radius, shape.colour))
            elif isinstance(shape, Polyline):
                lines.append(LinePrimitive(
                    thickness=shape.width, color=_color(shape.colour),
                    points=[Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                            for p in shape.points]))
            elif isinstance(shape, Label):
                texts.append(TextPrimitive(pose=_pose(shape.position), billboard=True,
                                           font_size=shape.size, color=_color(shape.colour),
                                           text=shape.text))
        messages.append(SceneEntity(frame_id=entity.frame, id=entity.name, cylinders=cylinders,
                                    spheres=spheres, lines=lines, texts=texts))
    return SceneUpdate(deletions=[SceneEntityDeletion(type=SceneEntityDeletionType.All)],
                       entities=messages)


def joints_json(values: Values) -> str:
    """Return a plot message, ``{"hip": .., "knee": .., "ankle": ..}`` (NaN as ``null``).

    Formatted directly from Python floats: at 60 Hz on four channels, ``json.dumps`` of a
    dict was a tenth of the view's own time, and a check per value much of the rest.
    """
    numbers = [float(value) for value in values[:3]]
    if math.isfinite(sum(numbers)):  # one check: a NaN or an infinity would make it so
        hip, knee, ankle = map(repr, numbers)
    else:
        hip, knee, ankle = (repr(v) if math.isfinite(v) else 'null' for v in numbers)
    return f'{{"hip": {hip}, "knee": {knee}, "ankle": {ankle}}}'


class FoxgloveSink:
    """A Foxglove WebSocket server on ``host``:``port`` and the view's channels.

    ``playback`` (a :class:`Player` of a recorded run) gives viewers a time slider:
    their play, pause, speed and seek requests go to it.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 playback: Player | None = None) -> None:
        """Start the server and open the channels.

        :raises RuntimeError: if the server cannot listen there (port taken).
        """
        self._player = playback
        self._listener = _Listener(playback, self._state)
        options: dict[str, object] = {'server_listener': self._listener}
        if playback is not None:
            run = playback.run
            options['playback_time_range'] = (
                round(run.start * NS_PER_S), round((run.start + run.duration) * NS_PER_S))
            options['capabilities'] = [Capability.PlaybackControl, Capability.Time]
        self.server: WebSocketServer = foxglove.start_server(
            name='llrr view', host=host, port=port, **options)  # type: ignore[arg-type]
        self._transforms = FrameTransformsChannel(TRANSFORMS_TOPIC)
        self._scene = SceneUpdateChannel(SCENE_TOPIC)
        self._plots = {topic: foxglove.Channel(topic, schema=_JOINT_SCHEMA)
                       for topic in PLOT_TOPICS}

    @property
    def port(self) -> int:
        """The port it listens on (the one asked for, or the system's choice for 0)."""
        return self.server.port

    def frames(self, frames: tuple[Frame, ...], stamp_ns: int) -> None:
        """Send the frame transforms (and, when playing a run, the playback time)."""
        if self._transforms.has_sinks():  # no viewer subscribed: no message built
            self._transforms.log(frame_transforms(frames, stamp_ns), log_time=stamp_ns)
        if self._player is not None:
            self.server.broadcast_time(stamp_ns)

    def entities(self, entities: tuple[Entity, ...], stamp_ns: int) -> None:
        """Send the scene's entities."""
        self._scene.log(scene_update(entities), log_time=stamp_ns)

    def plots(self, values: PlotValues, stamp_ns: int) -> None:
        """Send the known plot values, one JSON message per channel."""
        for topic, data in zip(PLOT_TOPICS, (values.angles, values.voltages, values.currents,
                                             values.tracking_error), strict=True):
            channel = self._plots[topic]
            if data is not None and channel.has_sinks():
                channel.log(joints_json(data), log_time=stamp_ns)

    def subscribed(self) -> frozenset[str]:
        """Return the outputs whose channel some viewer is subscribed to.

        The same object until a viewer subscribes or unsubscribes (kept by the server's
        callbacks, so asking it at every update costs nothing).
        """
        return self._listener.subscribed

    def _state(self, request_id: str | None, did_seek: bool) -> PlaybackState:
        player = self._player
        assert player is not None  # only the playback listener asks
        status = (PlaybackStatus.Ended if player.ended and not player.loop else
                  PlaybackStatus.Playing if player.playing else PlaybackStatus.Paused)
        return PlaybackState(status=status, current_time=round(player.time * NS_PER_S),
                             playback_speed=player.speed, did_seek=did_seek,
                             request_id=request_id)

    def stop(self) -> None:
        """Stop the server (viewers are disconnected)."""
        self.server.stop()


class _Listener:
    """The server's callbacks (from its own threads): which channels viewers subscribe to.

    When a run is played, also the viewer's playback controls, applied to the player (a
    time slider in Foxglove).
    """

    def __init__(self, player: Player | None,
                 state: Callable[[str | None, bool], PlaybackState]) -> None:
        self._player, self._state = player, state
        self._lock = threading.Lock()
        self._viewers: dict[str, set[int]] = {}  # topic -> ids of the clients subscribed
        #: The outputs of the channels some viewer is subscribed to.
        self.subscribed: frozenset[str] = frozenset()

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        with self._lock:
            self._viewers.setdefault(channel.topic, set()).add(client.id)
            self._update()

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        with self._lock:
            viewers = self._viewers.get(channel.topic, set())
            viewers.discard(client.id)
            if not viewers:
                self._viewers.pop(channel.topic, None)
            self._update()

    def _update(self) -> None:
        self.subscribed = frozenset(OUTPUT_OF[topic] for topic in self._viewers
                                    if topic in OUTPUT_OF)

    def on_playback_control_request(self, request: PlaybackControlRequest
                                    ) -> PlaybackState | None:
        player = self._player
        if player is None:  # nothing played: the server does not offer the capability
            return None
        if request.seek_time is not None:
            player.seek(request.seek_time / NS_PER_S)
        if request.playback_speed > 0:
            player.speed = request.playback_speed
        if request.playback_command == PlaybackCommand.Play:
            player.play()
        else:
            player.pause()
        return self._state(request.request_id, request.seek_time is not None)
