"""Shared helpers for tests that talk to nodes running as separate processes.

Each test gets a DDS domain of its own (:func:`fresh_domain`), nodes run as subprocesses
(:func:`node_process`) and the test side uses its own rclpy ``Context`` and executor
(:class:`Harness`), spun until a predicate holds or a deadline passes.
"""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
_domains = itertools.count()


def fresh_domain() -> int:
    """Return a DDS domain id not used before by this test run (in 1..232)."""
    return 1 + (os.getpid() * 7 + next(_domains)) % 232


def ros_env(domain: int, **extra: str) -> dict[str, str]:
    """Return the environment for a node subprocess on ``domain`` (network rule included)."""
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(domain),
               PYTHONUNBUFFERED='1', **extra)
    return env


def script(name: str) -> str:
    """Return the path of console script ``name`` installed beside this interpreter."""
    return str(Path(sys.executable).with_name(name))


@contextmanager
def node_process(argv: Sequence[str], domain: int, *, log: Path | None = None,
                 **extra_env: str) -> Iterator[subprocess.Popen[bytes]]:
    """Run ``argv`` on ``domain``; on exit send SIGINT, then SIGKILL after 10 s."""
    out = open(log, 'wb') if log else subprocess.DEVNULL  # noqa: SIM115
    proc = subprocess.Popen(list(argv), env=ros_env(domain, **extra_env), stdout=out,
                            stderr=subprocess.STDOUT)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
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
