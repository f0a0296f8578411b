"""llrr trial on real Dask clusters (TCP on 127.0.0.1): same rows whatever the workers, no row
lost or doubled when a worker dies or the command is stopped and run again."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import psutil
import pytest
import yaml
from distributed import Client

from llrr_sim import loader
from llrr_sim.control.batch import ExerciseCase, run_batch
from llrr_sim.trials.engine import local_cluster, run_study
from llrr_sim.trials.sampling import run_seeds
from llrr_sim.trials.spec import load_study
from llrr_sim.trials.store import METRIC_COLUMNS, read_results

CONFIG = Path(__file__).resolve().parents[1] / 'config'
# A short ankle exercise (10 deg, one repetition, 2.7 s simulated) on robots whose masses
# and friction vary, with and without feedforward, with a strict and a loose error limit:
# some runs complete, some end in a tracking-error fault.
STUDY = {
    'fixed': {'params': [str(CONFIG / 'llrr.yaml'), str(CONFIG / 'cpm_ankle.yaml')],
              'set': {'exercise.repetitions': 1,
                      'exercise.start_posture': [-1.0471975511965976, -0.5235987755982988,
                                                 1.5707963267948966],
                      'exercise.end_posture': [-1.0471975511965976, -0.5235987755982988, 1.75],
                      'exercise.hold_time': 0.1,
                      'knee.initial_position': -0.5235987755982988}},
    'varied': {'controller.feedforward': ['none', 'model'],
               'hip.mass': {'distribution': 'uniform', 'low': 2.0, 'high': 9.0},
               'knee.mass': {'distribution': 'normal', 'mean': 3.1, 'sd': 0.5, 'low': 2.0,
                             'high': 4.5},
               'ankle.coulomb_friction': {'distribution': 'uniform', 'low': 0.5, 'high': 0.9},
               'safety.max_tracking_error': [0.002, 0.1]},
    'sampling': {'method': 'sobol', 'runs': 64, 'seed': 7},
    'chunk_size': 4,
}
# The same study, long enough to be stopped or to lose a worker mid-way on an idle machine:
# a Sobol sequence's first 64 points are the 64-run study's, so its first rows are known.
LONG = {**STUDY, 'sampling': {'method': 'sobol', 'runs': 256, 'seed': 7}, 'chunk_size': 2}
LONG_CHUNKS = 128


def write(folder, spec):
    path = folder / 'study.yaml'
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


@pytest.fixture(scope='module')
def study_file(tmp_path_factory):
    return write(tmp_path_factory.mktemp('study'), STUDY)


@pytest.fixture(scope='module')
def long_file(tmp_path_factory):
    return write(tmp_path_factory.mktemp('long'), LONG)


@pytest.fixture(scope='module')
def cluster():
    """Two worker processes on 127.0.0.1, started once for the tests below."""
    with local_cluster(2) as two:
        yield two


@pytest.fixture(scope='module')
def expected(study_file):
    """The 64 runs done here, one batch, settings from the files: no Dask, no store."""
    study = load_study(study_file)
    inputs = study.inputs(study.unit_design())
    cases = []
    for run in range(study.total_runs):
        settings = loader.load(
            study.fixed, study.assignments({name: inputs[name][run] for name in inputs}))
        cases.append(ExerciseCase(settings.plant.params, settings.control,
                                  settings.plant.integration_step))
    outcomes = run_batch(cases)
    frame = pd.DataFrame({name: list(column) for name, column in inputs.items()})
    for index, joint in enumerate(('hip', 'knee', 'ankle')):
        for metric in ('rms_error', 'max_error', 'peak_current'):
            frame[f'{joint}.{metric}'] = [getattr(o, metric)[index] for o in outcomes]
    frame['completed'] = [o.completed for o in outcomes]
    frame['safety_events'] = [','.join(o.event_kinds) for o in outcomes]
    frame['supply_energy'] = [o.supply_energy for o in outcomes]
    return frame


class Terminal(io.StringIO):
    def isatty(self):
        return True


def assert_rows(results, expected, runs=64):
    assert list(results['run']) == list(range(runs))  # each run once, in order
    first = results[[*expected.columns]].iloc[:len(expected)]
    pd.testing.assert_frame_equal(first, expected, check_exact=True, check_dtype=False)


def test_one_worker_and_two_workers_give_the_same_rows_bit_for_bit(study_file, tmp_path,
                                                                    expected, cluster):
    study = load_study(study_file)
    one = run_study(study, tmp_path / 'one', workers=1)
    terminal = Terminal()
    two = run_study(study, tmp_path / 'two', scheduler=cluster.scheduler_address,
                    progress=terminal)
    lines = terminal.getvalue().split('\r')
    assert len(lines) == 1 + 16 and lines[-1].startswith('llrr trial: 64/64 runs (100%), ')
    assert 'runs/s, ETA' in lines[1] and lines[-1].endswith('\n')
    assert (one.ran, two.ran, one.chunks) == (16, 16, 16)
    rows_one, rows_two = read_results(tmp_path / 'one'), read_results(tmp_path / 'two')
    pd.testing.assert_frame_equal(rows_one, rows_two, check_exact=True)
    assert_rows(rows_two, expected)
    assert 0 < rows_two['completed'].sum() < 64
    assert (rows_two['safety_events'] == 'tracking_error').any()
    seeds = rows_two['seed']
    assert seeds.is_unique and seeds.dtype == np.int64
    assert list(rows_two.columns[:7]) == ['run', 'seed', *study.names]
    assert all(name in rows_two for name in METRIC_COLUMNS)


def test_rows_seeds_derive_from_the_study_seed_and_a_finished_study_runs_nothing_again(
        tmp_path, cluster):
    def run(seed, name):
        spec = {**STUDY, 'sampling': {'method': 'lhs', 'runs': 6, 'seed': seed}, 'chunk_size': 2}
        folder = tmp_path / name
        folder.mkdir()
        summary = run_study(load_study(write(folder, spec)), folder / 'out',
                            scheduler=cluster.scheduler_address)
        assert (summary.ran, summary.skipped) == (3, 0)
        return folder / 'out'

    first, same, other = run(7, 'first'), run(7, 'same'), run(8, 'other')
    seeds = list(read_results(first)['seed'])
    assert seeds == list(read_results(same)['seed'])  # the same study seed: the same seeds
    assert not set(seeds) & set(read_results(other)['seed'])  # another: none of them
    assert seeds == list(run_seeds(7, np.arange(6)))  # each from the study's seed and its run
    # Run again, the study is finished: nothing runs, no file is written again.
    files, rows = _files(first), read_results(first)
    again = run_study(load_study(tmp_path / 'first' / 'study.yaml'), first,
                      scheduler=cluster.scheduler_address)
    assert (again.ran, again.skipped) == (0, 3)
    assert _files(first) == files
    pd.testing.assert_frame_equal(read_results(first), rows, check_exact=True)


def test_a_worker_killed_mid_study_loses_no_row_and_doubles_none(long_file, tmp_path,
                                                                 expected, cluster):
    study = load_study(long_file)
    with Client(cluster) as client:
        workers = client.run(os.getpid)
        assert len(workers) == 2
        assert all(address.startswith('tcp://127.0.0.1:') for address in workers)
        assert cluster.scheduler_address.startswith('tcp://127.0.0.1:')
        assert cluster.dashboard_link.startswith('http://127.0.0.1:')
        done = {}
        thread = threading.Thread(target=lambda: done.update(summary=run_study(
            study, tmp_path / 'out', scheduler=cluster.scheduler_address)))
        thread.start()
        _wait_for_chunks(tmp_path / 'out', 1, thread.is_alive)
        os.kill(next(iter(workers.values())), signal.SIGKILL)
        written = len(_files(tmp_path / 'out'))
        thread.join(timeout=120)
        assert not thread.is_alive()
        assert written < LONG_CHUNKS / 2  # the worker died with most of the study to run
        assert client.run(os.getpid) != workers  # the nanny started a new one
    assert done['summary'].ran == LONG_CHUNKS
    assert_rows(read_results(tmp_path / 'out'), expected, runs=256)


def _trial(study_file, folder):
    return subprocess.Popen(
        [sys.executable, '-m', 'llrr_sim.cli.main', 'trial', str(study_file), '-o',
         str(folder), '--workers', '1'], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, start_new_session=True)


def _wait_for_chunks(folder, count, running, timeout=90):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and running():
        if len(list((folder / 'chunks').glob('chunk-*.parquet'))) >= count:
            return
        time.sleep(0.01)
    raise AssertionError(f'no {count} chunks in {timeout} s')


def _files(folder):
    return {path.name: (path.stat().st_ino, path.stat().st_mtime_ns)
            for path in (folder / 'chunks').glob('chunk-*.parquet')}


def test_a_stopped_study_resumes_without_running_a_finished_chunk_again(long_file, tmp_path,
                                                                        expected):
    folder = tmp_path / 'out'
    process = _trial(long_file, folder)
    try:
        _wait_for_chunks(folder, 2, lambda: process.poll() is None)
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)
        assert process.returncode == 130, err
        assert err.count('\n') == 1 and 'interrupted with' in err and 'resume' in err, err
        first = _files(folder)
        assert 2 <= len(first) < LONG_CHUNKS
        # Killed outright this time (no clean-up at all), after one more chunk.
        process = _trial(long_file, folder)
        _wait_for_chunks(folder, len(first) + 1, lambda: process.poll() is None)
        os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=10)
    finally:
        if process.poll() is None:
            process.kill()
        with pytest.raises(ProcessLookupError):  # its workers went with it, or go now
            for _ in range(50):
                os.killpg(process.pid, signal.SIGKILL)
                time.sleep(0.1)
    second = _files(folder)
    assert len(second) < LONG_CHUNKS
    assert {name: second[name] for name in first} == first  # not written again
    summary = run_study(load_study(long_file), folder, workers=1)
    assert summary.skipped == len(second) and summary.ran == LONG_CHUNKS - len(second)
    assert {name: _files(folder)[name] for name in second} == second
    assert_rows(read_results(folder), expected, runs=256)


@dataclass
class HandStartedCluster:
    client: Client
    pids: list[int]  # the scheduler's and the worker's command (its nanny and worker below)


@pytest.fixture()
def command_line_cluster(tmp_path):
    """A scheduler and one worker started the way docs/trials.md says, on 127.0.0.1.

    ``--host`` covers the scheduler's and the nanny's TCP servers only: each process also
    runs an HTTP server (dashboard, health, metrics; on 0.0.0.0 unless told, the
    scheduler's on port 8787), which ``--dashboard-address`` binds (port 0: a free one).
    """
    dask = [sys.executable, '-m', 'dask']
    address_file = tmp_path / 'scheduler.json'
    common = {'stdout': subprocess.DEVNULL, 'stderr': subprocess.DEVNULL,
              'start_new_session': True}
    loopback = ['--host', '127.0.0.1', '--no-dashboard', '--dashboard-address', '127.0.0.1:0']
    processes = [subprocess.Popen(
        [*dask, 'scheduler', *loopback, '--port', '0', '--scheduler-file', str(address_file)],
        **common)]
    try:
        deadline = time.monotonic() + 60
        while not address_file.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        processes.append(subprocess.Popen(
            [*dask, 'worker', '--scheduler-file', str(address_file), *loopback,
             '--nthreads', '1', '--nworkers', '1'], **common))
        with Client(scheduler_file=str(address_file), timeout=60) as client:
            client.wait_for_workers(1, timeout=60)
            yield HandStartedCluster(client, [process.pid for process in processes])
    finally:
        for process in reversed(processes):
            os.killpg(process.pid, signal.SIGTERM)
            process.wait(timeout=30)


def listening_sockets(pids):
    """``(pid, address, port)`` of every TCP socket listening in ``pids`` and their children."""
    processes = [psutil.Process(pid) for pid in pids]
    processes += [child for process in list(processes) for child in process.children(True)]
    return sorted({(process.pid, *connection.laddr) for process in processes
                   for connection in process.net_connections('tcp')
                   if connection.status == psutil.CONN_LISTEN})


def assert_on_loopback_only(pids, servers):
    """At least ``servers`` sockets listen in ``pids``, each on 127.0.0.1."""
    sockets = listening_sockets(pids)
    assert len(sockets) >= servers, sockets
    assert [s for s in sockets if s[1] != '127.0.0.1'] == [], sockets


def test_no_process_of_a_hand_started_cluster_listens_off_loopback(command_line_cluster):
    # The scheduler's TCP and HTTP servers, the nanny's TCP, the worker's TCP and HTTP.
    assert_on_loopback_only(command_line_cluster.pids, servers=5)


def test_no_process_of_the_local_cluster_listens_off_loopback(cluster):
    # This process holds the scheduler (TCP, HTTP) and the 2 nannies (TCP), the 2 worker
    # processes their TCP and HTTP servers: what `llrr trial` starts (trials/engine.py).
    assert len(cluster.workers) == 2
    assert_on_loopback_only([os.getpid()], servers=4 + 2 * 2)


def test_the_command_runs_unchanged_on_a_cluster_started_by_hand(study_file, tmp_path,
                                                                 expected, command_line_cluster):
    client = command_line_cluster.client
    address = client.scheduler.address
    assert address.startswith('tcp://127.0.0.1:')
    assert all(worker.startswith('tcp://127.0.0.1:')
               for worker in client.scheduler_info()['workers'])
    done = subprocess.run(
        [sys.executable, '-m', 'llrr_sim.cli.main', 'trial', str(study_file), '-o',
         str(tmp_path / 'out'), '--scheduler', address], capture_output=True, text=True,
        timeout=300)
    assert done.returncode == 0, done.stderr
    assert_rows(read_results(tmp_path / 'out'), expected)
    # The chunks ran on that worker, not on a local cluster of the command's own.
    executed = client.run(lambda dask_worker: dask_worker.state.executed_count)
    assert list(executed.values()) == [16]


@pytest.mark.parametrize('point', ['folder', 'chunk'])
def test_ctrl_c_at_the_terminal_prints_one_line_and_the_study_resumes(long_file, tmp_path,
                                                                      expected, point):
    """SIGINT to the whole process group (the workers too), as a terminal sends it, again
    and again until the command exits: while the cluster starts (the folder exists, no
    chunk yet) or while it runs. One line, status 130, then the same command finishes."""
    folder = tmp_path / 'out'
    process = _trial(long_file, folder)
    try:
        if point == 'chunk':
            _wait_for_chunks(folder, 1, lambda: process.poll() is None)
        else:
            while not folder.exists() and process.poll() is None:
                time.sleep(0.01)
        while process.poll() is None:
            os.killpg(process.pid, signal.SIGINT)
            time.sleep(0.2)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, err
    assert err.count('\n') == 1 and 'Traceback' not in err, err
    assert err.startswith('llrr trial: ') and 'interrupted' in err, err
    summary = run_study(load_study(long_file), folder, workers=1)
    assert summary.ran + summary.skipped == LONG_CHUNKS
    assert_rows(read_results(folder), expected, runs=256)
