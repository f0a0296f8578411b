"""``llrr view`` as a command: a missing extra is a runtime failure, SIGINT always stops it."""

from __future__ import annotations

import signal
import subprocess
import sys

from rosharness import ROOT, fresh_domain, ros_env

from llrr_sim.cli.main import main as llrr


def test_a_missing_view_extra_exits_1_naming_the_pip_install(monkeypatch, capsys):
    # As without foxglove-sdk: its import fails (None in sys.modules), the sink's too.
    monkeypatch.setitem(sys.modules, 'foxglove', None)
    monkeypatch.delitem(sys.modules, 'llrr_sim.scene.foxglove_sink', raising=False)
    assert llrr(['view', '--port', '0']) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1, err
    assert err.startswith('llrr view: error: needs the view extra (foxglove is missing)')
    assert "pip install 'llrr_sim[view]'" in err


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def test_kill_int_stops_a_view_started_with_sigint_ignored(tmp_path):
    # A script's `llrr view ... &` starts it with SIGINT ignored (POSIX, for background jobs
    # of a shell without job control); its own handler must still end it on `kill -INT`.
    run = tmp_path / 'run.csv'
    run.write_text('time,hip_position,knee_position,ankle_position\n'
                   '0.0,-1.0,-1.5,1.5\n1.0,-0.9,-1.2,1.5\n', encoding='utf-8')
    view = subprocess.Popen([sys.executable, '-m', 'llrr_sim.cli.main', 'view', str(run),
                             '--port', '0', '--loop'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env=ros_env(fresh_domain()), preexec_fn=_ignore_sigint)
    try:
        assert view.stdout is not None
        line = view.stdout.readline()  # printed after its handler is set, once it listens
        assert 'ws://127.0.0.1:' in line, (line, view.stderr.read() if view.stderr else '')
        view.send_signal(signal.SIGINT)
        assert view.wait(timeout=60) == 0
    finally:
        if view.poll() is None:
            view.kill()
            view.wait()
