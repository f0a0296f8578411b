"""The one loader: params files, then --set values, then the patient (llrr_sim.loader)."""

from pathlib import Path

import pytest

from llrr_sim import paramfile
from llrr_sim.loader import load, load_plant, node_config, parse_assignment
from llrr_sim.model.errors import ParameterError
from llrr_sim.model.params import PlantParams
from llrr_sim.model.simulator import DEFAULT_INTEGRATION_STEP
from llrr_sim.parameters import InputError, UnknownParameterError
from llrr_sim.paramfile import ParamsFileError, load_params_files

CONFIG = Path(__file__).resolve().parents[1] / 'config'
FIG5 = [CONFIG / 'llrr.yaml', CONFIG / 'paper_fig5.yaml']


def test_without_files_the_defaults_apply():
    settings = load_plant([])
    assert settings.params == PlantParams()
    assert settings.integration_step == DEFAULT_INTEGRATION_STEP
    assert settings.warnings == ()


def test_files_overlay_in_order_and_node_settings_are_ignored_silently():
    settings = load_plant(FIG5)
    assert not settings.params.limits_enabled
    assert [j.initial_position for j in settings.params.joints] == [0.0, 0.0, 0.0]
    assert settings.integration_step == 0.001
    assert settings.warnings == ()


def test_a_load_reads_each_file_once_for_the_plant_and_the_controller(monkeypatch):
    read = []
    original = paramfile.read_params_file
    monkeypatch.setattr(paramfile, 'read_params_file',
                        lambda path: read.append(Path(path).name) or original(path))
    files = [CONFIG / 'llrr.yaml', CONFIG / 'patient_small.yaml', CONFIG / 'cpm_knee.yaml']
    settings = load(files)
    assert read == ['llrr.yaml', 'patient_small.yaml', 'cpm_knee.yaml']
    assert settings.plant.patient.enabled and settings.control.exercise.repetitions > 0


def test_every_setting_of_the_plant_node_is_ignored_silently(tmp_path):
    path = tmp_path / 'node.yaml'
    path.write_text('/**:\n  ros__parameters:\n    start_paused: true\n    step_count: 5\n'
                    '    use_sim_time: false\n    publish_rate: 50.0\n')
    assert load_plant([path]).warnings == ()


def test_overrides_are_typed_as_yaml_and_apply_after_the_files():
    overrides = [parse_assignment(text) for text in (
        'gravity=[0.0, 0.0, 0.0]', 'limits_enabled=false', 'hip.mass=2',
        'integration_step=2.5e-4', 'knee.initial_position=-0.5')]
    settings = load_plant([CONFIG / 'llrr.yaml'], overrides)
    assert settings.params.gravity == (0.0, 0.0, 0.0)
    assert settings.params.limits_enabled is False
    assert settings.params.hip.mass == 2.0
    assert settings.params.knee.initial_position == -0.5
    assert settings.integration_step == 2.5e-4


def test_an_unknown_override_is_refused_with_close_matches():
    with pytest.raises(UnknownParameterError, match=r'--set hip\.mas: unknown parameter '
                                         r'\(did you mean hip\.mass'):
        load_plant([], [('hip.mas', 2.0)])
    with pytest.raises(InputError, match=r'unknown parameter$'):
        load_plant([], [('colour', 'red')])


def test_a_node_setting_override_is_ignored_with_a_warning():
    settings = load_plant([], [('publish_rate', 50.0)])
    assert settings.warnings == ('--set publish_rate: a plant-node setting, not used offline; '
                                 'ignored',)


def test_an_unknown_name_in_a_file_is_a_warning(tmp_path):
    path = tmp_path / 'typo.yaml'
    path.write_text('/**:\n  ros__parameters:\n    knee:\n      mas: 2.0\n')
    settings = load_plant([path])
    assert settings.params == PlantParams()
    assert settings.warnings == (
        "params file: unknown parameter 'knee.mas' ignored "
        '(did you mean knee.mass, ankle.mass, knee.inertia?)',)


@pytest.mark.parametrize(('overrides', 'message'), [
    ([('hip.mass', -1.0)], "'hip.mass' = -1.0: must be > 0"),
    ([('gravity', 0.0)], "'gravity' = 0.0: must be a list of 3 numbers"),
    ([('ankle.resistance', float('nan'))], 'must be finite'),
    ([('integration_step', 'fast')], "'integration_step' = 'fast'"),
    ([('integration_step', True)], "'integration_step' = True"),
    ([('integration_step', -1e-3)], "'integration_step' = -0.001"),
])
def test_invalid_values_are_refused_naming_the_parameter(overrides, message):
    with pytest.raises(ParameterError) as caught:
        load_plant([], overrides)
    assert message in str(caught.value)


def test_a_bad_params_file_is_refused(tmp_path):
    with pytest.raises(ParamsFileError, match='cannot read params file'):
        load_plant([tmp_path / 'missing.yaml'])


