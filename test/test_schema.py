"""The parameter schema: one declaration gives validation, flat names and the node's specs."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pytest

from llrr_sim import schema
from llrr_sim.parameters import format_help
from llrr_sim.schema import COUNT, NONNEGATIVE, POSITIVE, Kind, ParameterError, declare


@dataclass(frozen=True)
class Motor:
    gain: float = declare(2.0, 'N m/A', POSITIVE, 'torque per ampere')
    limits: tuple[float, float, float] = declare((1.0, 2.0, 3.0), 'A', NONNEGATIVE,
                                                 'per joint', name='limit.current')

    def __post_init__(self) -> None:
        schema.validate(self)


@dataclass(frozen=True)
class Robot:
    mode: str = declare('fast', '', schema.one_of(('fast', 'slow')), 'how', read_only=True)
    left: Motor = Motor()
    right: Motor = field(default_factory=lambda: Motor(gain=3.0))
    count: int = declare(1, '1', COUNT, 'how many')

    def __post_init__(self) -> None:
        schema.validate(self)


def test_flat_names_in_field_order_nested_groups_in_place():
    assert list(schema.to_flat(Robot())) == [
        'mode', 'left.gain', 'left.limit.current', 'right.gain', 'right.limit.current', 'count']
    assert schema.to_flat(Robot())['right.gain'] == 3.0  # the instance's values
    assert schema.to_flat(Robot())['left.limit.current'] == [1.0, 2.0, 3.0]  # a ROS array
    assert schema.flat_names(Motor(), 'm.') == {'m.gain', 'm.limit.current'}


def test_from_flat_types_values_and_ignores_other_names():
    robot = schema.from_flat({'right.gain': 5, 'left.limit.current': [0, 1, 2], 'other': 1},
                             Robot())
    assert robot.right.gain == 5.0 and type(robot.right.gain) is float
    assert robot.left.limits == (0.0, 1.0, 2.0) and robot.left.gain == 2.0
    assert schema.from_flat(schema.to_flat(robot), Robot()) == robot


@pytest.mark.parametrize(('values', 'message'), [
    ({'right.gain': 0.0}, "parameter 'right.gain' = 0.0: must be > 0"),
    ({'right.gain': math.nan}, "'right.gain' = nan: must be finite"),
    ({'left.gain': 'big'}, "'left.gain' = 'big': must be a number"),
    ({'left.limit.current': [1.0, -1.0, 0.0]}, "'left.limit.current' = [1.0, -1.0, 0.0]: "
                                                'must be >= 0'),
    ({'left.limit.current': [1.0, 2.0]}, 'must be a list of 3 numbers'),
    ({'mode': 'medium'}, "'mode' = 'medium': must be one of fast, slow"),
    ({'count': 0}, "'count' = 0: must be an integer >= 1"),
    ({'count': 1.5}, "'count' = 1.5: must be an integer"),
])
def test_a_bad_value_is_named_by_its_flat_name_with_the_rule(values, message):
    with pytest.raises(ParameterError) as caught:
        schema.from_flat(values, Robot())
    assert message in str(caught.value)


def test_specs_carry_the_declaration_to_ros_and_help():
    specs = {spec.name: spec for spec in schema.specs(Robot())}
    assert specs['mode'].kind is Kind.STRING and specs['mode'].read_only
    assert specs['left.limit.current'].kind is Kind.DOUBLE_ARRAY
    assert specs['left.limit.current'].length == 3 and specs['left.limit.current'].minimum == 0.0
    assert specs['count'].kind is Kind.INTEGER and specs['count'].minimum == 1
    assert specs['right.gain'].default == 3.0 and specs['right.gain'].minimum is None
    # A ROS value is checked against the same rule as a params file's.
    with pytest.raises(ParameterError, match="'right.gain' = -1.0: must be > 0"):
        specs['right.gain'].check(-1.0)
    text = format_help(tuple(specs.values()))
    assert '  right.gain: double [N m/A], default 3, > 0\n      torque per ampere' in text
    assert "  mode: string, default 'fast', one of fast, slow, read-only" in text
