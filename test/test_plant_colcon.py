"""Both packages build with ``colcon build`` (ament_python) and the installed node runs.

The build leaves numba's cache warm for the installed files (``setup.py``'s install hook), so
the installed plant's first start compiles nothing.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from rosharness import CONFIG, ROOT, Harness, fresh_domain, node_process, ros_env

from llrr_sim.model.kernel_cache import STAMP_SUFFIX
from llrr_sim.model.warmup import COMPILE_NOTE

pytestmark = pytest.mark.ros
COLCON = Path(sys.executable).with_name('colcon')


def kernel_caches(**env: str) -> list[Path]:
    """Ask numba where it keeps the kernels of the layers the warm-up compiles (model,
    control, faults: ``__pycache__`` beside them, or under ``NUMBA_CACHE_DIR``) for the
    package found with ``env``."""
    where = ('from llrr_sim.model import sampling; from llrr_sim.control import law; '
             'from llrr_sim.faults import kernels; '
             'print(sampling.series_rows.stats.cache_path); '
             'print(law.control_step.stats.cache_path); '
             'print(kernels.work_size.stats.cache_path)')
    found = subprocess.run([sys.executable, '-c', where], env=dict(os.environ, **env),
                           capture_output=True, text=True, timeout=120, check=True)
    return [Path(line) for line in found.stdout.splitlines()]


@pytest.mark.skipif(not COLCON.exists(), reason='colcon is not installed')
def test_colcon_build_installs_both_packages_for_ros2_run(tmp_path):
    # Copies, so that colcon leaves nothing in the repository. They keep their mtimes and the
    # model's numba cache (warmed by conftest), which the install hook seeds the installed
    # tree with; without one the build compiles the kernels (about 40 s more).
    for package in ('llrr_msgs_py', 'llrr_sim'):
        shutil.copytree(ROOT / 'src' / package, tmp_path / 'src' / package,
                        ignore=shutil.ignore_patterns('*.egg-info', '*.pyc'))
    # Under NUMBA_CACHE_DIR the cache is per source path: give the copies the repository's.
    copied = os.pathsep.join(str(tmp_path / 'src' / p) for p in ('llrr_sim', 'llrr_msgs_py'))
    for ours, theirs in zip(kernel_caches(), kernel_caches(PYTHONPATH=copied), strict=True):
        shutil.copytree(ours, theirs, dirs_exist_ok=True,
                        ignore=lambda _, names: [n for n in names if not n.endswith(
                            ('.nbi', '.nbc', STAMP_SUFFIX))])
    result = subprocess.run(
        [str(COLCON), '--log-base', 'log', 'build', '--base-paths', 'src'],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'Summary: 2 packages finished' in result.stdout
    # The install hook seeded the installed cache whole (hashes of the kernels' sources
    # included), so the build's warm-up compiled nothing: a cold compile takes minutes.
    build_log = (tmp_path / 'log' / 'latest_build' / 'llrr_sim' / 'stdout.log').read_text()
    assert 'kernels loaded from the cache' in build_log, build_log
    install = tmp_path / 'install'
    scripts = sorted(p.name for p in (install / 'llrr_sim' / 'lib' / 'llrr_sim').iterdir())
    assert scripts == ['llrr', 'llrr-controller', 'llrr-exercise', 'llrr-plant', 'llrr-recorder',
                       'llrr-replay', 'llrr-shadow', 'llrr-simulate']
    for package in ('llrr_msgs_py', 'llrr_sim'):
        assert (install / package / 'share' / 'ament_index' / 'resource_index' / 'packages'
                / package).exists()
        assert (install / package / 'share' / package / 'package.xml').exists()

    site = f'python{sys.version_info.major}.{sys.version_info.minor}'
    paths = [str(install / p / 'lib' / site / 'site-packages') for p in ('llrr_sim',
                                                                        'llrr_msgs_py')]
    domain = fresh_domain()
    env = ros_env(domain, PYTHONPATH=os.pathsep.join(paths))
    # numba says where it keeps the installed kernels' cache: beside them in __pycache__,
    # or under NUMBA_CACHE_DIR when that is set.
    found = subprocess.run([sys.executable, '-c', 'import llrr_sim; print(llrr_sim.__file__)'],
                           env=env, capture_output=True, text=True, timeout=60, check=True)
    assert found.stdout.startswith(str(install))
    model_cache = kernel_caches(**env)[0]
    assert list(model_cache.glob('sampling.*.nbi')), model_cache
    log = tmp_path / 'plant.log'
    plant = install / 'llrr_sim' / 'lib' / 'llrr_sim' / 'llrr-plant'
    with node_process([str(plant), '--ros-args', '--params-file', str(CONFIG / 'llrr.yaml')],
                      domain,
                      log=log, PYTHONPATH=env['PYTHONPATH']), Harness(domain) as harness:
        from sensor_msgs.msg import JointState

        from llrr_msgs_py import names
        from llrr_msgs_py.qos import STATE_QOS

        states: list[JointState] = []
        harness.node.create_subscription(JointState, names.JOINT_STATES, states.append,
                                         STATE_QOS)
        harness.spin_until(lambda: states, timeout=30.0)
    assert COMPILE_NOTE not in log.read_text()
    bad = tmp_path / 'bad.yaml'
    bad.write_text('llrr_plant:\n  ros__parameters:\n    knee:\n      length: 0.0\n')
    run = subprocess.run([str(plant), '--ros-args', '--params-file', str(CONFIG / 'llrr.yaml'),
                          '--params-file', str(bad)], env=env, capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 2 and "'knee.length' = 0.0: must be > 0" in run.stderr
