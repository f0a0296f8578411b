import math
from pathlib import Path

import numpy as np
import pytest

from llrr_sim.model.errors import ParameterError
from llrr_sim.model.params import PlantParams, from_flat, known_names, to_flat
from llrr_sim.paramfile import ParamsFileError, load_params_files

CONFIG = Path(__file__).resolve().parents[1] / 'config'


# Table 2 of the paper, typed by hand from the printed table: symbol, our name, joints 1-3.
TABLE_2 = [
    ('m_i [kg]', 'mass', (3.2, 3.1, 0.25)),
    ('L_i [m]', 'length', (0.4, 0.48, 0.33)),
    ('a_i [m]', 'com_distance', (0.2, 0.24, 0.165)),
    ('F_s [N m]', 'static_friction', (0.9, 0.9, 0.9)),
    ('F_c [N m]', 'coulomb_friction', (0.8, 0.8, 0.8)),
    ('b_i [N m s/rad]', 'viscous_friction', (1.2, 1.2, 1.2)),
    ('K_m [N m/A]', 'torque_constant', (0.08, 0.08, 0.08)),
    ('K_e [V s/rad]', 'back_emf_constant', (0.287, 0.287, 0.287)),
    ('L_m [H]', 'inductance', (0.0026, 0.0026, 0.0026)),
    ('R_m [ohm]', 'resistance', (1.2, 1.2, 1.2)),
    ('I_m [kg m^2]', 'rotor_inertia', (0.000025, 0.000025, 0.000025)),
    ('K_g', 'gear_ratio', (19.0, 19.0, 19.0)),
    # Table 1: all joint axes parallel, alpha_i = d_i = 0, theta_i the joint angle.
    ('alpha_i', 'dh_alpha', (0.0, 0.0, 0.0)),
    ('d_i', 'dh_d', (0.0, 0.0, 0.0)),
    ('theta_i offset', 'dh_theta_offset', (0.0, 0.0, 0.0)),
]


@pytest.mark.parametrize(('symbol', 'name', 'expected'), TABLE_2, ids=[r[1] for r in TABLE_2])
def test_config_file_holds_the_papers_table_2(symbol, name, expected):
    values = load_params_files([CONFIG / 'llrr.yaml'])
    in_file = tuple(values[f'{joint}.{name}'] for joint in ('hip', 'knee', 'ankle'))
    assert in_file == expected, symbol
    assert tuple(getattr(j, name) for j in from_flat(values).joints) == expected, symbol
    assert tuple(getattr(j, name) for j in PlantParams().joints) == expected, symbol


def test_config_file_holds_gravity_supply_and_the_documented_ranges():
    values = load_params_files([CONFIG / 'llrr.yaml'])
    assert values['gravity'] == [0.0, -9.81, 0.0]  # the paper's y axis points up
    assert values['supply_voltage'] == 24.0 and values['limits_enabled'] is True
    degrees = {joint: [math.degrees(values[f'{joint}.{field}'])
                       for field in ('position_min', 'position_max', 'initial_position')]
               for joint in ('hip', 'knee', 'ankle')}
    np.testing.assert_allclose(degrees['hip'], [-110.0, 30.0, -90.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(degrees['knee'], [-135.0, 5.0, 0.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(degrees['ankle'], [40.0, 110.0, 90.0], rtol=0, atol=1e-12)
    assert from_flat(values) == PlantParams()
    assert sorted(set(values) - known_names()) == [
        'command_timeout', 'integration_step', 'publish_rate', 'real_time_factor']


def test_overlay_file_overrides_in_order():
    values = load_params_files([CONFIG / 'llrr.yaml', CONFIG / 'paper_fig5.yaml'])
    params = from_flat(values)
    assert not params.limits_enabled
    assert [j.initial_position for j in params.joints] == [0.0, 0.0, 0.0]
    assert params.hip.mass == 3.2


def test_flat_round_trip():
    params = from_flat({'knee.mass': 2.5, 'gravity': [0.0, 0.0, 0.0]})
    assert from_flat(to_flat(params)) == params
    assert params.knee.mass == 2.5 and params.gravity == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(('values', 'message'), [
    ({'hip.mass': -1.0}, "'hip.mass' = -1.0: must be > 0"),
    ({'knee.length': 0.0}, "'knee.length' = 0.0: must be > 0"),
    ({'ankle.resistance': math.nan}, "'ankle.resistance' = nan: must be finite"),
    ({'hip.inductance': math.inf}, 'must be finite'),
    ({'knee.com_distance': 0.5}, 'must lie within the link'),
    ({'hip.com_distance': -0.1}, 'must be >= 0'),
    ({'ankle.coulomb_friction': 1.0}, 'must not exceed static_friction'),
    ({'hip.gear_ratio': 'nineteen'}, 'must be a number'),
    ({'hip.mass': True}, 'must be a number'),
    ({'gravity': [0.0, -9.81]}, 'must be a list of 3 numbers'),
    ({'gravity': 'down'}, 'must be a list of 3 numbers'),
    ({'limits_enabled': 'yes'}, 'must be a boolean'),
    ({'supply_voltage': 0.0}, "'supply_voltage' = 0.0: must be > 0"),
    ({'ankle.initial_position': 0.0}, 'while limits_enabled is true'),
    ({'knee.position_min': 1.0, 'knee.position_max': 0.5}, 'must be below position_max'),
])
def test_invalid_values_are_refused_with_name_value_and_rule(values, message):
    with pytest.raises(ParameterError, match='parameter') as caught:
        from_flat(values)
    assert message in str(caught.value)


def test_initial_position_outside_limits_is_fine_when_limits_are_off():
    params = from_flat({'ankle.initial_position': 0.0, 'limits_enabled': False})
    assert params.ankle.initial_position == 0.0


def test_params_file_errors_are_clear(tmp_path):
    with pytest.raises(ParamsFileError, match='cannot read'):
        load_params_files([tmp_path / 'missing.yaml'])
    bad = tmp_path / 'bad.yaml'
    bad.write_text('a: [1, 2\n')
    with pytest.raises(ParamsFileError, match='not valid YAML'):
        load_params_files([bad])
    other = tmp_path / 'other.yaml'
    other.write_text('some_node:\n  ros__parameters: {x: 1}\n')
    with pytest.raises(ParamsFileError, match="no section for node 'llrr_plant'"):
        load_params_files([other])


def test_a_misshapen_section_of_another_node_is_refused_as_rcl_refuses_the_file(tmp_path):
    # A file is parsed whole, once: a section without ros__parameters is an error for every
    # node that reads the file, not only for the node it names.
    path = tmp_path / 'both.yaml'
    path.write_text('llrr_plant:\n  ros__parameters: {hip.mass: 3.0}\n'
                    'llrr_recorder:\n  topics: [a]\n')
    with pytest.raises(ParamsFileError, match="section 'llrr_recorder' has no ros__parameters"):
        load_params_files([path])
