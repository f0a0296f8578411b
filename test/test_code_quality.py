"""The style rules of pyproject.toml hold for the whole tree (ruff; mypy --strict on the
ROS-free layers and the contract), so CI catches a regression instead of a reviewer."""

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
