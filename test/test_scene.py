"""The scene description (llrr_sim.scene): frames from the DH chain, shapes, the live view's
decimation and playback on a fake clock. No ROS, no Foxglove."""

from __future__ import annotations

import math

import numpy as np
import pytest

from llrr_sim.control.safety import SafetyEvent
from llrr_sim.scene.leg import (
    BASE,
    FAULT,
    FOOT_MARKER,
    LINK_FRAMES,
    REFERENCE_SUFFIX,
    SKIN,
    Ball,
    Capsule,
    Posture,
    SafetyState,
    build_scene,
    leg_from_values,
)
from llrr_sim.scene.live import NS_PER_S, OUTPUTS, LiveView, Player, safety_from_text
from llrr_sim.scene.run import Run

PATIENT = {'patient.enabled': True, 'patient.height': 1.75}


def planar_chain(lengths, q):
    """The paper's DH chain with alpha = d = offset = 0 written out: joint origins o_1..o_3."""
    angle, point, points = 0.0, np.zeros(3), []
    for length, qi in zip(lengths, q, strict=True):
        angle += qi
        point = point + length * np.array((math.cos(angle), math.sin(angle), 0.0))
        points.append(point)
    return points


class Recorder:
    """A sink that keeps what it was sent."""

    def __init__(self):
        self.sent = []
        self.shown = frozenset()

    def frames(self, frames, stamp_ns):
        self.sent.append(('frames', stamp_ns, frames))

    def entities(self, entities, stamp_ns):
        self.sent.append(('entities', stamp_ns, entities))

    def plots(self, values, stamp_ns):
        self.sent.append(('plots', stamp_ns, values))

    def of(self, kind):
        return [item for item in self.sent if item[0] == kind]

    def subscribed(self):
        return self.shown


def test_live_view_wants_only_the_inputs_a_subscribed_output_shows():
    sink = Recorder()
    view = LiveView(leg_from_values(PATIENT), sink, display_rate=50.0)
    # Written out from what each output draws: currents and voltages have a plot each, the
    # torque its arrows in the entities, the reference a ghost (frames, entities) and the
    # tracking error; the angles plot needs the joint state alone.
    for shown, wanted in (((), ()), (('angles',), ()), (('currents',), ('currents',)),
                          (('voltages', 'angles'), ('voltages',)),
                          (('frames',), ('reference',)),
                          (('tracking_error',), ('reference',)),
                          (('entities',), ('torque', 'reference')),
                          (OUTPUTS, ('currents', 'voltages', 'torque', 'reference'))):
        sink.shown = frozenset(shown)
        assert view.demand() == frozenset(wanted), shown


def test_live_view_forgets_an_input_no_viewer_is_shown_any_more():
    sink = Recorder()
    view = LiveView(leg_from_values(PATIENT), sink, display_rate=50.0)
    sink.shown = frozenset(OUTPUTS)
    view.demand()
    view.state(0, (-1.5, -0.2, 1.6))
    view.currents((1.0, 2.0, 3.0))
    view.voltages((4.0, 5.0, 6.0))
    view.torque((7.0, 0.0, 0.0))
    view.reference((-1.4, -0.2, 1.6))
    sink.shown = frozenset({'angles', 'voltages'})
    view.demand()
    view.tick(0)
    plots = sink.of('plots')[0][2]
    assert plots.currents is None and plots.tracking_error is None  # stale: not sent
    assert plots.voltages == (4.0, 5.0, 6.0)
    assert view.posture().torque is None and view.posture().reference is None


def test_link_frames_are_the_dh_forward_kinematics_with_the_patients_lengths():
    leg = leg_from_values(PATIENT)
    thigh, shank, _ = leg.segments
    q = np.array((-1.2, -0.7, 1.9))
    scene = build_scene(leg, Posture(q))
    expected = planar_chain((thigh.length, shank.length, leg.plant.ankle.length), q)
    for name, point in zip(LINK_FRAMES, expected, strict=True):
        np.testing.assert_allclose(scene.frame(name)[:3, 3], point, atol=1e-12)
    # The frame turns with its link: its x axis along the link.
    angle = q.sum()
    np.testing.assert_allclose(scene.frame(LINK_FRAMES[2])[:3, 0],
                               (math.cos(angle), math.sin(angle), 0.0), atol=1e-12)


