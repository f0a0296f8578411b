"""The test harness's domain ids come from the caller, so two suites on one host stay apart."""

import pytest
from rosharness import (
    background_domain,
    domain_range,
    fresh_domain,
    held_domain,
    worker_domains,
)


def test_an_explicit_range_is_cycled_through_but_its_last_id_kept_for_the_background():
    environ = {'LLRR_TEST_DOMAINS': '51-54', 'ROS_DOMAIN_ID': '7'}
    assert domain_range(environ) == range(51, 55)
    got = [fresh_domain(environ) for _ in range(6)]
    assert sorted(got) == [51, 51, 52, 52, 53, 53] and got[:3] == got[3:]
    assert background_domain(environ) == 54
    single = {'LLRR_TEST_DOMAINS': '9-9'}
    assert fresh_domain(single) == background_domain(single) == 9


def test_otherwise_ten_ids_from_the_callers_domain_id_on():
    assert domain_range({'ROS_DOMAIN_ID': '51'}) == range(51, 61)
    assert domain_range({'ROS_DOMAIN_ID': '228'}) == range(228, 233)
    assert all(51 <= fresh_domain({'ROS_DOMAIN_ID': '51'}) <= 59 for _ in range(25))
    assert domain_range({}) == range(1, 233)


@pytest.mark.parametrize(('environ', 'message'), [
    ({'LLRR_TEST_DOMAINS': '60-51'}, "LLRR_TEST_DOMAINS='60-51': expected FIRST-LAST"),
    ({'LLRR_TEST_DOMAINS': '51'}, 'expected FIRST-LAST, 0 <= FIRST <= LAST <= 232'),
    ({'LLRR_TEST_DOMAINS': '200-240'}, 'LAST <= 232'),
    ({'ROS_DOMAIN_ID': 'x'}, "ROS_DOMAIN_ID='x': expected an id in 0..232"),
    ({'ROS_DOMAIN_ID': '-3'}, 'expected an id in 0..232'),
])
def test_a_bad_range_is_refused_with_the_variable_and_the_rule(environ, message):
    with pytest.raises(ValueError, match='expected') as caught:
        domain_range(environ)
    assert message in str(caught.value)


def test_xdist_workers_get_disjoint_shares_of_two_ids_or_more():
    domains = range(100, 110)
    shares = [worker_domains(domains, worker, 2) for worker in range(2)]
    assert shares == [range(100, 105), range(105, 110)]
    assert worker_domains(range(100, 107), 2, 3) == range(104, 106)  # the 7th id unused
    with pytest.raises(ValueError, match='give at least 6'):
        worker_domains(range(100, 105), 0, 3)


def test_a_held_id_is_not_handed_out_until_released():
    environ = {'LLRR_TEST_DOMAINS': '51-54'}  # 51-53 cycled, 54 the background's
    with held_domain(environ) as held:
        got = {fresh_domain(environ) for _ in range(6)}
        assert got == {51, 52, 53} - {held}
    assert held in {fresh_domain(environ) for _ in range(3)}
