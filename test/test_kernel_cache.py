"""numba's cache of a kernel is emptied when a module it compiled in changes.

numba itself keys a cached kernel on its own file only: a caller that inlines a kernel of
another module keeps its old machine code after that module is edited. A copy of a small
tree (an outer kernel calling an inner one and reading an inner constant) shows the stale
result without :func:`~llrr_sim.model.kernel_cache.drop_stale` and the fresh one with it.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

INNER = textwrap.dedent('''
    from numba import njit

    OFFSET = {offset}

    @njit(cache=True)
    def shifted(x):
        return x + OFFSET
''')
OUTER = textwrap.dedent('''
    from numba import njit

    from kernels_pkg.inner import shifted

    @njit(cache=True)
    def doubled(x):
        return 2 * shifted(x)
''')
RUN = textwrap.dedent('''
    import sys
    import kernels_pkg.inner
    import kernels_pkg.outer
    from llrr_sim.model.kernel_cache import drop_stale

    dropped = drop_stale([kernels_pkg.outer, kernels_pkg.inner], package='kernels_pkg') \\
        if sys.argv[1] == 'checked' else []
    print(kernels_pkg.outer.doubled(1.0), ','.join(dropped) or '-')
''')


def run(tree, how):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tree), os.environ['PYTHONPATH']])
               if os.environ.get('PYTHONPATH') else str(tree))
    env.pop('NUMBA_CACHE_DIR', None)  # the cache beside the sources, in the tree
    result = subprocess.run([sys.executable, str(tree / 'run.py'), how], env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return result.stdout.split()


def tree_with_offset(tree, offset):
    package = tree / 'kernels_pkg'
    package.mkdir(parents=True, exist_ok=True)
    (package / '__init__.py').write_text('')
    # The same size and a new mtime: numba recompiles inner.py's own kernel, not outer's.
    (package / 'inner.py').write_text(INNER.format(offset=offset))
    os.utime(package / 'inner.py', ns=(offset * 10**9, offset * 10**9))
    (package / 'outer.py').write_text(OUTER)
    (tree / 'run.py').write_text(RUN)


def test_an_edit_of_an_inlined_module_is_stale_in_numba_and_caught_by_drop_stale(tmp_path):
    plain, checked = tmp_path / 'plain', tmp_path / 'checked'
    for tree, how in ((plain, 'plain'), (checked, 'checked')):
        tree_with_offset(tree, 1)
        first = run(tree, how)
        assert first == (['4.0', '-'] if how == 'plain' else
                         ['4.0', 'kernels_pkg.outer,kernels_pkg.inner'])  # no hash yet
        assert run(tree, how) == ['4.0', '-']  # cached, and the hashes agree
        tree_with_offset(tree, 2)  # doubled(1.0) is 6.0 now
        results = run(tree, how)
        if how == 'plain':
            assert results == ['4.0', '-']  # numba alone: the old machine code of outer
        else:
            assert results == ['6.0', 'kernels_pkg.outer,kernels_pkg.inner']
        assert run(tree, how)[0] == results[0]


def test_the_control_laws_key_covers_the_kernels_it_inlines():
    import llrr_sim.control.law  # noqa: F401  (its kernels loaded, not called)
    from llrr_sim.model.kernel_cache import loaded_kernel_modules, sources

    law = sources('llrr_sim.control.law')
    for module in ('llrr_sim.faults.kernels', 'llrr_sim.model.integrator',
                   'llrr_sim.model.hybrid', 'llrr_sim.model.dynamics',
                   'llrr_sim.model.packing', 'llrr_sim.control.trajectory'):
        assert module in law
    assert 'llrr_sim.nodes.plant_node' not in law  # no ROS: the key is the kernels' sources
    names = [m.__name__ for m in loaded_kernel_modules()]
    assert 'llrr_sim.control.law' in names and 'llrr_sim.faults.kernels' in names