def test_segments_lie_along_their_links_and_scale_with_height():
    def thigh_capsule(height):
        leg = leg_from_values({**PATIENT, 'patient.height': height})
        scene = build_scene(leg, Posture(np.array((-1.0, -0.5, 1.5))))
        entity = next(e for e in scene.entities if e.name == 'hip_link')
        body = next(s for s in entity.shapes if isinstance(s, Capsule) and s.colour == SKIN)
        return body, scene

    short, _ = thigh_capsule(1.5)
    tall, scene = thigh_capsule(1.8)
    length = np.linalg.norm(tall.end - tall.start)
    # Lengths from height scale with it (de Leva's fractions): 1.8 / 1.5.
    assert length == pytest.approx(np.linalg.norm(short.end - short.start) * 1.8 / 1.5)
    # In the thigh's frame the hip is at -length along x; the segment ends at the knee.
    np.testing.assert_allclose(tall.start, (-length, 0.0, 0.0), atol=1e-12)
    np.testing.assert_allclose(tall.end, 0.0, atol=1e-12)
    hip = scene.frame(LINK_FRAMES[0]) @ np.append(tall.start, 1.0)
    np.testing.assert_allclose(hip[:3], 0.0, atol=1e-12)


def test_foot_marker_is_at_the_foot_tip_and_a_fault_colours_its_joints_segment():
    leg = leg_from_values(PATIENT)
    q = np.array((-1.4, -0.3, 1.6))
    scene = build_scene(leg, Posture(q, safety=SafetyState('tracking_error', 'knee')))
    marker = [(e, s) for e in scene.entities for s in e.shapes
              if isinstance(s, Ball) and s.colour == FOOT_MARKER]
    assert len(marker) == 1
    entity, ball = marker[0]
    tip = scene.frame(entity.frame) @ np.append(ball.centre, 1.0)
    expected = planar_chain([leg.segments[0].length, leg.segments[1].length,
                             leg.plant.ankle.length], q)[-1]
    np.testing.assert_allclose(tip[:3], expected, atol=1e-12)
    colours = {e.name: s.colour for e in scene.entities for s in e.shapes
               if isinstance(s, Capsule) and e.name.endswith('_link') and s.radius > 0.03}
    assert colours == {'hip_link': SKIN, 'knee_link': FAULT, 'ankle_link': SKIN}
    text = [s.text for e in scene.entities if e.name == 'base' for s in e.shapes
            if hasattr(s, 'text')]
    assert text == ['FAULT: tracking_error (knee)']


def test_reference_adds_a_ghost_leg_in_frames_of_its_own():
    leg = leg_from_values(PATIENT)
    q, reference = np.array((-1.4, -0.3, 1.6)), np.array((-1.0, -0.9, 1.5))
    scene = build_scene(leg, Posture(q, reference=reference))
    ghost = build_scene(leg, Posture(reference))
    for name in LINK_FRAMES:
        np.testing.assert_array_equal(scene.frame(name + REFERENCE_SUFFIX), ghost.frame(name))
    assert {e.frame for e in scene.entities if e.name.endswith(REFERENCE_SUFFIX)} == {
        name + REFERENCE_SUFFIX for name in LINK_FRAMES}


def test_range_arcs_span_the_hard_stops_around_the_parent_frames_origin():
    leg = leg_from_values(PATIENT)
    scene = build_scene(leg, Posture(np.array((-1.4, -0.3, 1.6))))
    hip = next(e for e in scene.entities if e.name == 'hip_range')
    assert hip.frame == BASE
    hard, soft = hip.shapes
    angles = np.arctan2(hard.points[:, 1], hard.points[:, 0])
    assert angles[0] == pytest.approx(leg.plant.hip.position_min)
    assert angles[-1] == pytest.approx(leg.plant.hip.position_max)
    soft_angles = np.arctan2(soft.points[:, 1], soft.points[:, 0])
    assert soft_angles[0] == pytest.approx(leg.plant.hip.position_min + math.radians(5.0))


def test_torque_arrow_turns_with_the_torques_sign():
    leg = leg_from_values(PATIENT)

    def sweep(torque):
        scene = build_scene(leg, Posture(np.array((-1.4, -0.3, 1.6)),
                                         torque=np.array((0.0, torque, 0.0))))
        arrow = next(e for e in scene.entities if e.name == 'knee_torque').shapes[0].points
        first, last = arrow[1] - arrow[0], arrow[-1] - arrow[-2]
        return np.cross(first, last)[2]  # > 0: the arc turns counter-clockwise

    assert sweep(8.0) > 0 > sweep(-8.0)
    scene = build_scene(leg, Posture(np.array((-1.4, -0.3, 1.6)),
                                     torque=np.array((0.01, 0.0, 0.0))))
    assert not [e for e in scene.entities if e.name.endswith('_torque')]


