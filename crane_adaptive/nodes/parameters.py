"""
Every field of the library configuration as a ROS parameter, plus each node's own ones.

The four nodes that use the configuration (plant, reference, controller, visualizer) declare
the whole of it, every section of :data:`~crane_adaptive.core.config.SECTIONS` (``crane.*`` ...
``baselines.*``), so one params file, config/paper.yaml, serves them all; the recorder declares
its own parameters only. Each parameter is declared from its spec
(:class:`~crane_adaptive.core.config.ParameterSpec`): its ROS type (:data:`ROS_TYPES` of its
``kind``: DOUBLE, INTEGER, BOOL, STRING, DOUBLE_ARRAY), its description and, for a scalar
number, its allowed range (a double's open end is the next representable double, so the range
is exactly the library's), read-only where the spec says READ_ONLY. A value is checked twice:
by rclpy against the descriptor, then by the library for the relations between fields (A_K
Hurwitz, F0 >= t0^p, |q2(t0)| < pi/2). A value that fails is refused with the reason, at
start-up (:class:`ConfigError`) and at run time (a failed SetParametersResult). Integers are
accepted where a double is declared (``rate:=100``); a double where an integer is declared
(``plant.cable_links:=19.0``) is refused, as rclpy refuses it.

What a change at run time does is each parameter's own declaration (``at_run_time``, the
RUN_TIME_EFFECTS of core/config.py). A node that passes ``locked`` (the controller: a reason
while it is active) has every change of a RESTART_LAW parameter refused with that reason.
Every accepted change and every refusal is logged with the old and the new value.
"""

from dataclasses import dataclass
import math
import sys
from typing import Any, Callable, Optional, Sequence

from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.parameter import Parameter

from ..core.config import (
    BOOL, Bound, CHOICE, ConfigError, CraneConfig, FLOAT, INTEGER, LIST, LIVE, parameter_specs,
    READ_ONLY, RESTART_LAW, STRING)

LARGEST = sys.float_info.max
INT64 = (-2 ** 63, 2 ** 63 - 1)
STRINGS = 'strings'  # a node's own list of names (joints, topics)
# How ROS declares a parameter of each kind (ParameterSpec.kind, NodeParameter.kind)
ROS_TYPES = {FLOAT: ParameterType.PARAMETER_DOUBLE, INTEGER: ParameterType.PARAMETER_INTEGER,
             BOOL: ParameterType.PARAMETER_BOOL, CHOICE: ParameterType.PARAMETER_STRING,
             STRING: ParameterType.PARAMETER_STRING, LIST: ParameterType.PARAMETER_DOUBLE_ARRAY,
             STRINGS: ParameterType.PARAMETER_STRING_ARRAY}


def kind_of(default: Any) -> str:
    """Return the kind of a node's own parameter from its default (bool before int)."""
    if isinstance(default, bool):
        return BOOL
    if isinstance(default, int):
        return INTEGER
    if isinstance(default, float):
        return FLOAT
    if isinstance(default, str):
        return STRING
    return LIST if default and isinstance(default[0], float) else STRINGS


@dataclass(frozen=True)
class NodeParameter:
    """A node's own parameter: default, description, an optional check returning a reason."""

    name: str
    default: Any
    description: str
    check: Optional[Callable[[Any], Optional[str]]] = None
    bound: Optional[Bound] = None
    at_run_time: tuple = (LIVE,)  # what a change at run time does (core/config.py)

    @property
    def kind(self) -> str:
        """Return the parameter's kind, the type of its default (:func:`kind_of`)."""
        return kind_of(self.default)

    @property
    def doc(self) -> str:
        """Return the description (as a ParameterSpec names it)."""
        return self.description

    choices = ()  # a node's own choice is checked by ``check``


def floating_point_range(bound: Bound) -> FloatingPointRange:
    """Return the inclusive FloatingPointRange of exactly the finite values in ``bound``."""
    low = bound.low if bound.low_inclusive else math.nextafter(bound.low, math.inf)
    high = bound.high if bound.high_inclusive else math.nextafter(bound.high, -math.inf)
    return FloatingPointRange(from_value=max(low, -LARGEST), to_value=min(high, LARGEST),
                              step=0.0)


