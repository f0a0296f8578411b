"""Test-wide settings: DDS stays on this machine, on a domain of this test run."""

import os
import signal
import sys

from rosharness import DOMAINS_VARIABLE, domain_range, worker_domains

# Network rule: set before anything loads rclpy, also inherited by every node subprocess.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
os.environ['AMENT_PREFIX_PATH'] = os.pathsep.join(
    p for p in (sys.prefix, os.environ.get('AMENT_PREFIX_PATH')) if p)
os.environ.setdefault('MPLBACKEND', 'Agg')
# pytest-xdist worker gwN: its own share of the run's domains, inherited by its nodes.
if 'PYTEST_XDIST_WORKER' in os.environ:
    _share = worker_domains(domain_range(), int(os.environ['PYTEST_XDIST_WORKER'][2:]),
                            int(os.environ['PYTEST_XDIST_WORKER_COUNT']))
    os.environ[DOMAINS_VARIABLE] = f'{_share.start}-{_share[-1]}'
    os.environ['ROS_DOMAIN_ID'] = str(_share.start)
# A shell starts a background job (`nohup ... &` in a CI script) with SIGINT ignored, and an
# ignored signal stays ignored across exec: every node and `llrr` child would then ignore the
# Ctrl-C the tests send them and hang. A handler (unlike SIG_IGN) is reset by exec.
signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_sessionstart(session):
    """Load the kernels from numba's cache, or compile them, before any node starts.

    A node subprocess started on a cold cache would spend its first ~40 s compiling, longer
    than the integration tests wait for its first message (``./dev`` warms the cache at
    installation; this covers kernels edited since).
    """
    from llrr_sim.warmup import ensure_all_compiled

    terminal = session.config.pluginmanager.get_plugin('terminalreporter')
    ensure_all_compiled(lambda note: terminal.write_line(f'conftest: {note} ...') if terminal
                    else None)


#: The modules that take a minute or more (a cold compile, live recordings, a loop stepped
#: through services), first: pytest-xdist hands whole modules out in this order, so the two
#: workers do not wait for one of these at the end.
SLOW_FIRST = ('test_controller_model.py', 'test_cold_start.py', 'test_identify_live.py',
              'test_pub_recording.py', 'test_control_node.py', 'test_shadow_replay.py')


def pytest_collection_modifyitems(session, config, items):
    """Put the modules of :data:`SLOW_FIRST` first, in its order; the rest keep theirs."""
    def rank(item):
        name = item.path.name
        return SLOW_FIRST.index(name) if name in SLOW_FIRST else len(SLOW_FIRST)

    items.sort(key=rank)  # stable: the order within each module stays


def pytest_collection_finish(session):
    """Start the cold-cache demo of ``test_cold_start`` now, if it is among the tests to run.

    Its compile then overlaps the tests before it instead of adding a minute to the suite.
    Not on an xdist worker, which does not know yet whether it will run that test; the test
    then starts the demo itself while the other worker goes on.
    """
    if 'PYTEST_XDIST_WORKER' in os.environ:
        return
    for item in session.items:
        demo_class = getattr(item.module, 'ColdDemo', None)
        if demo_class is not None:
            session.config.stash[item.module.COLD_DEMO] = demo_class.start()
            return


def pytest_sessionfinish(session):
    """Stop the cold-cache demo if the session ends before its test collected it."""
    for item in session.items:
        key = getattr(item.module, 'COLD_DEMO', None)
        if key is not None and key in session.config.stash:
            session.config.stash[key].stop()
            return
