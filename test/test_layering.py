"""The layers of docs/architecture.md, checked on the import statements of every module.

model <- twin runtime (and later control, patient, identify), bag, analysis <- nodes,
simulate, cli, client: no arrow back up, and no rclpy below the nodes and the client
(bag and analysis load it inside functions). Imports are read with ``ast`` (also the ones
inside functions), so a lazy import cannot hide a violation.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / 'src' / 'llrr_sim' / 'llrr_sim'

#: package (folder under llrr_sim) -> module prefixes it must never import.
FORBIDDEN = {
    'model': ('rclpy', 'llrr_msgs_py', 'llrr_sim.nodes', 'llrr_sim.twin', 'llrr_sim.simulate',
              'llrr_sim.cli', 'llrr_sim.client', 'llrr_sim.bag'),
    'twin': ('rclpy', 'llrr_msgs_py.conversions', 'llrr_msgs_py.qos', 'llrr_sim.nodes',
             'llrr_sim.simulate', 'llrr_sim.cli', 'llrr_sim.client', 'llrr_sim.bag'),
    'simulate': ('rclpy', 'llrr_msgs_py.conversions', 'llrr_msgs_py.qos', 'llrr_sim.nodes',
                 'llrr_sim.cli', 'llrr_sim.client'),
    # bag and analysis load rclpy inside functions only (deserializing, QoS profiles).
    'bag': ('llrr_sim.nodes', 'llrr_sim.twin', 'llrr_sim.cli', 'llrr_sim.client'),
    'analysis': ('llrr_sim.nodes', 'llrr_sim.cli', 'llrr_sim.client'),
    'client': ('llrr_sim.nodes', 'llrr_sim.cli'),
    # control imports only the model (and the contract's names): docs/control.md.
    'control': ('rclpy', 'llrr_msgs_py.conversions', 'llrr_msgs_py.qos', 'llrr_sim.nodes',
                'llrr_sim.twin', 'llrr_sim.simulate', 'llrr_sim.cli', 'llrr_sim.client',
                'llrr_sim.bag', 'llrr_sim.analysis', 'llrr_sim.exercise'),
    'exercise': ('rclpy', 'llrr_sim.nodes', 'llrr_sim.cli', 'llrr_sim.client'),
    # identify loads rclpy inside functions only (writing synthetic bags, odd CDR).
    'identify': ('llrr_sim.nodes', 'llrr_sim.cli', 'llrr_sim.client', 'llrr_sim.twin'),
    # trials run exercises offline, on Dask workers that need no ROS.
    'trials': ('rclpy', 'llrr_msgs_py.conversions', 'llrr_msgs_py.qos', 'llrr_sim.nodes',
               'llrr_sim.twin', 'llrr_sim.cli', 'llrr_sim.client', 'llrr_sim.bag'),
    # scene: the picture of the leg (llrr view, llrr animate) is ROS-free; its node adapts.
    'scene': ('rclpy', 'llrr_msgs_py.conversions', 'llrr_msgs_py.qos', 'llrr_sim.nodes',
              'llrr_sim.twin', 'llrr_sim.cli', 'llrr_sim.client', 'llrr_sim.exercise'),
}
#: single modules with the same kind of rule.
FORBIDDEN_MODULES = {
    'parameters.py': ('rclpy', 'llrr_sim.nodes'),
    'paramfile.py': ('rclpy', 'llrr_sim.nodes'),
}


def imported_modules(path: Path, package: str) -> set[str]:
    """Return every module ``path`` imports, relative imports resolved against ``package``."""
    tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')[:len(package.split('.')) - node.level + 1]
                module = '.'.join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ''
            found.add(module)
            found.update(f'{module}.{alias.name}' for alias in node.names)
    return found


def violations(root: Path, folder: str, forbidden: tuple[str, ...]) -> list[str]:
    """Return ``file: module`` for every forbidden import under ``root/folder``."""
    paths = [root / folder] if folder.endswith('.py') else sorted((root / folder).rglob('*.py'))
    bad = []
    for path in paths:
        package = '.'.join(('llrr_sim', *path.relative_to(root).parent.parts))
        for module in sorted(imported_modules(path, package)):
            if any(module == f or module.startswith(f + '.') for f in forbidden):
                bad.append(f'{path.relative_to(root)}: {module}')
    return bad


@pytest.mark.parametrize(('folder', 'forbidden'),
                         [*FORBIDDEN.items(), *FORBIDDEN_MODULES.items()])
def test_no_import_goes_up_a_layer(folder, forbidden):
    assert (PACKAGE / folder).exists(), folder
    assert violations(PACKAGE, folder, forbidden) == []


def test_the_check_sees_direct_lazy_and_relative_imports(tmp_path):
    twin = tmp_path / 'twin'
    twin.mkdir()
    (twin / 'ok.py').write_text('import numpy\nfrom llrr_sim.model import params\n')
    (twin / 'bad.py').write_text(
        'import rclpy.node\n'
        'def f():\n    from llrr_sim.nodes.plant_node import PlantNode\n'
        'from ..nodes import declare\n')
    assert violations(tmp_path, 'twin', FORBIDDEN['twin']) == [
        'twin/bad.py: llrr_sim.nodes', 'twin/bad.py: llrr_sim.nodes.declare',
        'twin/bad.py: llrr_sim.nodes.plant_node',
        'twin/bad.py: llrr_sim.nodes.plant_node.PlantNode',
        'twin/bad.py: rclpy.node']
