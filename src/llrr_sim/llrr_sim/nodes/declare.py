"""Declared ROS parameters from :class:`~llrr_sim.schema.ParameterSpec` s, and node start-up.

- :class:`DeclaredParameters` declares a node's specs, refuses parameters it does not know
  (naming where they came from, with a did-you-mean), builds the node's typed config, and
  validates every run-time change ONCE: the on-set callback builds the new config and the
  post-set callback hands that same object to the node's apply step.
- :func:`command_line` is what every node script runs before ``rclpy.init``: ``--help``
  (also after ``--ros-args``) and broken ``--params-file`` or ``-p`` arguments end in one
  line, never in an rcl traceback.

Parameters are declared with ``dynamic_typing``: rclpy's own type check answers
``Wrong parameter type, expected 'Type.DOUBLE'``; ours (:meth:`ParameterSpec.check`) says
``must be a number`` as ``llrr-simulate`` does, and takes ``2`` for a double.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Generic, NoReturn, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterValueException
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args

from llrr_sim.argtypes import EXIT_USAGE, OneLineParser
from llrr_sim.parameters import UnknownParameterError, format_help
from llrr_sim.paramfile import ParamsFileError, parameter_sections, read_params_file
from llrr_sim.schema import Kind, ParameterError, ParameterSpec, did_you_mean

ConfigT = TypeVar('ConfigT')
UnknownROSArgsError = rclpy_implementation.UnknownROSArgsError

#: Exit status of a bad invocation: arguments, params files, unknown or invalid parameters.
USAGE_ERROR = EXIT_USAGE
_TAKES_VALUE = frozenset({'-r', '--remap', '-e', '--enclave', '--log-level',
                          '--log-config-file'})


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """Return the ROS descriptor of ``spec`` (type checks are :meth:`ParameterSpec.check`'s)."""
    unit = f' [{spec.unit}]' if spec.unit not in ('', '1') else ''
    result = ParameterDescriptor(
        name=spec.name, description=f'{spec.description}{unit}',
        additional_constraints=f'{spec.kind.value}; {spec.rule.words}' if spec.rule.words
        else spec.kind.value, read_only=spec.read_only, dynamic_typing=True)
    if spec.minimum is not None and spec.kind is Kind.DOUBLE:
        result.floating_point_range = [
            FloatingPointRange(from_value=float(spec.minimum), to_value=float('inf'))]
    if spec.minimum is not None and spec.kind is Kind.INTEGER:
        result.integer_range = [IntegerRange(from_value=int(spec.minimum), to_value=2**62,
                                             step=1)]
    return result


@dataclass(frozen=True)
class RosArguments:
    """What the ``--ros-args`` of a command line set: ``-p`` overrides and params files."""

    overrides: dict[str, str]
    params_files: tuple[str, ...]


def ros_arguments(argv: Sequence[str], node_name: str = '') -> RosArguments:
    """Return the ``-p NAME:=VALUE`` (for ``node_name`` or any node) and params files of argv.

    :raises ParamsFileError: for a ``-p`` that is not ``[node:]NAME:=VALUE``.
    """
    overrides: dict[str, str] = {}
    files: list[str] = []
    inside, skip = False, False
    for index, arg in enumerate(argv):
        if skip:
            skip = False
        elif arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside and arg in ('-p', '--param', '--params-file') and index + 1 < len(argv):
            skip = True
            value = argv[index + 1]
            if arg == '--params-file':
                files.append(value)
                continue
            target, sep, text = value.partition(':=')
            node, _, name = target.rpartition(':')
            if not sep or not name:
                raise ParamsFileError(f'{arg} {value!r}: expected NAME:=VALUE')
            if not node or node == node_name or not node_name:
                overrides[name] = text
        elif inside and arg in _TAKES_VALUE:
            skip = True
    return RosArguments(overrides, tuple(files))


class DeclaredParameters(Generic[ConfigT]):
    """A node's parameters: declared from specs, typed, validated once per change.

    :param node: the node to declare on.
    :param specs: its parameters.
    :param build: typed values by name -> the node's config; raises ``ParameterError``.
    :param apply: ``apply(old, new, changed_names)``, called after a change was accepted,
        with the config ``build`` made when validating it.
    :param argv: the command line the node's context was initialised with, to say where
        an unknown parameter came from.
    :param before_build: called once the parameters are declared and their names and
        types checked, before the first ``build`` (the plant loads its kernels there, so a
        typo is reported at once, not after a compile).
    :raises UnknownParameterError: for a parameter this node does not declare given by
        ``-p`` or by a params-file section naming this node (a ``/**`` section may serve
        other nodes: its unknown names are logged and ignored).
    :raises ParameterError: if a value given at start-up breaks a rule.
    """

    def __init__(self, node: Node, specs: Sequence[ParameterSpec],
                 build: Callable[[Mapping[str, Any]], ConfigT],
                 apply: Callable[[ConfigT, ConfigT, tuple[str, ...]], None], *,
                 argv: Sequence[str] = (), before_build: Callable[[], object] | None = None
                 ) -> None:
        self._node = node
        self._specs = {spec.name: spec for spec in specs}
        self._build = build
        self._apply = apply
        self._check_unknown(argv)
        for spec in specs:
            try:
                node.declare_parameter(spec.name, spec.default, descriptor(spec))
            except InvalidParameterValueException:  # below the descriptor's range
                value = node._parameter_overrides[spec.name].value
                raise ParameterError(spec.name, value, f'must be {spec.rule.words}') from None
        self._values = {spec.name: spec.check(node.get_parameter(spec.name).value)
                        for spec in specs}
        if before_build is not None:
            before_build()
        self.config: ConfigT = build(self._values)
        self._pending: tuple[list[Parameter], dict[str, Any], ConfigT] | None = None
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._accepted)

    @property
    def values(self) -> Mapping[str, Any]:
        """The typed values in force, by name."""
        return self._values

    def _check_unknown(self, argv: Sequence[str]) -> None:
        node = self._node
        declared = set(self._specs) | {n for n in node._parameter_overrides
                                       if node.has_parameter(n)}
        unknown = sorted(set(node._parameter_overrides) - declared)
        if not unknown:
            return
        given = ros_arguments(argv, node.get_name())
        refused = []
        for name in unknown:
            source, shared = self._source(name, given)
            hint = did_you_mean(name, self._specs)
            if shared:
                node.get_logger().warning(
                    f'ignoring parameter {name!r} from {source}: not one of '
                    f'{node.get_name()}\'s{hint}')
            else:
                refused.append(f'unknown parameter {name!r} from {source}{hint}')
        if refused:
            raise UnknownParameterError('; '.join(refused), unknown)

    def _source(self, name: str, given: RosArguments) -> tuple[str, bool]:
        """Return where ``name`` came from, and whether from a section other nodes share."""
        if name in given.overrides:
            return f'-p {name}:={given.overrides[name]}', False
        for path in reversed(given.params_files):
            try:
                key = parameter_sections(path, self._node.get_name()).get(name)
            except ParamsFileError:
                continue
            if key is not None:  # '/**' and '*' serve every node; '/**/llrr_plant' names us
                return f'params file {path} (section {key!r})', \
                    key.rstrip('/').split('/')[-1] in ('*', '**')
        return 'the node\'s parameter overrides', False

    def _validate(self, changes: list[Parameter]) -> SetParametersResult:
        values = dict(self._values)
        try:
            for change in changes:
                spec = self._specs.get(change.name)
                if spec is None:  # rclpy's own parameters (use_sim_time) pass through
                    continue
                if change.type_ is Parameter.Type.NOT_SET:
                    raise ParameterError(change.name, None, 'is declared and cannot be unset')
                values[change.name] = spec.check(change.value)
            config = self._build(values)
        except ParameterError as error:
            self._pending = None
            return SetParametersResult(successful=False, reason=str(error))
        self._pending = (changes, values, config)
        return SetParametersResult(successful=True)

    def _accepted(self, changes: list[Parameter]) -> None:
        # rclpy hands the same list to the on-set and the post-set callbacks of one change.
        if self._pending is None or self._pending[0] is not changes:
            return
        _, values, config = self._pending
        self._pending = None
        old, self.config, self._values = self.config, config, values
        changed = tuple(c.name for c in changes if c.name in self._specs)
        if changed:
            self._apply(old, config, changed)


