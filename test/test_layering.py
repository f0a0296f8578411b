"""The floors of docs/architecture.md, checked on the import statements of every module.

The rules are the table of the doc (between its ``layers`` markers), read here: one row per
package with its floor and what it may import. Imports are read with ``ast`` (also the ones
inside functions, and relative ones), so a lazy import cannot hide a violation.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'src' / 'llrr_sim' / 'llrr_sim'
CONTRACT = ROOT / 'src' / 'llrr_msgs_py' / 'llrr_msgs_py'
DOC = ROOT / 'docs' / 'architecture.md'
BEGIN, END = '<!-- layers: begin', '<!-- layers: end -->'
INSIDE_FUNCTIONS = '`rclpy` inside functions'


@dataclass(frozen=True)
class Row:
    """One package of the table: its floor and what it may import."""

    floor: int
    allowed: frozenset[str]        # packages of llrr_sim, llrr_msgs_py, llrr_msgs_py.names
    rclpy: str                     # 'yes', 'functions' or 'no'


def read_table(text: str) -> dict[str, Row]:
    """Return the rows of the table between the markers of ``text``, by package."""
    body = text[text.index(BEGIN):text.index(END)]
    rows = {}
    for line in body.splitlines():
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if len(cells) != 4 or not cells[0].isdigit():
            continue
        name = cells[1].strip('`')
        tokens = set(re.findall(r'`([^`]+)`', cells[3]))
        rclpy = 'functions' if INSIDE_FUNCTIONS in cells[3] else \
            'yes' if 'rclpy' in tokens else 'no'
        rows[name] = Row(int(cells[0]), frozenset(tokens - {'rclpy'}), rclpy)
    return rows


def package_of(module: str) -> str | None:
    """Return the table's name for ``module`` (``llrr_sim.twin.config`` -> ``twin``)."""
    parts = module.split('.')
    if parts[0] == 'llrr_msgs_py':
        return 'llrr_msgs_py'
    if parts[0] != 'llrr_sim' or len(parts) < 2:
        return None
    return parts[1] if (PACKAGE / parts[1]).is_dir() else f'{parts[1]}.py'


