"""Both packages build with ``colcon build`` (ament_python) and the installed node runs."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from rosharness import CONFIG, ROOT, fresh_domain, ros_env

pytestmark = pytest.mark.ros
COLCON = Path(sys.executable).with_name('colcon')


@pytest.mark.skipif(not COLCON.exists(), reason='colcon is not installed')
def test_colcon_build_installs_both_packages_for_ros2_run(tmp_path):
    # Copies, so that colcon leaves nothing in the repository.
    for package in ('llrr_msgs_py', 'llrr_sim'):
        shutil.copytree(ROOT / 'src' / package, tmp_path / 'src' / package,
                        ignore=shutil.ignore_patterns('*.egg-info', '__pycache__'))
    result = subprocess.run(
        [str(COLCON), '--log-base', 'log', 'build', '--base-paths', 'src'],
        cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'Summary: 2 packages finished' in result.stdout
    install = tmp_path / 'install'
    scripts = sorted(p.name for p in (install / 'llrr_sim' / 'lib' / 'llrr_sim').iterdir())
    assert scripts == ['llrr', 'llrr-plant', 'llrr-recorder', 'llrr-replay', 'llrr-simulate']
    for package in ('llrr_msgs_py', 'llrr_sim'):
        assert (install / package / 'share' / 'ament_index' / 'resource_index' / 'packages'
                / package).exists()
        assert (install / package / 'share' / package / 'package.xml').exists()

    site = f'python{sys.version_info.major}.{sys.version_info.minor}'
    paths = [str(install / p / 'lib' / site / 'site-packages') for p in ('llrr_sim',
                                                                        'llrr_msgs_py')]
    env = ros_env(fresh_domain(), PYTHONPATH=os.pathsep.join(paths))
    found = subprocess.run([sys.executable, '-c', 'import llrr_sim; print(llrr_sim.__file__)'],
                           env=env, capture_output=True, text=True, timeout=60, check=True)
    assert found.stdout.startswith(str(install))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('llrr_plant:\n  ros__parameters:\n    knee:\n      length: 0.0\n')
    plant = install / 'llrr_sim' / 'lib' / 'llrr_sim' / 'llrr-plant'
    run = subprocess.run([str(plant), '--ros-args', '--params-file', str(CONFIG / 'llrr.yaml'),
                          '--params-file', str(bad)], env=env, capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 1 and "'knee.length' = 0.0: must be > 0" in run.stderr
