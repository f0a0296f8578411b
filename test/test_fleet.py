"""``llrr fleet``: twins in their own namespaces with their own params, stopped by Ctrl-C."""

from __future__ import annotations

import signal
import subprocess

import pytest
from rosharness import CONFIG, ROOT, fresh_domain, ros_env, script
from test_cli import llrr, times_echoed

from llrr_sim.cli.fleet import DDS_PROFILE, FleetError, dds_environment, plan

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
            assert llrr(domain, '-n', namespace, 'step', '20').returncode == 0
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
    with pytest.raises(FleetError, match=r'params file not found: .*p1\.yaml'):
        plan(2, 'llrr_', [shared], [str(tmp_path / 'p{i}.yaml')], [])
    with pytest.raises(FleetError, match='2 twins but 1 --twin-params'):
        plan(2, 'llrr_', [shared], [str(tmp_path / 'p0.yaml')], [])
    with pytest.raises(FleetError, match="--set expects NAME=VALUE or NAME:=VALUE, got "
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
    with pytest.raises(FleetError, match=r'--dds-profile: file not found: .*nothing\.xml'):
        dds_environment(tmp_path / 'nothing.xml', {})
