"""``llrr fleet``: twins in their own namespaces with their own params, stopped by Ctrl-C."""

from __future__ import annotations

import signal
import subprocess

import pytest
from rosharness import CONFIG, ROOT, fresh_domain, ros_env, script
from test_cli import llrr, times_echoed

from llrr_sim.argtypes import UsageError
from llrr_sim.cli.fleet import DDS_PROFILE, dds_environment, plan

pytestmark = pytest.mark.ros


def test_two_twins_publish_in_their_namespaces_with_their_params_and_stop_on_ctrl_c(tmp_path):
    for index, mass in enumerate((2.5, 3.5)):
        (tmp_path / f'p{index}.yaml').write_text(
            f'/**/llrr_plant:\n  ros__parameters:\n    hip.mass: {mass}\n')
    domain = fresh_domain()
    log = (tmp_path / 'fleet.log').open('wb')
    fleet = subprocess.Popen(
        [script('llrr'), 'fleet', '2', '--twin-params', str(tmp_path / 'p{i}.yaml'),
         '--set', 'start_paused:=true'], env=ros_env(domain), cwd=ROOT, stdout=log,
        stderr=subprocess.STDOUT)
    try:
        for index, mass in enumerate((2.5, 3.5)):
            namespace = f'/llrr_{index}'
            # The first call waits for the twin to come up: seconds at load (--timeout 60).
            assert llrr(domain, '--timeout', '60', '-n', namespace, 'step', '20',
                        timeout=90).returncode == 0
            assert times_echoed(llrr(domain, '-n', namespace, 'echo', '--count', '1').stdout) \
                == [20 * 0.001]  # config/llrr.yaml integrates at 1 ms
            got = llrr(domain, '-n', namespace, 'param', 'get', 'hip.mass').stdout
            assert got.strip() == f'hip.mass = {mass!r}'
        assert fleet.poll() is None
    finally:
        fleet.send_signal(signal.SIGINT)
        status = fleet.wait(timeout=30)
        log.close()
    text = (tmp_path / 'fleet.log').read_text()
    assert status == 0, text
    assert 'llrr fleet: stopped 2 twins' in text and 'Traceback' not in text


def test_plan_checks_every_file_before_anything_starts(tmp_path):
    shared = CONFIG / 'llrr.yaml'
    (tmp_path / 'p0.yaml').write_text('')
    twins = plan(None, 'rig_', [shared], [str(tmp_path / 'p0.yaml')], ['publish_rate:=1000.0'])
    assert [t.namespace for t in twins] == ['/rig_0']
    assert twins[0].argv == ('--ros-args', '-r', '__ns:=/rig_0', '--params-file', str(shared),
                             '--params-file', str(tmp_path / 'p0.yaml'),
                             '-p', 'publish_rate:=1000.0')
    with pytest.raises(UsageError, match=r'params file not found: .*p1\.yaml'):
        plan(2, 'llrr_', [shared], [str(tmp_path / 'p{i}.yaml')], [])
    with pytest.raises(UsageError, match='2 twins but 1 --twin-params'):
        plan(2, 'llrr_', [shared], [str(tmp_path / 'p0.yaml')], [])
    with pytest.raises(UsageError, match="--set: --set expects NAME=VALUE or NAME:=VALUE, got "
                                         "'hip.mass'"):
        plan(1, 'llrr_', [shared], [], ['hip.mass'])


def test_set_takes_both_spellings_and_passes_the_ros_one_on():
    # --set is NAME=VALUE in llrr-simulate and llrr-exercise: the fleet takes that too.
    shared = CONFIG / 'llrr.yaml'
    for spelling in ('publish_rate=1000.0', 'publish_rate:=1000.0'):
        argv = plan(1, 'llrr_', [shared], [], [spelling])[0].argv
        assert argv[-2:] == ('-p', 'publish_rate:=1000.0')


