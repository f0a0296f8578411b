"""The twin's ROS-free parts: pacing, command hold, parameter specs and validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from llrr_sim.model.errors import ParameterError
from llrr_sim.model.params import flat_defaults
from llrr_sim.patient import known_names as patient_names
from llrr_sim.schema import Kind
from llrr_sim.twin.commands import CommandHold, Verdict
from llrr_sim.twin.config import PARAMETER_SPECS, build_config
from llrr_sim.twin.pacing import FULL_SPEED, Pacer

MS = 1_000_000
STEP_NS = 500_000


def test_pacer_owes_whole_steps_and_catches_up_late_ticks():
    pacer = Pacer(STEP_NS, 1.0, now_ns=5 * MS, steps=0)
    assert pacer.owed(5 * MS, 0) == 0
    assert pacer.owed(6 * MS - 1, 0) == 1  # 0.999999 ms: one whole step, not two
    assert pacer.owed(15 * MS, 0) == 20
    assert pacer.owed(115 * MS, 20) == 220 - 20  # a 100 ms late tick is caught up
    pacer.rebase(200 * MS, 220, real_time_factor=2.0)
    assert pacer.owed(210 * MS, 220) == 40


def test_pacer_never_drifts_over_a_long_irregular_run():
    rng = np.random.default_rng(1)
    pacer = Pacer(MS, 1.0, now_ns=0, steps=0)
    now, steps = 0, 0
    while now < 60_000 * MS:
        now += int(rng.uniform(0.2, 30.0) * MS)
        steps += pacer.owed(now, steps)
    assert steps == now // MS  # 1 ms steps: exactly the whole milliseconds elapsed
    assert 0 <= pacer.lag_ns(now, steps) < MS


def test_full_speed_owes_every_tick_the_most_and_lags_never():
    pacer = Pacer(MS, 0.0, now_ns=0, steps=0)
    assert pacer.owed(0, 0) == pacer.owed(10**12, 5) == FULL_SPEED
    assert pacer.lag_ns(10**12, 0) == 0
    assert pacer.due_ns(10**9) == 0  # every step is due at once


@pytest.mark.parametrize('factor', [1.0, 0.5, 2.0, 1 / 3, 0.1234567])
def test_due_is_the_first_clock_time_that_owes_the_step(factor):
    pacer = Pacer(STEP_NS, factor, now_ns=7 * MS, steps=40)
    assert pacer.due_ns(40) == 7 * MS and pacer.due_ns(30) < 7 * MS  # owed already
    for target in (41, 60, 1000, 123_457):
        due = pacer.due_ns(target)
        assert pacer.owed(due, 40) == target - 40  # owed then, not a step more
        assert pacer.owed(due - 1, 40) == target - 41  # and not a nanosecond earlier


def test_command_hold_watchdog_rejection_and_clamp_report():
    hold = CommandHold(timeout_ns=500 * MS, supply_voltage=24.0)
    np.testing.assert_array_equal(hold.timed_out(0), [True, True, True])  # nothing yet
    assert hold.receive(0, 10.0, 1000 * MS) is Verdict.ACCEPTED
    assert hold.receive(1, -1e9, 1000 * MS) is Verdict.OVER_SUPPLY
    assert hold.receive(0, math.nan, 1200 * MS) is Verdict.REJECTED
    assert hold.receive(0, math.inf, 1200 * MS) is Verdict.REJECTED
    np.testing.assert_array_equal(hold.held(1400 * MS), [10.0, -1e9, 0.0])
    # What the motors get: clamped once, on receipt, to the supply (and flagged).
    np.testing.assert_array_equal(hold.applied[0], [10.0, -24.0, 0.0])
    np.testing.assert_array_equal(hold.applied[1], [False, True, False])
    hold.supply_voltage = 12.0  # a new supply clamps the held commands again
    hold.held(1400 * MS)
    np.testing.assert_array_equal(hold.applied[0], [10.0, -12.0, 0.0])
    np.testing.assert_array_equal(hold.held(1500 * MS), [10.0, -1e9, 0.0])  # not older
    np.testing.assert_array_equal(hold.held(1500 * MS + 1), [0.0, 0.0, 0.0])  # rejected: no feed
    np.testing.assert_array_equal(hold.applied[1], [False, False, False])  # timed out: 0 V
    assert hold.receive(2, 5.0, 1700 * MS) is Verdict.ACCEPTED
    np.testing.assert_array_equal(hold.held(1700 * MS), [0.0, 0.0, 5.0])
    np.testing.assert_array_equal(hold.held(2200 * MS), [0.0, 0.0, 5.0])
    np.testing.assert_array_equal(hold.held(2200 * MS + 1), [0.0, 0.0, 0.0])
    hold.timeout_ns = 0
    np.testing.assert_array_equal(hold.held(10**12), [10.0, -1e9, 5.0])


def test_every_model_field_is_a_declared_parameter_once():
    declared = [spec.name for spec in PARAMETER_SPECS]
    assert len(declared) == len(set(declared))
    assert set(flat_defaults()) <= set(declared)
    node = set(declared) - set(flat_defaults()) - patient_names()
    assert node == {'integration_step', 'publish_rate', 'command_timeout', 'real_time_factor',
                    'start_paused', 'step_count'}
    specs = {spec.name: spec for spec in PARAMETER_SPECS}
    assert specs['hip.viscous_friction'].minimum == 0.0
    assert specs['hip.mass'].minimum is None  # > 0 is the config's rule, not a range's
    assert specs['integration_step'].read_only and not specs['hip.mass'].read_only
    assert specs['knee.mass'].unit == 'kg' and 'link mass' in specs['knee.mass'].description
    assert specs['gravity'].kind is Kind.DOUBLE_ARRAY and specs['step_count'].kind is Kind.INTEGER
    for spec in PARAMETER_SPECS:
        assert spec.check(spec.default) == spec.default, spec.name


@pytest.mark.parametrize(('change', 'message'), [
    ({'publish_rate': 300.0}, 'must be a whole number of integration steps'),
    ({'publish_rate': 3000.0}, 'must be a whole number'),
    ({'command_timeout': -1.0}, "'command_timeout' = -1.0: must be >= 0"),
    ({'real_time_factor': math.inf}, 'must be finite'),
    ({'step_count': 0}, 'must be an integer >= 1'),
    ({'hip.inductance': 1e-5}, 'L/R'),  # too fast a motor for the integration step
])
def test_build_config_refuses(change, message):
    values = {**flat_defaults(), 'integration_step': 0.0005, **change}
    with pytest.raises(ParameterError, match=message):
        build_config(values)


def test_build_config_applies_the_settings_in_integer_nanoseconds():
    config = build_config({**flat_defaults(), 'integration_step': 0.0005,
                           'publish_rate': 1000.0, 'real_time_factor': 2.0,
                           'command_timeout': 0.3})
    settings = config.settings
    assert settings.steps_per_publish == 2
    assert (settings.step_ns, settings.command_timeout_ns) == (500_000, 300 * MS)
    assert settings.publish_period_ns == MS
