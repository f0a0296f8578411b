"""Parameter specs (ROS-free) and their declaration on a node (in-process, own context)."""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pytest

from llrr_sim.nodes.declare import NodeHelp, command_line, ros_arguments
from llrr_sim.parameters import UnknownParameterError, format_help
from llrr_sim.schema import ANY, Kind, ParameterError, ParameterSpec, Rule, did_you_mean

SPECS = (
    ParameterSpec('rate', 1.0, Kind.DOUBLE, 'Hz', Rule('> 0', lambda v: v > 0, minimum=0.0),
                  'playback rate'),
    ParameterSpec('loop', False, Kind.BOOL, '', ANY, 'play again and again'),
    ParameterSpec('count', 1, Kind.INTEGER, '1', Rule('>= 1', lambda v: v >= 1, minimum=1),
                  'how many'),
    ParameterSpec('topics', [], Kind.STRING_ARRAY, '', ANY, 'topics to play'),
    ParameterSpec('path', '', Kind.STRING, '', ANY, 'bag', read_only=True),
)


@pytest.mark.parametrize(('kind', 'value', 'typed'), [
    (Kind.DOUBLE, 2, 2.0), (Kind.DOUBLE, 2.5, 2.5), (Kind.INTEGER, 3, 3),
    (Kind.BOOL, True, True), (Kind.STRING, 'x', 'x'), (Kind.DOUBLE_ARRAY, (1, 2.5), [1.0, 2.5]),
    (Kind.STRING_ARRAY, None, []), (Kind.STRING_ARRAY, ['a'], ['a']),
])
def test_check_types_a_value(kind, value, typed):
    result = ParameterSpec('p', None, kind).check(value)
    assert result == typed and type(result) is type(typed)


@pytest.mark.parametrize(('kind', 'value', 'rule'), [
    (Kind.DOUBLE, 'heavy', 'must be a number'), (Kind.DOUBLE, True, 'must be a number'),
    (Kind.DOUBLE, None, 'must be a number'), (Kind.INTEGER, 2.0, 'must be an integer'),
    (Kind.BOOL, 1, 'must be a boolean'), (Kind.STRING, 3, 'must be a string'),
    (Kind.DOUBLE_ARRAY, [1.0, 'x'], 'must be a list of numbers'),
    (Kind.STRING_ARRAY, 'abc', 'must be a list of strings'),
])
def test_check_refuses_in_the_words_of_the_simulator(kind, value, rule):
    with pytest.raises(ParameterError, match=rule) as error:
        ParameterSpec('p', None, kind).check(value)
    assert str(error.value).startswith("parameter 'p' = ")


def test_did_you_mean():
    assert did_you_mean('hip.masss', ['hip.mass', 'knee.mass', 'rate']) == \
        ' (did you mean hip.mass?)'
    assert did_you_mean('mass', ['hip.mass', 'knee.mass']) == \
        ' (did you mean hip.mass, knee.mass?)'
    assert did_you_mean('zzz', ['hip.mass']) == ''


def test_help_text_has_type_unit_default_rule_examples_and_docs():
    text = format_help(SPECS, examples=('toy --ros-args -p rate:=2.0',), docs='docs/x.md')
    assert '  rate: double [Hz], default 1, > 0\n      playback rate' in text
    assert '  count: integer, default 1, >= 1' in text  # unit '1' is no unit
    assert "  path: string, default '', read-only (start-up only)" in text
    assert '  topics: string[], default []' in text
    assert text.endswith('examples:\n  toy --ros-args -p rate:=2.0\n\ndocs: docs/x.md')


def test_ros_arguments_reads_overrides_for_this_node_and_params_files():
    argv = ['prog', '--opt', '-p', 'x', '--ros-args', '-r', '-p:=y', '-p', 'rate:=2',
            '-p', 'other:count:=3', '-p', 'toy:loop:=true', '--params-file', 'a.yaml', '--',
            '-p', 'not:=ros']
    given = ros_arguments(argv, 'toy')
    assert given.overrides == {'rate': '2', 'loop': 'true'}
    assert given.params_files == ('a.yaml',)


HELP = NodeHelp('toy', 'A toy node.', SPECS, examples=('toy --ros-args -p rate:=2.0',))


@pytest.mark.parametrize('argv', [['toy', '--help'], ['toy', '--ros-args', '--help'],
                                  ['toy', '--ros-args', '-p', 'rate:=2', '-h']])
def test_help_exits_0_before_any_ros(argv, capsys):
    with pytest.raises(SystemExit) as done:
        command_line(HELP, argv)
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith('usage: toy') and 'rate: double [Hz]' in out