@dataclass(frozen=True)
class NodeHelp:
    """What a node script's ``--help`` says besides its options."""

    prog: str
    summary: str
    specs: Sequence[ParameterSpec]
    examples: Sequence[str] = ()
    docs: str = 'docs/interface.md'


def command_line(about: NodeHelp, argv: Sequence[str] | None = None,
                 add_options: Callable[[argparse.ArgumentParser], None] | None = None
                 ) -> tuple[argparse.Namespace, list[str]]:
    """Parse a node script's command line before ``rclpy.init``.

    ``--help`` or ``-h`` anywhere (also after ``--ros-args``) prints the help, generated
    from ``about.specs``, and exits 0 without starting a node. Every ``--params-file`` must
    be a readable YAML mapping and every ``-p`` ``NAME:=VALUE``: otherwise one line names
    the argument and the reason, exit :data:`USAGE_ERROR`.

    :return: the script's own options, and the whole argv to give ``rclpy.init``.
    """
    args = list(sys.argv if argv is None else argv)
    parser = OneLineParser(
        prog=about.prog, description=textwrap.fill(about.summary, width=92),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=format_help(about.specs, examples=about.examples, docs=about.docs))
    if add_options is not None:
        add_options(parser)
    if any(arg in ('-h', '--help') for arg in args[1:]):
        parser.print_help()
        raise SystemExit(0)
    try:
        for path in ros_arguments(args).params_files:
            read_params_file(path)
    except ParamsFileError as error:
        usage_error(about.prog, error)
    try:
        own = remove_ros_args(args)[1:]
    except UnknownROSArgsError as error:
        usage_error(about.prog, f'unknown ROS arguments {error}')
    return parser.parse_args(own), args


def usage_error(prog: str, error: Exception | str) -> NoReturn:
    """Print ``<prog>: error: <error>`` (one line) and exit with :data:`USAGE_ERROR`."""
    print(f'{prog}: error: {error}', file=sys.stderr)
    raise SystemExit(USAGE_ERROR)
