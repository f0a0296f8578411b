"""``./dev`` installs what each verb needs, once, from the locks: demo the runtime, test also
the test tools; the locks hold what setup.py asks for."""

from __future__ import annotations

import os
import re
import stat
import subprocess
from importlib.metadata import requires

import pytest
from packaging.requirements import Requirement
from rosharness import ROOT

FAKE = ('#!/bin/sh\necho "$(basename "$0") $*" >> "$(dirname "$0")/../calls"\n'
        'exit "${FAKE_EXIT:-0}"\n')
LOCKS = ROOT / 'requirements'


def fake_venv(tmp_path, python='3.11.7'):
    """A venv of Python ``python`` whose python and llrr only note their arguments."""
    venv = tmp_path / 'venv'
    (venv / 'bin').mkdir(parents=True)
    (venv / 'pyvenv.cfg').write_text(f'home = /usr/bin\nversion = {python}\n')
    for name in ('python', 'llrr'):
        tool = venv / 'bin' / name
        tool.write_text(FAKE)
        tool.chmod(tool.stat().st_mode | stat.S_IEXEC)
    return venv


def dev(venv, *argv, status=0):
    """Run ./dev with ``venv`` (its tools exiting ``status``); return the calls it made of
    them and its stderr."""
    calls = venv / 'calls'
    calls.unlink(missing_ok=True)
    done = subprocess.run([str(ROOT / 'dev'), *argv], capture_output=True, text=True, timeout=60,
                          env=dict(os.environ, LLRR_VENV=str(venv), FAKE_EXIT=str(status)))
    assert done.returncode == status, done.stderr
    return (calls.read_text().splitlines() if calls.exists() else []), done.stderr


def installs(calls):
    """What each pip install call installed: a lock (``-r FILE``) or the editables."""
    return [c.split(' -r ')[-1] if ' -r ' in c else ' '.join(re.findall(r'-e (\S+)', c))
            for c in calls if 'pip install' in c and ('-r ' in c or '-e ' in c)]


def test_each_verb_installs_its_lock_once_then_the_local_packages_and_compiles(tmp_path):
    venv = fake_venv(tmp_path)
    first, _ = dev(venv, 'demo', '--duration', '1')
    assert installs(first) == ['requirements/runtime-py3.11.txt', 'src/llrr_msgs_py src/llrr_sim']
    assert '--require-hashes --no-deps' in first[0]
    assert all('--no-deps' in c for c in first if 'pip install' in c)
    assert first[-2:] == ['python -m llrr_sim.warmup', 'llrr demo --duration 1']
    assert dev(venv, 'demo')[0] == ['llrr demo']
    # The test tools come on top, once; the demo then finds all it needs.
    test, _ = dev(venv, 'test', '-k', 'x')
    assert installs(test) == ['requirements/test-py3.11.txt', 'src/llrr_msgs_py src/llrr_sim']
    assert test[-1] == 'python -m pytest -n 2 --dist loadfile -k x'
    assert dev(venv, 'test')[0] == ['python -m pytest -n 2 --dist loadfile']
    assert dev(venv, 'demo')[0] == ['llrr demo']


def test_a_changed_setup_or_lock_installs_again(tmp_path):
    venv = fake_venv(tmp_path)
    dev(venv, 'setup')
    stamp = venv / '.llrr-installed'
    _, extras = stamp.read_text().split()
    assert extras == 'ros,test,trials'
    stamp.write_text(f'stale {extras}\n')  # the digest of locks, setup.py and package.xml
    assert installs(dev(venv, 'demo')[0])[0] == 'requirements/runtime-py3.11.txt'


def test_a_python_without_a_lock_gets_setup_py_ranges_and_is_told(tmp_path):
    venv = fake_venv(tmp_path, python='3.99.0')
    calls, stderr = dev(venv, 'setup')
    assert installs(calls) == ['src/llrr_msgs_py src/llrr_sim[ros,test,trials]']
    assert 'no lock for Python 3.99' in stderr and 'not the tested ones' in stderr


@pytest.mark.parametrize('status', [0, 3])
def test_under_load_runs_pytest_beside_a_hog_per_core_and_stops_them_whatever_it_exits(
        tmp_path, status):
    venv = fake_venv(tmp_path)
    dev(venv, 'setup')
    # A Dask worker in the same test process sets OMP_NUM_THREADS=1, which nproc obeys.
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv('OMP_NUM_THREADS', '1')
        calls, stderr = dev(venv, 'test', '--under-load', '-k', 'x', status=status)
    assert calls == ['python -m pytest -n 2 --dist loadfile -k x']
    hogs = [int(pid) for pid in re.search(r'CPU hogs at nice 19 \(pids ([\d ]+)\)',
                                          stderr)[1].split()]
    assert len(hogs) == len(os.sched_getaffinity(0))
    assert not [pid for pid in hogs if os.path.exists(f'/proc/{pid}')]


def pins(lock):
    """``{name: version}`` of a lock file, names normalised as in PEP 503."""
    text = (LOCKS / lock).read_text()
    return {re.sub(r'[-_.]+', '-', name).lower(): version
            for name, version in re.findall(r'^([A-Za-z0-9][\w.-]*)==(\S+)', text, re.M)}


#: The extras of llrr_sim each lock installs.
EXTRAS = {'runtime': ('ros',), 'test': ('ros', 'test', 'trials')}


@pytest.mark.parametrize('python', ['3.11', '3.12'])
def test_the_locks_hold_what_setup_py_asks_for_and_the_runtime_is_the_tests_subset(python):
    """A dependency added to setup.py without ``./dev lock`` fails here, not as an ImportError
    (the locked install is --no-deps)."""
    locks = {kind: pins(f'{kind}-py{python}.txt') for kind in EXTRAS}
    assert {name: locks['test'].get(name) for name in locks['runtime']} == locks['runtime']
    for kind, extras in EXTRAS.items():
        for requirement in map(Requirement, requires('llrr_sim')):
            name = re.sub(r'[-_.]+', '-', requirement.name).lower()
            marker = requirement.marker
            if name == 'llrr-msgs-py' or (marker is not None and not any(
                    marker.evaluate({'extra': extra}) for extra in extras)):
                continue  # the local contract package (editable after the lock), another extra
            assert name in locks[kind], f'{name} is not in {kind}-py{python}.txt: ./dev lock'
            assert requirement.specifier.contains(locks[kind][name]), requirement
    assert int(locks['test']['setuptools'].split('.')[0]) < 80  # colcon --symlink-install
