"""Packaging for pip and colcon (ament_python)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.develop import develop
from setuptools.command.install import install

package_name = 'llrr_sim'
HERE = Path(__file__).resolve().parent
# The package's folders: numba keeps a cache beside any of them whose modules hold kernels.
KERNEL_LAYERS = sorted(p.parent.relative_to(HERE)
                       for p in (HERE / package_name).glob('*/__init__.py'))
# A cache's files: numba's index and code, and the sources' hash that
# llrr_sim.model.kernel_cache keeps beside them (without it the cache counts as stale).
CACHE_SUFFIXES = ('.nbi', '.nbc', '.kernel-sources')


def kernel_cache(layer):
    """Return the folder of numba's cache for the kernels of ``layer`` (a package folder).

    numba's own locators decide (``__pycache__`` beside the sources when writable, else
    ``NUMBA_CACHE_DIR`` or the user's cache); without numba, the ``__pycache__`` beside them.
    """
    try:
        from numba.core.caching import CacheImpl
    except ImportError:
        return layer / '__pycache__'
    source = str(layer / '__init__.py')
    for locator_class in CacheImpl._locator_classes:
        locator = locator_class.from_function(kernel_cache, source)
        if locator is not None:
            return Path(locator.get_cache_path())
    return layer / '__pycache__'


def warm_kernels(site):
    """Compile the model kernels for the package found under ``site`` into numba's cache.

    numba keys its cache to the source file's path and mtime, so the warm-up runs against the
    files that will run; the first ``llrr-plant`` then starts in about a second instead of
    compiling for 40 (``llrr_sim/warmup.py``). Never fails the installation.
    """
    path = os.pathsep.join(p for p in (site, os.environ.get('PYTHONPATH')) if p)
    # cwd: ``-m`` puts it first on sys.path, and setup.py runs beside the sources.
    result = subprocess.run([sys.executable, '-m', 'llrr_sim.warmup'], cwd=site,
                            env=dict(os.environ, PYTHONPATH=path), stderr=subprocess.PIPE,
                            text=True, check=False)
    if result.returncode != 0:
        reason = (result.stderr.strip().splitlines() or ['unknown error'])[-1]
        print(f'llrr_sim: warning: model kernels not compiled at installation ({reason}); '
              'the first llrr-plant will compile them', file=sys.stderr)


class InstallWarm(install):
    """``install`` (``colcon build``) that leaves numba's cache warm for the installed files."""

    def run(self):
        """Install, seed the cache from the source tree's (valid if mtimes match), warm it."""
        super().run()
        if self.root:  # staging for a wheel (pip): the files move, their cache would not
            return
        for layer in KERNEL_LAYERS:
            source = kernel_cache(HERE / layer)
            target = kernel_cache(Path(self.install_lib) / layer)
            if source.is_dir() and not any(target.glob('*.nbi')):
                shutil.copytree(source, target, dirs_exist_ok=True, ignore=lambda _, names: [
                    n for n in names if not n.endswith(CACHE_SUFFIXES)])
        warm_kernels(self.install_lib)


class DevelopWarm(develop):
    """``develop`` (``colcon build --symlink-install``): the source files are what runs."""

    def run(self):
        """Link the package, then warm the cache beside its sources."""
        super().run()
        warm_kernels(str(HERE))

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    python_requires='>=3.11',
    # Pure-PyPI requirements only; rclpy and messages come from a system ROS 2 Jazzy
    # or from the 'ros' extra, so a system install is never shadowed by a second rclpy.
    install_requires=[
        'llrr_msgs_py',
        'numpy>=1.26',
        'scipy>=1.11',
        'numba>=0.59',
        'mcap>=1.2',
        'PyYAML>=6',
        'matplotlib>=3.8',
    ],
    extras_require={
        'ros': ['ros-jazzy-rclpy[fastrtps]', 'ros-jazzy-common-interfaces'],
        # pytest-xdist: ./dev test runs the modules on two workers, each on its own domains.
        'test': ['pytest>=8', 'pytest-xdist>=3.6', 'ruff>=0.5', 'mypy>=1.10', 'pin>=3',
                 'mujoco>=3', 'rosbags>=0.10', 'mcap-ros2-support>=0.5',
                 # llrr view's protocol test: the server and a plain WebSocket client.
                 'foxglove-sdk>=0.30,<0.31', 'websockets>=17,<18'],
        # llrr view: the live 3D scene over the Foxglove WebSocket protocol.
        'view': ['foxglove-sdk>=0.30,<0.31'],
        # llrr trial: studies on a Dask cluster, results as Parquet, Sobol designs.
        'trials': ['dask[distributed]>=2024.8', 'pyarrow>=15', 'SALib>=1.5'],
    },
    zip_safe=True,
    maintainer='LLRR team',
    maintainer_email='llrr@example.com',
    description='Digital twin of a 3-DOF lower-limb rehabilitation robot.',
    license='Apache-2.0',
    cmdclass={'install': InstallWarm, 'develop': DevelopWarm},
    entry_points={
        'console_scripts': [
            'llrr-simulate = llrr_sim.simulate.cli:main',
            'llrr-exercise = llrr_sim.exercise.cli:main',
            'llrr-plant = llrr_sim.nodes.plant_node:main',
            'llrr-controller = llrr_sim.nodes.controller_node:main',
            'llrr-recorder = llrr_sim.nodes.recorder_node:main',
            'llrr-replay = llrr_sim.nodes.replay_node:main',
            'llrr-shadow = llrr_sim.nodes.shadow_node:main',
            'llrr = llrr_sim.cli.main:run',
        ],
    },
)
