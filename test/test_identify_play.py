"""``llrr excite``: a profile to a file, and ``--play`` refused without its options or a plant.

What ``--play`` records from a running plant is checked on the live module's own
recording (``test_identify_live.py``: one recording serves every live test).
"""

from __future__ import annotations

import subprocess

import pytest
from rosharness import CONFIG, ROOT, fresh_domain, ros_env, script

pytestmark = pytest.mark.ros

PLAYED = 4.0  # s of the designed profile played (a design lasts 16 s at least)


def excite(domain: int, *args: str, timeout: str = '10') -> subprocess.CompletedProcess[str]:
    result = subprocess.run([script('llrr'), '--timeout', timeout, 'excite', *args],
                            capture_output=True, text=True, timeout=120, env=ros_env(domain),
                            cwd=ROOT)
    assert 'Traceback' not in result.stderr, result.stderr
    return result


def test_excite_writes_a_profile_and_play_needs_its_options_and_a_plant(tmp_path):
    domain = fresh_domain()
    params = str(CONFIG / 'llrr.yaml')
    designed = tmp_path / 'designed.csv'
    assert excite(domain, '--params', params, '--duration', '17', '-o',
                  str(designed)).returncode == 0
    lines = designed.read_text().splitlines()
    count = int(PLAYED * 100)
    played = tmp_path / 'played.csv'
    played.write_text('\n'.join(lines[:count + 1]) + '\n')

    neither = excite(domain, '--params', params)
    assert neither.returncode == 2 and '-o' in neither.stderr and '--play' in neither.stderr

    nobody = excite(domain, '--play', '--profile', str(played), '--bag',
                    str(tmp_path / 'nobody'), timeout='2')
    assert nobody.returncode == 1
    assert nobody.stderr.count('\n') == 1 and 'llrr_plant' in nobody.stderr
    assert not (tmp_path / 'nobody').exists()