def imports(path: Path, package: str) -> list[tuple[str, bool]]:
    """Return (module, inside a function) for every import of ``path``."""
    tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
    found = []
    nested: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            nested.update(id(inner) for inner in ast.walk(node) if inner is not node)
    for node in ast.walk(tree):
        lazy = id(node) in nested
        if isinstance(node, ast.Import):
            found += [(alias.name, lazy) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')[:len(package.split('.')) - node.level + 1]
                module = '.'.join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ''
            found += [(module, lazy)] + [(f'{module}.{a.name}', lazy) for a in node.names]
    return found


def modules(root: Path, top: str) -> dict[str, Path]:
    """Return every module under ``root`` by its dotted name (``top`` first)."""
    found = {}
    for path in sorted(root.rglob('*.py')):
        parts = [top, *path.relative_to(root).with_suffix('').parts]
        found['.'.join(parts[:-1] if parts[-1] == '__init__' else parts)] = path
    return found


def violations(rows: dict[str, Row], package: str, files: dict[str, Path]) -> list[str]:
    """Return ``module: import (why)`` for every import of ``files`` that ``rows`` forbid."""
    row = rows[package]
    bad = []
    for name, path in files.items():
        owner = name if path.name == '__init__.py' else name.rpartition('.')[0]
        for module, lazy in imports(path, owner):
            target = package_of(module)
            if module == 'rclpy' or module.startswith('rclpy.'):
                if row.rclpy == 'no':
                    bad.append(f'{name}: {module} (rclpy not allowed)')
                elif row.rclpy == 'functions' and not lazy:
                    bad.append(f'{name}: {module} (rclpy at module level)')
            elif target is None or target == package:
                continue
            elif target == 'llrr_msgs_py':
                names_only = module in ('llrr_msgs_py', 'llrr_msgs_py.names') or \
                    module.startswith('llrr_msgs_py.names.')
                if 'llrr_msgs_py' not in row.allowed and not (
                        names_only and 'llrr_msgs_py.names' in row.allowed):
                    bad.append(f'{name}: {module}')
            elif target not in row.allowed:
                bad.append(f'{name}: {module}')
    return sorted(set(bad))


def files_of(package: str) -> dict[str, Path]:
    if package == 'llrr_msgs_py':
        return modules(CONTRACT, 'llrr_msgs_py')
    every = modules(PACKAGE, 'llrr_sim')
    prefix = f'llrr_sim.{package.removesuffix(".py")}'
    return {n: p for n, p in every.items() if n == prefix or n.startswith(prefix + '.')}


ROWS = read_table(DOC.read_text(encoding='utf-8'))


def test_every_package_has_a_row_and_every_row_a_package():
    packages = {p.name for p in PACKAGE.iterdir()
                if (p.is_dir() and (p / '__init__.py').exists())
                or (p.suffix == '.py' and p.name != '__init__.py')}
    assert packages | {'llrr_msgs_py'} == set(ROWS)


@pytest.mark.parametrize('package', sorted(ROWS))
def test_a_row_allows_only_lower_floors(package):
    row = ROWS[package]
    above = [name for name in row.allowed - {'llrr_msgs_py.names'}
             if ROWS[name].floor >= row.floor]
    assert above == []


@pytest.mark.parametrize('package', sorted(ROWS))
def test_no_import_the_table_does_not_allow(package):
    assert violations(ROWS, package, files_of(package)) == []


def test_no_import_cycle_between_modules():
    every = {**modules(PACKAGE, 'llrr_sim'), **modules(CONTRACT, 'llrr_msgs_py')}
    graph: dict[str, set[str]] = {}
    for name, path in every.items():
        owner = name if path.name == '__init__.py' else name.rpartition('.')[0]
        graph[name] = {target for module, _ in imports(path, owner)
                       for target in (module, module.rpartition('.')[0])
                       if target in every and target != name and not name.startswith(target + '.')}
    cycles = []
    state: dict[str, int] = {}

    def visit(node: str, trail: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append(' -> '.join(trail[trail.index(nxt):] + [node, nxt]))
            elif nxt not in state:
                visit(nxt, trail + [node])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    assert cycles == []


def test_the_check_sees_direct_lazy_and_relative_imports(tmp_path):
    twin = tmp_path / 'twin'
    twin.mkdir()
    (twin / '__init__.py').write_text('')
    (twin / 'ok.py').write_text('import numpy\nfrom llrr_sim.model import params\n')
    (twin / 'bad.py').write_text(
        'import rclpy.node\n'
        'def f():\n    from llrr_sim.nodes.plant_node import PlantNode\n'
        'from ..nodes import declare\n'
        'from llrr_msgs_py.qos import STATE_QOS\n')
    rows = {'twin': Row(4, frozenset({'model', 'llrr_msgs_py.names'}), 'no')}
    found = violations(rows, 'twin', modules(twin, 'llrr_sim.twin'))
    assert found == [
        'llrr_sim.twin.bad: llrr_msgs_py.qos', 'llrr_sim.twin.bad: llrr_msgs_py.qos.STATE_QOS',
        'llrr_sim.twin.bad: llrr_sim.nodes', 'llrr_sim.twin.bad: llrr_sim.nodes.declare',
        'llrr_sim.twin.bad: llrr_sim.nodes.plant_node',
        'llrr_sim.twin.bad: llrr_sim.nodes.plant_node.PlantNode',
        'llrr_sim.twin.bad: rclpy.node (rclpy not allowed)']


def test_a_row_is_read_with_its_floor_and_rclpy_rule():
    text = (f'{BEGIN} -->\n| floor | package | what | may import |\n|---|---|---|---|\n'
            '| 2 | `bag` | bags | `rclpy` inside functions |\n'
            '| 8 | `identify` | fits | `model`, `bag`, `llrr_msgs_py.names` |\n'
            f'{END}\n')
    assert read_table(text) == {
        'bag': Row(2, frozenset(), 'functions'),
        'identify': Row(8, frozenset({'model', 'bag', 'llrr_msgs_py.names'}), 'no')}
