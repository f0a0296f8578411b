"""The style rules of pyproject.toml hold for the whole tree (ruff; mypy --strict on the
ROS-free layers and the contract), so CI catches a regression instead of a reviewer."""

import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(*argv):
    return subprocess.run([sys.executable, '-m', *argv], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def test_ruff_finds_nothing():
    result = run('ruff', 'check', '--no-cache', 'src', 'test', 'bench', 'scripts')
    assert result.returncode == 0, result.stdout + result.stderr


def test_mypy_strict_on_the_ros_free_layers_and_contract():
    result = run('mypy', '--no-incremental')
    assert result.returncode == 0, result.stdout + result.stderr


def test_no_compiled_kernel_lets_the_compiler_change_rounding():
    """fastmath (contraction, reassociation, reciprocals, no signed zeros) lets LLVM round
    differently wherever a kernel is inlined, and numba's compile context depends on its
    cache: the same run would then differ in bits between a fresh and a cached compile, or
    between two workers of one study (docs/model.md, "Determinism: no fastmath")."""
    from numba.core.registry import CPUDispatcher

    import llrr_sim

    kernels = []
    for module in pkgutil.walk_packages(llrr_sim.__path__, 'llrr_sim.'):
        if module.name.split('.')[1] in ('nodes', 'client', 'cli'):
            continue  # rclpy layers: no kernels there
        kernels += [(module.name, value) for value in
                    vars(importlib.import_module(module.name)).values()
                    if isinstance(value, CPUDispatcher)]
    assert len(kernels) > 50  # the walk found the model's and the closed loop's kernels
    fast = [f'{name}.{kernel.__name__}' for name, kernel in kernels
            if kernel.targetoptions.get('fastmath')]
    assert not fast, fast