def test_live_view_decimates_a_1khz_source_to_the_display_rate():
    sink = Recorder()
    view = LiveView(leg_from_values(PATIENT), sink, display_rate=60.0)
    for k in range(1000):  # one second of states, each followed by a tick
        now = k * 1_000_000
        view.state(now, np.array((-1.5 + k * 1e-4, -0.2, 1.6)))
        view.tick(now)
    frames = sink.of('frames')
    assert 60 <= len(frames) <= 61
    stamps = [stamp for _, stamp, _ in frames]
    assert np.all(np.diff(stamps) >= view.period_ns - 1_000_000)
    # Each update is the newest state at its tick: the frame of that very state.
    last = frames[-1]
    expected = build_scene(view.leg, Posture(np.array((-1.5 + last[1] / 1e6 * 1e-4, -0.2,
                                                       1.6)))).frames
    for sent, want in zip(last[2], expected, strict=True):
        np.testing.assert_array_equal(sent.matrix, want.matrix)
    # Entities: once at the start, once after the refresh interval (nothing changed).
    assert len(sink.of('entities')) == 1
    assert len(sink.of('plots')) == len(frames)


def test_live_view_sends_entities_again_when_the_leg_or_safety_changes():
    sink = Recorder()
    view = LiveView(leg_from_values(PATIENT), sink, display_rate=50.0)
    view.state(0, np.array((-1.5, -0.2, 1.6)))
    view.tick(0)
    view.tick(view.period_ns)  # nothing new: nothing sent
    assert [kind for kind, *_ in sink.sent] == ['entities', 'frames', 'plots']
    view.safety(SafetyState('speed', 'hip'))
    view.tick(2 * view.period_ns)
    assert [kind for kind, *_ in sink.sent][3:] == ['entities']
    view.set_leg(leg_from_values({**PATIENT, 'patient.height': 1.9}))
    view.tick(3 * view.period_ns)
    assert [kind for kind, *_ in sink.sent][4:] == ['entities', 'frames', 'plots']
    view.tick(3 * view.period_ns + NS_PER_S)  # a viewer that came late gets them again
    assert [kind for kind, *_ in sink.sent][7:] == ['entities']


def test_player_plays_at_its_speed_pauses_and_seeks():
    leg = leg_from_values(PATIENT)
    time = np.linspace(0.0, 2.0, 2001)
    position = np.column_stack((-1.5 + 0.1 * time, -0.2 + 0 * time, 1.6 + 0 * time))
    run = Run(leg, time, position, events=(SafetyEvent(1.0, 'speed', 'hip', 4.0),))
    sink = Recorder()
    view = LiveView(leg, sink, display_rate=10.0)
    player = Player(run, speed=2.0)
    player.tick(0, view)
    player.tick(NS_PER_S // 4, view)  # 0.25 s at 2x
    assert player.time == pytest.approx(0.5)
    assert sink.of('frames')[-1][1] == 500_000_000
    player.pause()
    player.tick(NS_PER_S, view)
    assert player.time == pytest.approx(0.5)
    player.seek(1.5)
    player.tick(NS_PER_S + view.period_ns, view)
    assert sink.of('frames')[-1][1] == 1_500_000_000
    assert view.posture().safety == SafetyState('speed', 'hip')
    player.play()
    player.tick(10 * NS_PER_S, view)
    assert player.ended and player.time == 2.0


def test_safety_text_of_the_controller():
    assert safety_from_text('holding: tracking_error on knee: 0.1047 at t = 2.310 s') == \
        SafetyState('tracking_error', 'knee')
    assert safety_from_text('following') == SafetyState()
    assert safety_from_text('holding: exercise completed') == SafetyState()


def test_the_foxglove_layout_plots_and_shows_what_the_view_sends():
    import json
    from pathlib import Path

    foxglove_sink = pytest.importorskip('llrr_sim.scene.foxglove_sink')
    layout = json.loads((Path(__file__).resolve().parents[1] / 'config' / 'foxglove'
                         / 'llrr.json').read_text(encoding='utf-8'))
    panels = layout['configById']
    plotted = {path['value'] for key, panel in panels.items() if key.startswith('Plot!')
               for path in panel['paths']}
    assert plotted == {f'{topic}.{joint}' for topic in foxglove_sink.PLOT_TOPICS
                       for joint in ('hip', 'knee', 'ankle')}
    assert set(panels['3D!llrr']['topics']) == {foxglove_sink.SCENE_TOPIC,
                                                foxglove_sink.TRANSFORMS_TOPIC}

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node['first']) + leaves(
            node['second'])

    assert sorted(leaves(layout['layout'])) == sorted(panels)


def test_view_warns_only_when_the_host_opens_it_to_the_network():
    from llrr_sim.cli.view import open_to_network

    assert not any(open_to_network(host) for host in ('127.0.0.1', '127.0.1.1', '::1',
                                                       'localhost'))
    assert all(open_to_network(host) for host in ('0.0.0.0', '192.168.1.5', '::',
                                                   'robot.local'))
