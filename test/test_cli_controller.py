"""``llrr controller``, ``llrr call``, ``llrr echo`` of any topic and ``llrr diagnostics``.

The twin stays paused and the controller's sensor timeout is long, so the controller holds
without a stale-state fault whatever the machine's load: every answer below is the
controller's own, not a race with its safety monitor.
"""

from __future__ import annotations

import re

import pytest
from rosharness import CONFIG, fresh_domain, held_domain, node_process, ros_args, script
from test_cli import llrr

from llrr_sim.cli.watch import DiagnosticsView, flow

FILES = (CONFIG / 'llrr.yaml', CONFIG / 'cpm_knee.yaml')
HOLDING_SENSOR_TIMEOUT = 1000.0  # s: a paused twin's repeated state never turns stale


def _ros_args(*pairs):
    return ros_args(FILES, pairs)


@pytest.fixture(scope='module')
def controlled(tmp_path_factory):
    logs = tmp_path_factory.mktemp('controller')
    plant = [script('llrr-plant'), *_ros_args(('start_paused', True))]
    controller = [script('llrr-controller'),
                  *_ros_args(('safety.sensor_timeout', HOLDING_SENSOR_TIMEOUT))]
    with held_domain() as domain, node_process(plant, domain, log=logs / 'plant.log'), \
            node_process(controller, domain, log=logs / 'controller.log'):
        for _ in range(30):  # until the controller has measured the twin
            status = llrr(domain, 'controller', 'status')
            if status.returncode == 0 and 'waiting' not in status.stdout:
                break
        yield domain


pytestmark = pytest.mark.ros


def test_controller_verbs_answer_with_the_controllers_words(controlled):
    status = llrr(controlled, 'controller', 'status')
    assert status.returncode == 0 and status.stdout.strip() == 'llrr_controller: holding'
    reset = llrr(controlled, 'controller', 'reset-fault')  # its refusal: a failure (1)
    assert reset.returncode == 1 and reset.stderr.strip() == (
        'llrr controller: error: llrr_controller refused reset_fault: no fault to reset')
    moved = llrr(controlled, 'controller', 'move', 'knee=-60', '--time', '1.5')
    assert moved.returncode == 0, moved.stderr
    assert moved.stdout.strip() == 'llrr_controller: following a trajectory of 1 points, 1.5 s'
    refused = llrr(controlled, 'controller', 'move', 'knee=-200')
    assert refused.returncode == 1
    assert refused.stderr.startswith('llrr controller: error: llrr_controller refused the '
                                     'motion: ') and 'soft range' in refused.stderr
    started = llrr(controlled, 'controller', 'start')
    assert started.returncode == 0 and started.stdout.startswith('exercise started: 3 '
                                                                 'repetitions')
    assert llrr(controlled, 'controller', 'stop').stdout.strip() == 'stopping'
    bad = llrr(controlled, 'controller', 'move', 'elbow=3')
    assert bad.returncode == 2 and bad.stderr.count('\n') == 1 and 'elbow=3' in bad.stderr


def test_call_reaches_any_trigger_service_and_names_near_ones(controlled):
    called = llrr(controlled, 'call', '/llrr_controller/stop')
    assert called.returncode == 0 and called.stdout.strip() == 'stopping'
    typo = llrr(controlled, 'call', '/llrr_controller/strat')
    assert typo.returncode == 1 and typo.stderr.strip() == (
        'llrr call: error: service /llrr_controller/strat: /llrr_controller has no such '
        'service (did you mean /llrr_controller/start, /llrr_controller/stop, '
        '/llrr_controller/set_parameters?)')
    other = llrr(controlled, 'call', 'llrr_plant/get_parameters')  # relative: namespace /
    assert other.returncode == 1 and other.stderr.strip() == (
        'llrr call: error: service /llrr_plant/get_parameters: it is a '
        'rcl_interfaces/srv/GetParameters, not a std_srvs/srv/Trigger')
    absent = llrr(fresh_domain(), '--timeout', '1', 'controller', 'start')
    assert absent.returncode == 1 and absent.stderr.strip() == (
        'llrr controller: error: timed out waiting for service /llrr_controller/start '
        '(is llrr_controller running on this ROS_DOMAIN_ID?)')


def test_echo_takes_any_topic_with_its_type_from_the_graph(controlled):
    safety = llrr(controlled, 'echo', '/llrr_controller/safety', '--count', '1')
    assert safety.returncode == 0
    assert re.fullmatch(r"\{data: '(holding|tracking)'\}", safety.stdout.strip())  # a String
    urdf = llrr(controlled, 'echo', 'robot_description', '--count', '1')  # relative: in -n
    assert urdf.returncode == 0 and urdf.stdout.startswith("{data: '<?xml")
    assert urdf.stdout.count('\n') == 1  # one line, however long
    # A new process needs seconds of discovery to see the graph's topics at load: the
    # near names come from what it has seen when the timeout ends (docs/bags.md).
    typo = llrr(controlled, '--timeout', '6', 'echo', '/jont_states')
    assert typo.returncode == 1 and typo.stderr.strip().endswith(
        'topic /jont_states in the ROS graph (did you mean /joint_states, /motor_states, '
        '/joint_trajectory?)')


def test_diagnostics_shows_each_status_once_with_its_level(controlled):
    shown = llrr(controlled, 'diagnostics', '--count', '5')
    assert shown.returncode == 0, shown.stderr
    lines = shown.stdout.splitlines()
    assert all(re.match(r'(OK|WARN|ERROR|STALE) +llrr_', line) for line in lines), lines
    # The plant's four statuses and the controller's one, each once: none changes here.
    for name in ('llrr_controller: safety', 'llrr_plant: limits', 'llrr_plant: watchdog',
                 'llrr_plant: real-time factor', 'llrr_plant: saturation'):
        assert sum(line.split(None, 1)[1].startswith(f'{name}: ') for line in lines) == 1


def test_the_diagnostics_view_prints_a_status_only_when_it_changes():
    view = DiagnosticsView()
    assert view.update([('plant: watchdog', 0, 'all joints commanded'),
                        ('plant: limits', 1, 'at a stop: knee')]) == [
        'OK    plant: watchdog: all joints commanded', 'WARN  plant: limits: at a stop: knee']
    assert view.update([('plant: watchdog', 0, 'all joints commanded'),
                        ('plant: limits', 1, 'at a stop: knee')]) == []
    assert view.update([('plant: limits', 0, 'none'), ('plant: watchdog', 1, 'no command')]) \
        == ['OK    plant: limits: none', 'WARN  plant: watchdog: no command']
    assert view.update([('plant: limits', 2, 'none')]) == ['ERROR plant: limits: none']


def test_flow_prints_any_message_on_one_line():
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    from std_msgs.msg import Float64MultiArray

    status = DiagnosticStatus(level=DiagnosticStatus.WARN, name='n', message="it's",
                              values=[KeyValue(key='k', value='v')])
    assert flow(status) == ("{level: 1, name: 'n', message: \"it's\", hardware_id: '', "
                            "values: [{key: 'k', value: 'v'}]}")
    array = flow(Float64MultiArray(data=[0.1 * k for k in range(20)]))
    assert array.endswith('data: [0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1, 1.1, '
                          '... (20 items)]}')