def test_dds_profile_goes_to_the_twins_only_under_fast_dds(tmp_path):
    profile = ROOT / DDS_PROFILE
    assert profile.is_file()
    wanted = {'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile)}
    for rmw in ({}, {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'},
                {'RMW_IMPLEMENTATION': 'rmw_fastrtps_dynamic_cpp'}):
        assert dds_environment(profile, rmw) == (wanted, None)
    assert dds_environment(None, {}) == ({}, None)
    env, note = dds_environment(profile, {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'})
    assert env == {} and note is not None and 'rmw_cyclonedds_cpp' in note
    with pytest.raises(UsageError, match=r'--dds-profile: file not found: .*nothing\.xml'):
        dds_environment(tmp_path / 'nothing.xml', {})


def test_plan_names_every_bad_override_before_anything_starts():
    with pytest.raises(UsageError) as refused:
        plan(2, 'llrr_', [CONFIG / 'llrr.yaml'], [],
             ['publish_rat:=1000.0', 'hip.mas:=2.0', 'hip.mass:=heavy', 'use_sim_time:=false'])
    assert str(refused.value) == (
        '--set: unknown parameter publish_rat (did you mean publish_rate?); unknown parameter '
        "hip.mas (did you mean hip.mass?); parameter 'hip.mass' = 'heavy': must be a number")


def test_a_bad_override_starts_no_twin(tmp_path):
    done = subprocess.run([script('llrr'), 'fleet', '2', '--set', 'publish_rat:=1000.0',
                           'hip.mas:=2.0'], capture_output=True, text=True, timeout=60,
                          env=ros_env(fresh_domain()), cwd=ROOT)
    assert done.returncode == 2 and done.stdout == ''  # no "(pid ...)" line: nothing started
    assert done.stderr.count('\n') == 1 and 'publish_rat' in done.stderr \
        and 'hip.mas ' in done.stderr


def test_a_stop_request_ignores_the_signals_that_follow_it():
    """A terminal's Ctrl-C reaches the twins and the fleet, which sends its own SIGINT: the
    second one must not find Python's default handler, put back when the twin finalizes."""
    from llrr_sim.processes import STOP_SIGNALS, StopRequest

    previous = {number: signal.getsignal(number) for number in STOP_SIGNALS}
    try:
        stop = StopRequest()
        assert not stop() and signal.getsignal(signal.SIGINT) not in (signal.SIG_IGN, None)
        signal.raise_signal(signal.SIGINT)
        assert stop()
        assert all(signal.getsignal(n) is signal.SIG_IGN for n in STOP_SIGNALS)
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


@pytest.mark.parametrize('point', ['ready', 'stepped', 'echoed'])
def test_ctrl_c_at_the_terminal_stops_every_twin_cleanly(tmp_path, point):
    """SIGINT to the whole process group, as a terminal sends it, once the twins answer."""
    import os

    domain = fresh_domain()
    log_path = tmp_path / 'fleet.log'
    with log_path.open('wb') as log:
        fleet = subprocess.Popen([script('llrr'), 'fleet', '2', '--set', 'start_paused:=true'],
                                 env=ros_env(domain), cwd=ROOT, stdout=log,
                                 stderr=subprocess.STDOUT, start_new_session=True)
        try:
            for namespace in ('/llrr_0', '/llrr_1'):
                # The first call waits for the twin to come up: seconds at load.
                assert llrr(domain, '--timeout', '60', '-n', namespace, 'param', 'get',
                            'hip.mass', timeout=90).returncode == 0
                if point in ('stepped', 'echoed'):
                    assert llrr(domain, '-n', namespace, 'step', '5').returncode == 0
                if point == 'echoed':
                    assert llrr(domain, '-n', namespace, 'echo', '--count', '2').returncode == 0
        finally:
            os.killpg(fleet.pid, signal.SIGINT)
            status = fleet.wait(timeout=60)
    text = log_path.read_text()
    assert status == 0, text
    assert 'llrr fleet: stopped 2 twins' in text and 'Traceback' not in text
