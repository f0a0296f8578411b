"""A first ``llrr demo`` on a cold numba cache compiles once, says so first, and runs to the end.

The one test of the suite that compiles the model kernels from nothing (about a minute of
one core). ``conftest.py`` starts that demo as soon as the tests are collected, on the
domain kept for it (:func:`rosharness.background_domain`), so that its compile overlaps the
tests before it, which mostly wait on DDS discovery; the test collects the result.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pytest
from rosharness import ROOT, background_domain, ros_env, script

from llrr_sim.model.warmup import COMPILE_NOTE

pytestmark = pytest.mark.ros


@dataclass
class ColdDemo:
    """``llrr demo`` running on an empty numba cache, its output going to files."""

    workdir: Path
    env: dict[str, str]
    proc: subprocess.Popen[bytes]

    @classmethod
    def start(cls) -> ColdDemo:
        """Start the demo in a fresh directory with an empty ``NUMBA_CACHE_DIR``."""
        workdir = Path(tempfile.mkdtemp(prefix='llrr-cold-start-'))
        env = ros_env(background_domain(), NUMBA_CACHE_DIR=str(workdir / 'numba'))
        argv = [script('llrr'), 'demo', '--duration', '1', '--bag', str(workdir / 'bags' / 'cold')]
        with (workdir / 'stdout').open('wb') as out, (workdir / 'stderr').open('wb') as err:
            proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=out, stderr=err)
        return cls(workdir, env, proc)

    @property
    def bag(self) -> Path:
        return self.workdir / 'bags' / 'cold'

    def stop(self) -> None:
        """Kill the demo if it still runs and remove its directory."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        shutil.rmtree(self.workdir, ignore_errors=True)


#: Where ``conftest.py`` keeps the demo it started for this test.
COLD_DEMO = pytest.StashKey[ColdDemo]()


@pytest.fixture
def demo(request):
    """The demo ``conftest.py`` started, or (on an xdist worker) one started now."""
    started = request.config.stash.get(COLD_DEMO, None) or ColdDemo.start()
    yield started
    started.stop()


def test_the_demo_runs_to_the_end_from_a_cold_cache(demo):
    returncode = demo.proc.wait(timeout=1200)  # a cold compile: 2.5 min quiet, 7 at load 13
    out = (demo.workdir / 'stdout').read_text()
    assert returncode == 0, out + (demo.workdir / 'stderr').read_text()
    # Said before the compile, then started the nodes, then said what it waited for.
    assert (out.index(COMPILE_NOTE) < out.index('compiled in') < out.index('starting llrr-plant')
            < out.index('waiting for the plant and the recorder to come up'))
    assert 'llrr demo: t = ' in out and (demo.bag / 'plot.png').is_file()
    # The plant found the kernels compiled; the cache stays warm for the next process.
    assert COMPILE_NOTE not in (demo.bag.parent / 'cold.log').read_text()
    warm = subprocess.run(
        [sys.executable, '-c',
         'from llrr_sim.model.warmup import ensure_compiled; print(ensure_compiled().compiled)'],
        env=demo.env, capture_output=True, text=True, timeout=120)
    assert warm.stdout.split() == ['False'], warm.stderr
