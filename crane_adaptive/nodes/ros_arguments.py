"""
The parameters the package's nodes know, and the ``--ros-args`` checked against them.

Every executable (plant, reference, controller, recorder, visualizer, bringup) refuses, before
rclpy reads its arguments, a params file that is missing, is not YAML or not a ROS 2 params file
(``node: ros__parameters: {...}``), a ``-p`` that is not ``NAME:=VALUE``, and a parameter name
that no node of the package declares, with the nearest known name::

    bringup: unknown parameter 'simulation.duraton' (did you mean 'simulation.duration'?)
    controller: config/mine.yaml: unknown parameter 'controller.windw' (did you mean ...)

A name unknown to one node but declared by another is accepted: one params file
(config/paper.yaml, a ``/**`` section) serves every node. The names are those of the
configuration (:func:`crane_adaptive.core.config.parameter_names`), of each node's own
parameters (``plant_parameters()``, ...) and of rclpy's own (``use_sim_time``,
``qos_overrides.*``). :func:`refuse_unknown_overrides` applies the same rule to a node's
overrides however they were given (the bringup's nodes in-process).
"""

import functools
from typing import Any, Mapping, Optional, Sequence

from .runtime import rcl_message
from ..core.config import ConfigError, CraneConfig, parameter_names, read_yaml, unknown_name

# rclpy's own parameters, which every node declares (or reads) itself
ROS_PARAMETERS = ('use_sim_time', 'start_type_description_service')
ROS_PARAMETER_PREFIXES = ('qos_overrides.',)
# the --ros-args flags that take a value (rcl's arguments.c), besides -p and --params-file
VALUED_FLAGS = frozenset({'-r', '--remap', '-e', '--enclave', '--log-level',
                          '--log-config-file', '--log-file-name'})
PARAM_FLAGS = frozenset({'-p', '--param'})
PARAMS_FILE_FLAG = '--params-file'


def node_parameters() -> list:
    """
    Return each node's own parameters, besides the configuration every node but the recorder has.

    Imported here, when a name is not the configuration's: importing every node (the
    controller's laws, scipy) would add seconds to the start of each executable.
    """
    from .controller import controller_parameters
    from .plant import plant_parameters
    from .recorder import recorder_parameters
    from .reference import reference_parameters
    from .visualizer import visualizer_parameters

    return [parameter for parameters in (plant_parameters, reference_parameters,
                                         controller_parameters, visualizer_parameters,
                                         recorder_parameters) for parameter in parameters()]


@functools.lru_cache(maxsize=1)
def configuration_names() -> frozenset:
    """Return the configuration's parameter names and rclpy's own."""
    return frozenset(parameter_names()) | frozenset(ROS_PARAMETERS)


@functools.lru_cache(maxsize=1)
def package_parameter_names() -> frozenset:
    """Every parameter name some node of the package declares, rclpy's own included."""
    return configuration_names() | frozenset(parameter.name for parameter in node_parameters())


def check_parameter_values(values: Mapping[str, Any]) -> None:
    """
    Raise ConfigError if a node would refuse one of ``values`` (name -> value).

    The configuration's through :class:`CraneConfig` (on its defaults), the nodes' own through
    their checks; an unknown name is refused.
    """
    configuration = set(parameter_names())
    for name in values:
        reason = unknown_parameter(name)
        if reason:
            raise ConfigError(reason)
    CraneConfig.from_parameters({name: value for name, value in values.items()
                                 if name in configuration})
    for parameter in node_parameters():
        if parameter.name in values and parameter.check is not None:
            reason = parameter.check(values[parameter.name])
            if reason:
                raise ConfigError(f'{parameter.name}: {reason}')


def unknown_parameter(name: str) -> Optional[str]:
    """Return why ``name`` is refused (unknown to every node, with the nearest), else None."""
    if name in configuration_names() or name.startswith(ROS_PARAMETER_PREFIXES) or \
            name in package_parameter_names():
        return None
    return unknown_name(name, sorted(package_parameter_names()))