@pytest.mark.parametrize(('args', 'message'), [
    (['--params-file', 'missing.yaml'],
     'toy: error: cannot read params file missing.yaml: No such file or directory'),
    (['-p', 'rate=2'], "toy: error: -p 'rate=2': expected NAME:=VALUE"),
])
def test_bad_ros_arguments_are_one_line_and_exit_2(args, message, capsys):
    with pytest.raises(SystemExit) as done:
        command_line(HELP, ['toy', '--ros-args', *args])
    assert done.value.code == 2
    assert capsys.readouterr().err == message + '\n'


class Recorder:
    """build and apply of a toy node, counting calls."""

    def __init__(self) -> None:
        self.builds = 0
        self.applied: list[tuple[Any, Any, tuple[str, ...]]] = []

    def build(self, values: Mapping[str, Any]) -> dict[str, Any]:
        self.builds += 1
        if values['rate'] <= 0.0:
            raise ParameterError('rate', values['rate'], 'must be > 0')
        return dict(values)

    def apply(self, old: Any, new: Any, changed: tuple[str, ...]) -> None:
        self.applied.append((old, new, changed))


@pytest.fixture
def toy(tmp_path) -> Iterator[Any]:
    import rclpy
    from rclpy.context import Context

    from llrr_sim.nodes.declare import DeclaredParameters

    context = Context()
    rclpy.init(args=[], context=context)
    nodes = []

    def make(*ros_args: str) -> tuple[Any, Any, Recorder]:
        recorder = Recorder()
        node = rclpy.create_node('toy', context=context,
                                 cli_args=['--ros-args', *ros_args] if ros_args else None)
        nodes.append(node)
        argv = ['toy', '--ros-args', *ros_args]
        return node, DeclaredParameters(node, SPECS, recorder.build, recorder.apply,
                                        argv=argv), recorder

    yield make
    for node in nodes:
        node.destroy_node()
    context.try_shutdown()


def test_a_change_is_validated_once_and_applied_from_that_same_config(toy):
    from rclpy.parameter import Parameter

    node, declared, recorder = toy('-p', 'rate:=2')  # an integer for a double
    assert declared.config['rate'] == 2.0 and recorder.builds == 1
    result = node.set_parameters_atomically([Parameter('rate', value=3),
                                             Parameter('loop', value=True)])
    assert result.successful and recorder.builds == 2  # one build for the whole change
    (old, new, changed), = recorder.applied
    assert new is declared.config and new['rate'] == 3.0 and new['loop'] is True
    assert old['rate'] == 2.0 and changed == ('rate', 'loop')
    for value, reason in (('heavy', "'rate' = 'heavy': must be a number"),
                          (-1.0, 'out of range'), (0.0, "'rate' = 0.0: must be > 0"),
                          (math.nan, 'out of range')):
        result = node.set_parameters([Parameter('rate', value=value)])[0]
        assert not result.successful and reason in result.reason, (value, result.reason)
    result = node.set_parameters([Parameter('rate')])[0]  # unset: would undeclare it
    assert not result.successful and 'cannot be unset' in result.reason
    assert len(recorder.applied) == 1 and declared.config['rate'] == 3.0
    assert node.get_parameter('rate').value == 3
    assert node.set_parameters([Parameter('use_sim_time', value=True)])[0].successful


def test_unknown_parameters_name_their_source(toy, tmp_path):
    with pytest.raises(UnknownParameterError) as error:
        toy('-p', 'ratee:=2.0')
    assert str(error.value) == "unknown parameter 'ratee' from -p ratee:=2.0 (did you mean rate?)"
    mine = tmp_path / 'mine.yaml'
    mine.write_text('/**/toy:\n  ros__parameters:\n    lop: true\n')
    with pytest.raises(UnknownParameterError, match=(
            f"unknown parameter 'lop' from params file {mine} \\(section '/\\*\\*/toy'\\) "
            '\\(did you mean loop\\?\\)')):
        toy('--params-file', str(mine))


def test_a_shared_section_serves_other_nodes_and_its_own_names_apply(toy, tmp_path):
    shared = tmp_path / 'shared.yaml'
    shared.write_text('/**:\n  ros__parameters:\n    rate: 4.0\n    bag_path: x\n'
                      'toy:\n  ros__parameters:\n    count: 5\n')
    _, declared, _ = toy('--params-file', str(shared))
    assert (declared.config['rate'], declared.config['count']) == (4.0, 5)


def test_params_file_sections(tmp_path: Path):
    from llrr_sim.paramfile import parameter_sections

    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    a: 1\n    b: 2\n'
                    'toy:\n  ros__parameters:\n    b: 3\n    c: {d: 4}\n'
                    'other:\n  ros__parameters:\n    e: 5\n')
    assert parameter_sections(path, 'toy') == {'a': '/**', 'b': 'toy', 'c.d': 'toy'}
