"""Node parameters declared with full descriptors and checked with one reason each.

:class:`Param` says what a parameter is and allows; :class:`ParamSet` declares
them on a node (type, description, range, ``read_only``) and guards every
value, at start and on live changes: a rejected live change changes nothing
(``successful=False`` with the reason), a rejected start value ends the node
with exit code 2 (:class:`~antenna_es.errors.ConfigError`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from antenna_es.errors import ConfigError
from antenna_es.nodes.rclpy_private import ReasonedNode, parameter_overrides

__all__ = ['Param', 'ParamNode', 'ParamSet', 'check_config']


_TYPES = {
    bool: Parameter.Type.BOOL, int: Parameter.Type.INTEGER, float: Parameter.Type.DOUBLE,
    str: Parameter.Type.STRING,
}
_ARRAY_TYPES = {
    bool: Parameter.Type.BOOL_ARRAY, int: Parameter.Type.INTEGER_ARRAY, float: Parameter.Type.DOUBLE_ARRAY,
    str: Parameter.Type.STRING_ARRAY,
}
_TYPE_WORDS = {
    Parameter.Type.BOOL: 'a bool', Parameter.Type.INTEGER: 'an integer', Parameter.Type.DOUBLE: 'a double',
    Parameter.Type.STRING: 'a string', Parameter.Type.BOOL_ARRAY: 'a bool array',
    Parameter.Type.INTEGER_ARRAY: 'an integer array', Parameter.Type.DOUBLE_ARRAY: 'a double array',
    Parameter.Type.STRING_ARRAY: 'a string array',
}


def _fmt(value: float) -> str:
    if value == math.inf:
        return 'inf'
    if value == -math.inf:
        return '-inf'
    return f'{value:g}'


@dataclass(frozen=True)
class Param:
    """One node parameter: default (its type gives the ROS type), meaning and what is allowed.

    ``low``/``high`` bound a number or every element of a number array
    (``low_open``: strictly greater); ``choices`` restrict a string (or every
    element of a string array); ``length`` fixes an array's length
    (``lengths`` allows several).  Numbers must always be finite unless
    ``allow_inf`` (e.g. ``max_torque = inf``: no limit).  ``item``: the element
    type of an array whose default is empty (``[]`` says nothing about its type).
    """

    name: str
    default: Any
    description: str
    unit: str = ''
    read_only: bool = True
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    choices: Sequence[str] | None = None
    length: int | None = None
    lengths: Sequence[int] | None = None
    allow_inf: bool = False
    item: type | None = None

    def __post_init__(self) -> None:
        if isinstance(self.default, (list, tuple)) and not self.default and self.item is None:
            raise TypeError(f"Param '{self.name}': an empty default list needs item= (the element type)")

    @property
    def type(self) -> Parameter.Type:
        if isinstance(self.default, (list, tuple)):
            return _ARRAY_TYPES[self.item or type(self.default[0])]
        return _TYPES[type(self.default)]

    @property
    def is_number(self) -> bool:
        return self.type in (Parameter.Type.DOUBLE, Parameter.Type.INTEGER,
                             Parameter.Type.DOUBLE_ARRAY, Parameter.Type.INTEGER_ARRAY)

    @property
    def is_array(self) -> bool:
        return isinstance(self.default, (list, tuple))

    def allowed(self) -> str:
        """What the parameter accepts, in words (also the descriptor's additional_constraints)."""
        t = self.type
        if self.is_number:
            noun = 'integer' if t in (Parameter.Type.INTEGER, Parameter.Type.INTEGER_ARRAY) else 'number'
            kind = noun if self.allow_inf else f'finite {noun}'
        else:
            kind = {Parameter.Type.BOOL: 'bool', Parameter.Type.BOOL_ARRAY: 'bool',
                    Parameter.Type.STRING: 'string', Parameter.Type.STRING_ARRAY: 'string'}[t]
        if self.is_array:
            lens = self.lengths or ((self.length,) if self.length else ())
            count = ' or '.join(str(n) for n in lens) if lens else 'a list of'
            text = f'{count} {kind}s'
        else:
            text = f'an {kind}' if kind[0] in 'aeiou' else f'a {kind}'
        if self.is_number:
            if self.low is not None and self.high is not None:
                text += f' in {"(" if self.low_open else "["}{_fmt(self.low)}, {_fmt(self.high)}]'
            elif self.low is not None:
                text += f' {">" if self.low_open else ">="} {_fmt(self.low)}'
            elif self.high is not None:
                text += f' <= {_fmt(self.high)}'
            if self.allow_inf:
                text += ' (inf allowed)'
        if self.choices:
            text += ', one of: ' + ', '.join(self.choices)
        return f'{text}, {self.unit}' if self.unit else text

    def descriptor(self) -> ParameterDescriptor:
        desc = ParameterDescriptor(name=self.name, type=self.type.value, read_only=self.read_only,
                                   description=self.description + (f' [{self.unit}]' if self.unit else ''),
                                   additional_constraints=self.allowed())
        if self.type == Parameter.Type.DOUBLE and (self.low is not None or self.high is not None):
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(self.low if self.low is not None else -math.inf),
                to_value=float(self.high if self.high is not None else math.inf), step=0.0)]
        if self.type == Parameter.Type.INTEGER and (self.low is not None or self.high is not None):
            desc.integer_range = [IntegerRange(
                from_value=int(self.low if self.low is not None else -2 ** 63),
                to_value=int(self.high if self.high is not None else 2 ** 63 - 1), step=1)]
        return desc

    def check(self, value: Any) -> str | None:
        """None if ``value`` is allowed, else the reason (naming the parameter and the allowed range)."""
        bad = f"parameter '{self.name}' = {value!r} is not allowed; it must be {self.allowed()}"
        items = list(value) if self.is_array else [value]
        if self.is_array:
            lens = self.lengths or ((self.length,) if self.length else None)
            if lens and len(items) not in lens:
                return bad
        for item in items:
            if self.is_number:
                if isinstance(item, bool) or not isinstance(item, (int, float)):
                    return bad
                if math.isnan(item) or (math.isinf(item) and not self.allow_inf):
                    return bad
                if self.low is not None and (item < self.low or (self.low_open and item == self.low)):
                    return bad
                if self.high is not None and item > self.high:
                    return bad
            elif not isinstance(item, bool if self.type in (Parameter.Type.BOOL, Parameter.Type.BOOL_ARRAY) else str):
                return bad
            if self.choices is not None and item not in self.choices:
                return bad
        return None


