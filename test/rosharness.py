"""Shared helpers for tests that talk to nodes running as separate processes.

Each test gets a DDS domain of its own (:func:`fresh_domain`), nodes run as subprocesses
(:func:`node_process`) and the test side uses its own rclpy ``Context`` and executor
(:class:`Harness`), spun until a predicate holds or a deadline passes.

The domains come from the caller, so that two suites on one host stay apart:
``LLRR_TEST_DOMAINS=51-60`` (first-last, inclusive) gives the ids to cycle through; without
it, the ten ids from ``ROS_DOMAIN_ID`` on (``./dev`` and ``conftest.py`` set one per run if
the caller has not). E.g. ``ROS_DOMAIN_ID=51 ./dev test`` keeps every node on 51-60. With
pytest-xdist each worker takes an equal share of them (:func:`worker_domains`).
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from llrr_sim.cli.children import stop

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
DOMAINS_VARIABLE = 'LLRR_TEST_DOMAINS'
DOMAIN_SPAN = 10
MAX_DOMAIN = 232  # the highest id whose DDS ports fit below 65536
_domains = itertools.count()
_held: set[int] = set()


def domain_range(environ: Mapping[str, str] = os.environ) -> range:
    """Return the DDS domain ids the caller gives this test run.

    :raises ValueError: if ``LLRR_TEST_DOMAINS`` is not ``FIRST-LAST`` within 0..232, or
        ``ROS_DOMAIN_ID`` is not an id within 0..232 (neither set: 1..232).
    """
    if DOMAINS_VARIABLE in environ:
        text = environ[DOMAINS_VARIABLE]
        first, _, last = text.partition('-')
        if not (first.strip().isdigit() and last.strip().isdigit()
                and int(first) <= int(last) <= MAX_DOMAIN):
            raise ValueError(f'{DOMAINS_VARIABLE}={text!r}: expected FIRST-LAST, '
                             f'0 <= FIRST <= LAST <= {MAX_DOMAIN}')
        return range(int(first), int(last) + 1)
    if 'ROS_DOMAIN_ID' not in environ:
        return range(1, MAX_DOMAIN + 1)
    text = environ['ROS_DOMAIN_ID']
    if not (text.strip().isdigit() and int(text) <= MAX_DOMAIN):
        raise ValueError(f'ROS_DOMAIN_ID={text!r}: expected an id in 0..{MAX_DOMAIN}')
    return range(int(text), min(int(text) + DOMAIN_SPAN, MAX_DOMAIN + 1))


def worker_domains(domains: range, worker: int, workers: int) -> range:
    """Return the share of ``domains`` of test worker ``worker`` of ``workers`` (pytest-xdist).

    Equal slices that do not overlap, so two workers' nodes never meet; each slice has at
    least two ids (:func:`fresh_domain`'s and :func:`background_domain`'s).

    :raises ValueError: if ``domains`` has fewer than two ids per worker.
    """
    size = len(domains) // workers
    if size < 2:
        raise ValueError(f'{len(domains)} DDS domain ids for {workers} test workers: give at '
                         f'least {2 * workers} ({DOMAINS_VARIABLE}=FIRST-LAST)')
    first = domains.start + worker * size
    return range(first, first + size)


def background_domain(environ: Mapping[str, str] = os.environ) -> int:
    """Return the id kept for the one test that runs beside the others: the range's last.

    :func:`fresh_domain` never hands it out while the range has another id.
    """
    return domain_range(environ)[-1]


def fresh_domain(environ: Mapping[str, str] = os.environ) -> int:
    """Return the next DDS domain id of :func:`domain_range`, cycling through them.

    An id comes round again only after every other one of the range, long after the nodes
    of its earlier test have exited, and never while :func:`held_domain` holds it (a
    module's nodes outlive many tests). The last id is :func:`background_domain`'s.

    :raises RuntimeError: if every id is held.
    """
    domains = domain_range(environ)
    if len(domains) > 1:
        domains = domains[:-1]
    for _ in domains:
        domain = domains[next(_domains) % len(domains)]
        if domain not in _held:
            return domain
    raise RuntimeError(f'every DDS domain id of {domains} is held by a module\'s nodes')


@contextmanager
def held_domain(environ: Mapping[str, str] = os.environ) -> Iterator[int]:
    """Yield a :func:`fresh_domain` that no other test gets until the block ends.

    For a module fixture whose nodes serve many tests: with xdist a worker has five ids,
    and the fifth test after the fixture got its id back, with the fixture's plant on it.
    """
    domain = fresh_domain(environ)
    _held.add(domain)
    try:
        yield domain
    finally:
        _held.discard(domain)


def ros_env(domain: int, **extra: str) -> dict[str, str]:
    """Return the environment for a node subprocess on ``domain`` (network rule included)."""
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(domain),
               PYTHONUNBUFFERED='1', **extra)
    return env


def lossless_qos(count: int) -> Any:
    """Return a reliable profile that keeps all ``count`` messages a test sends, unacknowledged.

    A reliable keep-last writer overwrites its oldest message once ``depth`` newer ones wait
    for an acknowledgement. At load a subscriber (or one whose side of the match is still
    pending) falls 10 messages behind, so the default depth of 10 loses some.
    """
    from rclpy.qos import QoSProfile

    return QoSProfile(depth=count)


def script(name: str) -> str:
    """Return the path of console script ``name`` installed beside this interpreter."""
    return str(Path(sys.executable).with_name(name))


def ros_args(files: Sequence[Path], pairs: Sequence[tuple[str, object]] = ()) -> list[str]:
    """Return ``--ros-args``, a ``--params-file`` per file and ``-p NAME:=VALUE`` per pair."""
    args = ['--ros-args']
    for path in files:
        args += ['--params-file', str(path)]
    for name, value in pairs:
        args += ['-p', f'{name}:={value}']
    return args


@contextmanager
def node_process(argv: Sequence[str], domain: int, *, log: Path | None = None,
                 **extra_env: str) -> Iterator[subprocess.Popen[bytes]]:
    """Run ``argv`` on ``domain``; on exit stop it as ``llrr`` stops its children (SIGINT,
    then SIGKILL after ``STOP_TIMEOUT``: a recorder closing its bag at load takes seconds)."""
    out = open(log, 'wb') if log else subprocess.DEVNULL  # noqa: SIM115
    proc = subprocess.Popen(list(argv), env=ros_env(domain, **extra_env), stdout=out,
                            stderr=subprocess.STDOUT)
    try:
        yield proc
    finally:
        stop(proc)
        if log:
            out.close()  # type: ignore[union-attr]


class Harness:
    """The test's own rclpy context, node and single-threaded executor on one domain."""

    def __init__(self, domain: int, name: str = 'test_harness') -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate: Callable[[], Any], timeout: float = 10.0) -> Any:
        """Spin until ``predicate()`` is truthy and return it; raise on timeout."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            result = predicate()
            if result:
                return result
            self.executor.spin_once(timeout_sec=0.05)
        raise TimeoutError(f'condition not met within {timeout} s')

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds`` of wall time."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()

    def __enter__(self) -> Harness:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