def test_assignments_take_the_ros_spelling_too():
    # ROS users type -p NAME:=VALUE; --set takes both everywhere (issue 25, item 9).
    assert parse_assignment('hip.mass:=3') == ('hip.mass', 3)
    assert parse_assignment(' gravity := [0, 0, 0]') == ('gravity', [0, 0, 0])
    assert load_plant([], [parse_assignment('hip.mass:=3')]).params.hip.mass == 3.0


def test_a_misspelt_controller_name_gets_did_you_mean():
    # 'controler' is no group at all: the suggestion must still reach the controller's names.
    with pytest.raises(UnknownParameterError, match=r'--set controler\.kp: unknown parameter '
                                                    r'\(did you mean controller\.kp'):
        load([], [('controler.kp', [1.0, 1.0, 1.0])])
    with pytest.raises(UnknownParameterError, match=r'did you mean controller\.kp'):
        load([], [('controller.kpp', [1.0, 1.0, 1.0])])


def test_a_controller_setting_given_to_a_plant_tool_is_ignored_with_a_warning():
    settings = load_plant([], [('controller.kp', [1.0, 1.0, 1.0])])
    assert settings.warnings == ('--set controller.kp: a controller setting, not used here; '
                                 'ignored',)


def test_a_file_for_neither_node_is_refused_and_one_for_the_controller_is_taken(tmp_path):
    other = tmp_path / 'other.yaml'
    other.write_text('llrr_recorder:\n  ros__parameters:\n    topics: [a]\n')
    with pytest.raises(ParamsFileError, match="no section for node 'llrr_plant' or "
                                              "'llrr_controller'"):
        load_plant([other])
    controller = tmp_path / 'controller.yaml'
    controller.write_text('llrr_controller:\n  ros__parameters:\n    exercise:\n'
                          '      repetitions: 2\n')
    assert load_plant([controller]).params == PlantParams()
    assert load([controller]).control.exercise.repetitions == 2


def test_assignments_split_on_the_first_equals_sign():
    assert parse_assignment('gravity=[0, 0, -9.81]') == ('gravity', [0, 0, -9.81])
    assert parse_assignment(' hip.mass = 1e0') == ('hip.mass', 1.0)
    assert parse_assignment('limits_enabled=off') == ('limits_enabled', False)
    assert parse_assignment('hip.mass=nan')[1] != parse_assignment('hip.mass=nan')[1]


@pytest.mark.parametrize(('text', 'message'), [
    ('hip.mass', "--set expects NAME=VALUE or NAME:=VALUE, got 'hip.mass'"),
    ('=2', "--set expects NAME=VALUE or NAME:=VALUE, got '=2'"),
    (':=2', "--set expects NAME=VALUE or NAME:=VALUE, got ':=2'"),
    ('gravity=[0, 0', "--set gravity: value '[0, 0' is not valid YAML"),
])
def test_bad_assignments_are_refused(text, message):
    with pytest.raises(InputError) as caught:
        parse_assignment(text)
    assert str(caught.value) == message


def test_the_plant_node_builds_the_plant_the_tools_build():
    """The node's ROS values (rcl merges the same files) give load_plant's plant, patient in."""
    files = [CONFIG / 'llrr.yaml', CONFIG / 'patient_median.yaml']
    tools = load_plant(files)
    node = node_config({**load_params_files(files), 'publish_rate': 100.0})
    assert tools.patient.enabled and node.plant == tools.params
    assert node.plant.hip.mass > tools.robot.hip.mass  # the thigh strapped onto the link
    assert node.settings.integration_step == tools.integration_step


def test_an_unexpected_torque_limit_not_below_the_interaction_cap_is_taken_with_a_warning():
    # Defaults [6, 6, 3] under the caps [30, 30, 10]: nothing to say.
    assert load([]).warnings == ()
    # At the knee's cap and far above the ankle's (as tests leave the rule out): taken, and
    # said per joint; the hip's 6 under its 30 is not.
    settings = load([], [('safety.max_unexpected_torque', [6.0, 30.0, 1000.0])])
    assert settings.control.safety.max_unexpected_torque == (6.0, 30.0, 1000.0)
    assert len(settings.warnings) == 2
    knee, ankle = settings.warnings
    assert knee.startswith('safety.max_unexpected_torque of the knee (30 N m) is not below '
                           'safety.max_interaction_torque (30 N m)')
    assert ankle.startswith('safety.max_unexpected_torque of the ankle (1000 N m) is not '
                            'below safety.max_interaction_torque (10 N m)')
    assert 'the cap fires first' in knee
    # Raising the cap with it (a patient's own file) silences it.
    assert load([], [('safety.max_unexpected_torque', [6.0, 30.0, 1000.0]),
                     ('safety.max_interaction_torque', [30.0, 31.0, 1001.0])]).warnings == ()