class ParamSet:
    """Declares :class:`Param` s on a node and guards every change.

    ``check(changes, values)``: cross-parameter validation (e.g. building the
    core's dataclass from the merged values); returns None or a reason.
    ``apply(changes)``: called after an accepted live change.
    """

    def __init__(self, node: Node, params: Iterable[Param],
                 check: Callable[[dict[str, Any], dict[str, Any]], str | None] | None = None,
                 apply: Callable[[dict[str, Any]], None] | None = None) -> None:
        self.node = node
        self.specs: dict[str, Param] = {p.name: p for p in params}
        if isinstance(node, ParamNode):
            node.param_specs = self.specs
        self._check = check
        self._apply = apply
        self._started = False
        overrides = parameter_overrides(node)
        node.add_pre_set_parameters_callback(self._coerce)
        node.add_on_set_parameters_callback(self._validate)
        for spec in self.specs.values():
            self._declare(spec, overrides.get(spec.name))
        # an empty-array default is declared by type only (unset), and reads as that default
        self.values: dict[str, Any] = {
            name: self._plain(node.get_parameter_or(name, Parameter(name, spec.type, list(spec.default)
                                                                  if spec.is_array else spec.default)).value)
            for name, spec in self.specs.items()}
        if self._check is not None:
            reason = self._check({}, dict(self.values))
            if reason:
                raise ConfigError(reason)
        known = set(self.specs) | {'use_sim_time', 'start_type_description_service'}
        unknown = sorted(set(overrides) - known)
        if unknown:
            node.get_logger().warning(
                f'ignoring unknown parameter(s) {", ".join(unknown)}; this node has: {", ".join(sorted(self.specs))}')
        node.add_post_set_parameters_callback(self._post)
        self._started = True

    @staticmethod
    def _plain(value: Any) -> Any:
        if hasattr(value, 'tolist'):            # array.array / numpy from rclpy
            return value.tolist()
        if isinstance(value, tuple):
            return list(value)
        return value

    def _declare(self, spec: Param, override: Parameter | None) -> None:
        value = list(spec.default) if spec.is_array else spec.default
        ignore = False
        if override is not None and spec.type == Parameter.Type.DOUBLE and override.type_ == Parameter.Type.INTEGER:
            value, ignore = float(override.value), True              # `k1:=1` means 1.0
        elif (override is not None and spec.type == Parameter.Type.DOUBLE_ARRAY
              and override.type_ == Parameter.Type.INTEGER_ARRAY):
            value, ignore = [float(v) for v in override.value], True
        if spec.is_array and not value:
            value = spec.type               # rclpy would type an empty list as a byte array
        try:
            self.node.declare_parameter(spec.name, value, spec.descriptor(), ignore_override=ignore)
        except InvalidParameterTypeException:
            # the public rclpy API does not show the override, only that its type was wrong
            given = (f'= {override.value!r} has the wrong type ({override.type_.name.lower()})'
                     if override is not None else 'was given a value of the wrong type')
            raise ConfigError(f"parameter '{spec.name}' {given}; it must be {spec.allowed()}") from None
        except InvalidParameterValueException as exc:
            reason = getattr(exc, 'args', [''])[-1] if exc.args else str(exc)
            raise ConfigError(self._reason(spec, override.value if override is not None else value,
                                           str(reason))) from None

    def _reason(self, spec: Param, value: Any, rclpy_reason: str) -> str:
        if rclpy_reason.startswith("parameter '"):
            return rclpy_reason
        return spec.check(value) or f"parameter '{spec.name}' = {value!r}: {rclpy_reason}"

    def _coerce(self, params: list[Parameter]) -> list[Parameter]:
        """Live sets: an integer for a double parameter is taken as that double (``k1 1`` = 1.0)."""
        out = []
        for p in params:
            spec = self.specs.get(p.name)
            if spec is not None and spec.type == Parameter.Type.DOUBLE and p.type_ == Parameter.Type.INTEGER:
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            elif (spec is not None and spec.type == Parameter.Type.DOUBLE_ARRAY
                  and p.type_ == Parameter.Type.INTEGER_ARRAY):
                p = Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])
            out.append(p)
        return out

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        changes = {}
        for p in params:
            spec = self.specs.get(p.name)
            if spec is None:
                continue                         # use_sim_time and the like: rclpy's own
            if p.type_ == Parameter.Type.NOT_SET and not self._started:
                continue                         # an empty-array default, declared unset
            if self._started and spec.read_only:
                return SetParametersResult(successful=False,
                                           reason=f"parameter '{p.name}' is read-only (set it at start)")
            if spec.type != p.type_:
                return SetParametersResult(successful=False, reason=(
                    f"parameter '{p.name}' = {p.value!r} has the wrong type ({p.type_.name.lower()}); "
                    f'it must be {spec.allowed()}'))
            value = self._plain(p.value)
            reason = spec.check(value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            changes[p.name] = value
        if self._started and changes and self._check is not None:
            reason = self._check(changes, {**self.values, **changes})
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post(self, params: list[Parameter]) -> None:
        changes = {p.name: self._plain(p.value) for p in params if p.name in self.specs}
        if not changes:
            return
        self.values.update(changes)
        if self._apply is not None:
            self._apply(changes)
        self.node.get_logger().info('parameters changed: ' + ', '.join(f'{k} = {v!r}' for k, v in changes.items()))

    def __getitem__(self, name: str) -> Any:
        return self.values[name]


class ParamNode(ReasonedNode):
    """A Node whose parameter refusals read like :class:`Param`'s (see ``ReasonedNode``)."""

    param_specs: dict[str, 'Param'] = {}

    def reword(self, name: str, value: Any, type_name: str, reason: str) -> str:
        spec = self.param_specs.get(name)
        if spec is None:
            return reason
        if reason.startswith('Trying to set a read-only'):
            return f"parameter '{spec.name}' is read-only (set it at start)"
        if reason.startswith('Wrong parameter type'):
            return f"parameter '{spec.name}' = {value!r} has the wrong type ({type_name}); it must be {spec.allowed()}"
        return spec.check(value) or f"parameter '{spec.name}': {reason}"


def check_config(build: Callable[[], Any]) -> str | None:
    """Run ``build`` (constructing a core dataclass); its ConfigError message, or None."""
    try:
        build()
    except ConfigError as exc:
        return str(exc)
    except (TypeError, ValueError) as exc:
        return str(exc)
    return None