def integer_range(bound: Bound) -> IntegerRange:
    """Return the inclusive IntegerRange of exactly the int64 values in ``bound``."""
    low = math.ceil(bound.low) if math.isfinite(bound.low) else INT64[0]
    high = math.floor(bound.high) if math.isfinite(bound.high) else INT64[1]
    low += 1 if not bound.low_inclusive and low == bound.low else 0
    high -= 1 if not bound.high_inclusive and high == bound.high else 0
    return IntegerRange(from_value=max(low, INT64[0]), to_value=min(high, INT64[1]), step=1)


def descriptor(declared) -> ParameterDescriptor:
    """Return the ROS descriptor of a :class:`ParameterSpec` or a :class:`NodeParameter`."""
    bound, choices, at_run_time, text = (declared.bound, declared.choices,
                                         declared.at_run_time, declared.doc)
    if bound is not None:
        text += f' Allowed: {bound.describe()}.'
    if choices:
        text += f' One of: {", ".join(choices)}.'
    if RESTART_LAW in at_run_time:
        text += ' Set only while the controller is inactive.'
    result = ParameterDescriptor(description=text, type=ROS_TYPES[declared.kind],
                                 read_only=READ_ONLY in at_run_time)
    if bound is not None and declared.kind == FLOAT:
        result.floating_point_range = [floating_point_range(bound)]
    if bound is not None and declared.kind == INTEGER:
        result.integer_range = [integer_range(bound)]
    return result


def _as_double(parameter: Parameter) -> Parameter:
    """INTEGER -> DOUBLE and INTEGER_ARRAY -> DOUBLE_ARRAY, for parameters declared double."""
    if parameter.type_ == Parameter.Type.INTEGER:
        return Parameter(parameter.name, Parameter.Type.DOUBLE, float(parameter.value))
    if parameter.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(parameter.name, Parameter.Type.DOUBLE_ARRAY,
                         [float(item) for item in parameter.value])
    return parameter


