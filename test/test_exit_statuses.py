"""One rule for every console script: a wrong invocation exits 2, a failure while running 1.

Every script of setup.py's ``console_scripts`` is run three ways: with a params file that
does not exist and with an option it does not have (both wrong invocations), and right but
failing while it runs (output to a full disk, no plant to answer, an unusable ROS
environment). Each time the error is one line that starts with the script's name.
"""

from __future__ import annotations

import os
import re
import subprocess

import pytest
from rosharness import CONFIG, ROOT, fresh_domain, ros_env, script

SETUP = ROOT / 'src' / 'llrr_sim' / 'setup.py'
MISSING = 'no-such-params.yaml'
NODES = ('llrr-plant', 'llrr-controller', 'llrr-recorder', 'llrr-replay', 'llrr-shadow')
SIMULATE = ['--voltage', 'hip=1', '--duration', '0.01']
EXERCISE = ['--params', str(CONFIG / 'llrr.yaml'), str(CONFIG / 'cpm_knee.yaml'),
            '--set', 'exercise.repetitions=1']

#: script -> (argv with a missing params file, argv with an unknown option,
#:            argv and extra environment of a run that fails).
CASES = {
    'llrr-simulate': (['--params', MISSING, *SIMULATE], [*SIMULATE, '--bogus'],
                      ([*SIMULATE, '--output', '/dev/full'], {})),
    'llrr-exercise': (['--params', MISSING], [*EXERCISE, '--bogus'],
                      ([*EXERCISE, '--output', '/dev/full'], {})),
    'llrr': (['patient', '--params', MISSING], ['reset', '--bogus'],
             (['--timeout', '1', 'reset'], {})),
    **{node: (['--ros-args', '--params-file', MISSING], ['--bogus'],
              ([], {'ROS_DOMAIN_ID': 'abc'})) for node in NODES},
}


def console_scripts() -> list[str]:
    """Return the names of setup.py's console scripts."""
    return re.findall(r"'(llrr[\w-]*) = ", SETUP.read_text(encoding='utf-8'))


def run(name: str, argv: list[str], **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([script(name), *argv], capture_output=True, text=True, timeout=120,
                          cwd=ROOT, env={**ros_env(fresh_domain()), **env})


def test_every_console_script_has_its_cases():
    assert sorted(console_scripts()) == sorted(CASES)


def one_line_error(result: subprocess.CompletedProcess[str], name: str) -> str:
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'{name}'), result.stderr
    return lines[0]


@pytest.mark.ros
@pytest.mark.parametrize('name', sorted(CASES))
def test_a_missing_params_file_and_an_unknown_option_exit_2(name):
    missing, unknown, _ = CASES[name]
    assert MISSING in one_line_error(done := run(name, missing), name)
    assert done.returncode == 2
    assert '--bogus' in one_line_error(done := run(name, unknown), name)
    assert done.returncode == 2


@pytest.mark.ros
@pytest.mark.parametrize('name', sorted(CASES))
def test_a_failure_while_running_exits_1(name):
    argv, env = CASES[name][2]
    if '/dev/full' in argv and not os.access('/dev', os.W_OK):
        pytest.skip('writing /dev/full needs a writable /dev here')
    done = run(name, argv, **env)
    assert 'error' in one_line_error(done, name)
    assert done.returncode == 1


@pytest.mark.ros
def test_the_recorder_names_the_parameter_and_its_rule():
    done = run('llrr-recorder', ['--ros-args', '-p', 'flush_interval:=-1.0'])
    assert done.returncode == 2
    assert one_line_error(done, 'llrr-recorder') == (
        "llrr-recorder: error: parameter 'flush_interval' = -1.0: must be > 0")