def params_file_values(document: Any, source: str) -> dict:
    """
    Return the dotted parameters of a params-file document; ConfigError if it is none.

    Node sections may nest under namespaces (``/ns: controller: ros__parameters: ...``); they
    are merged in file order.
    """
    if not isinstance(document, Mapping) or not document:
        raise ConfigError(f'{source}: not a ROS 2 params file (expected '
                          f'"/**: ros__parameters: ...", got {type(document).__name__})')
    values: dict = {}

    def parameters(prefix: str, tree: Mapping) -> None:
        for key, value in tree.items():
            name = f'{prefix}.{key}' if prefix else str(key)
            if isinstance(value, Mapping):
                parameters(name, value)
            else:
                values[name] = value

    def section(path: str, tree: Mapping) -> None:
        for key, value in tree.items():
            where = f'{path}/{key}'.lstrip('/') if path else str(key)
            if key == 'ros__parameters':
                if not isinstance(value, Mapping):
                    raise ConfigError(f'{source}: {where} must be a mapping of parameters')
                parameters('', value)
            elif isinstance(value, Mapping):
                section(where, value)
            else:
                raise ConfigError(f'{source}: {where}: expected a node section holding '
                                  f'"ros__parameters"')

    section('', document)
    return values


def split_ros_arguments(argv: Sequence[str]) -> tuple:
    """Return the params files and the ``-p`` assignments of ``argv``'s ``--ros-args``."""
    files: list = []
    assignments: list = []
    inside = False
    index = 0
    while index < len(argv):
        token = argv[index]
        index += 1
        if token == '--ros-args':
            inside = True
        elif token == '--' and inside:
            inside = False
        elif inside and (token in PARAM_FLAGS or token == PARAMS_FILE_FLAG
                         or token in VALUED_FLAGS):
            if index >= len(argv) or argv[index] in ('--', '--ros-args'):
                raise ConfigError(f'--ros-args {token} needs a value')
            value = argv[index]
            index += 1
            if token in PARAM_FLAGS:
                assignments.append(value)
            elif token == PARAMS_FILE_FLAG:
                files.append(value)
    return files, assignments


def check_ros_arguments(argv: Sequence[str]) -> None:
    """Raise ConfigError (one line) for a params file or ``-p`` of ``argv`` that is refused."""
    files, assignments = split_ros_arguments(argv)
    for path in files:
        for name in params_file_values(read_yaml(path, 'params file'), path):
            reason = unknown_parameter(name)
            if reason:
                raise ConfigError(f'{path}: {reason}')
    for assignment in assignments:
        name, separator, _ = assignment.partition(':=')
        if not separator or not name:
            raise ConfigError(f'-p {assignment}: expected NAME:=VALUE')
        reason = unknown_parameter(name.rpartition(':')[2])  # node:name:=value names a node
        if reason:
            raise ConfigError(reason)
    rcl_check(argv)


def rcl_check(argv: Sequence[str]) -> None:
    """Raise ConfigError (one line) for whatever else rcl refuses in ``argv``'s --ros-args."""
    from rclpy.impl.implementation_singleton import rclpy_implementation
    from rclpy.utilities import remove_ros_args

    try:
        remove_ros_args(list(argv))  # rcl parses every --ros-args, params files included
    except rclpy_implementation.RCLInvalidROSArgsError as error:
        raise ConfigError(f'invalid --ros-args: {rcl_message(error)}') from None


def refuse_unknown_overrides(node) -> None:
    """Raise ConfigError if ``node`` was given a parameter no node of the package knows."""
    for name in getattr(node, '_parameter_overrides', {}):  # rclpy keeps them to itself
        reason = None if node.has_parameter(name) else unknown_parameter(name)
        if reason:
            raise ConfigError(reason)