class NodeParameters:
    """
    Declares, validates and applies a node's parameters (see the module docstring).

    ``config`` is the current :class:`CraneConfig`; ``values`` the node's own parameters;
    ``at_run_time`` what a change of each does. ``on_change(config, names)`` is called after
    an accepted run-time change. ``locked()``, if given, returns why RESTART_LAW parameters
    may not change now ('' when they may).
    """

    def __init__(self, node, own: Sequence[NodeParameter] = (),
                 on_change: Optional[Callable[[CraneConfig, set], None]] = None,
                 locked: Optional[Callable[[], str]] = None) -> None:
        self._node = node
        self._own = {parameter.name: parameter for parameter in own}
        self._on_change = on_change
        self._locked = locked
        self._previous: dict = {}  # the values an accepted change replaces, for its log line
        specs = parameter_specs()
        self.at_run_time = {spec.name: spec.at_run_time for spec in specs}
        self.at_run_time.update({p.name: p.at_run_time for p in own})
        self._config_names = [spec.name for spec in specs]
        self._double_names = {declared.name for declared in [*specs, *own]
                              if declared.kind in (FLOAT, LIST)}
        self._coerce_overrides()
        declaring = None
        try:
            for declaring in [*specs, *own]:
                node.declare_parameter(declaring.name, declaring.default,
                                       descriptor(declaring))
        except (InvalidParameterTypeException, InvalidParameterValueException) as error:
            raise ConfigError(refused_override(node, declaring, error)) from error
        self.config = CraneConfig.from_parameters(self._config_values({}))
        self.values = {name: node.get_parameter(name).value for name in self._own}
        reason = self._check_own(self.values)
        if reason:
            raise ConfigError(reason)
        node.add_pre_set_parameters_callback(self._coerce)
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def _coerce_overrides(self) -> None:
        # Overrides (--params-file, -p) are applied by rclpy at declaration, before any
        # callback runs, so integers for doubles are converted here.
        overrides = getattr(self._node, '_parameter_overrides', None)
        if isinstance(overrides, dict):
            for name in self._double_names & set(overrides):
                overrides[name] = _as_double(overrides[name])

    def _coerce(self, parameters: list) -> list:
        return [_as_double(p) if p.name in self._double_names else p for p in parameters]

    def _config_values(self, changes: dict) -> dict:
        values = {}
        for name in self._config_names:
            value = changes[name] if name in changes else self._node.get_parameter(name).value
            values[name] = list(value) if not isinstance(value, (str, float, int)) else value
        return values

    def _check_own(self, values: dict) -> str:
        for name, parameter in self._own.items():
            if parameter.check is not None and name in values:
                reason = parameter.check(values[name])
                if reason:
                    return f'{name}: {reason}'
        return ''

    def _validate(self, parameters: list) -> SetParametersResult:
        changes = {p.name: p.value for p in parameters}
        previous = {name: self._value(name) for name in changes}
        reason = self._locked_reason(changes)
        if not reason:
            try:
                CraneConfig.from_parameters(self._config_values(changes))
            except ConfigError as error:
                reason = str(error)
        reason = reason or self._check_own(changes)
        if reason:
            self._node.get_logger().warning(
                f'parameter change refused: {_changes(previous, changes)}: {reason}')
        else:
            self._previous = previous
        return SetParametersResult(successful=not reason, reason=reason)

    def _value(self, name: str) -> Any:
        node = self._node
        return node.get_parameter(name).value if node.has_parameter(name) else None

    def _locked_reason(self, changes: dict) -> str:
        locked = [name for name in changes if RESTART_LAW in self.at_run_time.get(name, ())]
        reason = self._locked() if locked and self._locked is not None else ''
        return f'{", ".join(locked)}: {reason}' if reason else ''

    def _apply(self, parameters: list) -> None:
        names = {p.name for p in parameters}
        changes = {p.name: p.value for p in parameters}
        self._node.get_logger().info(f'parameter changed: {_changes(self._previous, changes)}')
        self._previous = {}
        for parameter in parameters:
            if parameter.name in self._own:
                self.values[parameter.name] = parameter.value
        if names & set(self._config_names):
            self.config = CraneConfig.from_parameters(self._config_values({}))
        if self._on_change is not None and names & (set(self._config_names) | set(self._own)):
            self._on_change(self.config, names)


def refused_override(node, declared, error: Exception) -> str:
    """Say in one line why rclpy refused the override of ``declared`` (a spec or NodeParameter)."""
    override = getattr(node, '_parameter_overrides', {}).get(declared.name)
    value = override.value if override is not None else None
    if isinstance(error, InvalidParameterTypeException):
        expected = EXPECTED[declared.kind]
        if declared.kind == INTEGER and isinstance(value, float) and value.is_integer():
            expected += f' (write {int(value)})'
        return f'{declared.name} = {value!r}: expected {expected}'
    if declared.bound is not None:
        return f'{declared.name} = {value!r}: allowed {declared.bound.describe()}'
    return f'{declared.name} = {value!r}: {error}'


EXPECTED = {FLOAT: 'a number', INTEGER: 'an integer', BOOL: 'true or false', CHOICE: 'a string',
            STRING: 'a string', LIST: 'a list of numbers', STRINGS: 'a list of strings'}


def _changes(previous: dict, changes: dict) -> str:
    """Return 'name: old -> new, ...' for a log line."""
    def shown(value):
        return value if isinstance(value, (str, bool, int, float)) or value is None \
            else list(value)

    return ', '.join(f'{name}: {shown(previous.get(name))!r} -> {shown(value)!r}'
                     for name, value in changes.items())


def joint_names_check(value: Any) -> Optional[str]:
    """Check for two distinct, non-empty joint names: [trolley joint, swing joint]."""
    names = list(value)
    if len(names) != 2 or not all(names) or names[0] == names[1]:
        return (f'expected two distinct, non-empty names [trolley joint, payload swing joint], '
                f'got {names!r}')
    return None


def positive_check(value: Any) -> Optional[str]:
    """Check for a positive, finite number."""
    if not (isinstance(value, float) and math.isfinite(value) and value > 0.0):
        return f'must be a positive, finite number, got {value!r}'
    return None
