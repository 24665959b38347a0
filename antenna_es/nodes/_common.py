"""Helpers shared by the antenna_es nodes: parameters, signals, main(), diagnostics.

* :class:`Param` / :class:`ParamSet`: declare every parameter with a full
  ``ParameterDescriptor`` (type, description, range, ``read_only``) and check
  every value, at start and on live changes, with one reason naming the
  parameter and what is allowed.  A rejected live change changes nothing
  (``successful=False``); a rejected start value ends the node with exit code 2.
* :class:`Stopper` and :func:`run_node`: the rclpy ``main()`` idiom with our own
  SIGINT/SIGTERM handlers (``SignalHandlerOptions.NO``), so a node can still
  publish on the way out (the controller's zero command) and exits 0.
* :class:`Diagnostics`: a 1 Hz (wall clock) ``/diagnostics`` status per node.

No physics or control here: nodes convert messages and call ``antenna_es.core``.
"""
from __future__ import annotations

import math
import signal
import gc
import os
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import (ConditionReachedException, ExternalShutdownException, ShutdownException,
                             SingleThreadedExecutor, TimeoutException)
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from antenna_es.errors import AntennaEsError, ConfigError

__all__ = ['ParamNode', 'Diagnostics', 'LOCKSTEP_QOS', 'LATCHED_QOS', 'NodeError', 'Param', 'ParamSet', 'Stopper',
           'run_node', 'split_seconds', 'seconds_from_stamp', 'stamp_from_seconds']

#: Topics of the lockstep round trip and the sample-rate data: reliable, and deep enough
#: (0.4 s at 2500 msg/s) that a recorder falling briefly behind loses nothing.
LOCKSTEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: Slow state a late joiner needs at once (the source direction): latched.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class NodeError(AntennaEsError):
    """A node cannot go on (e.g. its peers never appeared); logged, exit code 1."""


# --------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------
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
    ``allow_inf`` (e.g. ``max_torque = inf``: no limit).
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

    @property
    def type(self) -> Parameter.Type:
        if isinstance(self.default, (list, tuple)):
            return _ARRAY_TYPES[type(self.default[0])]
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
            if self.choices is not None and item not in self.choices:
                return bad
        return None


class ParamNode(Node):
    """A Node whose built-in descriptor checks (type, range, read-only) give our reasons.

    rclpy checks a live value against the descriptor before any callback and
    answers e.g. "Wrong parameter type, expected 'Type.DOUBLE' got
    'Type.STRING'", which names neither the parameter nor what is allowed;
    here the reason is rewritten to the :class:`Param` wording (the decision
    itself is rclpy's, unchanged).
    """

    param_specs: dict[str, 'Param'] = {}

    def _apply_descriptor(self, parameter, descriptor=None, check_read_only=True):   # noqa: D401 (rclpy API)
        result = super()._apply_descriptor(parameter, descriptor, check_read_only)
        spec = self.param_specs.get(parameter.name)
        if not result.successful and spec is not None:
            if result.reason.startswith('Trying to set a read-only'):
                result.reason = f"parameter '{spec.name}' is read-only (set it at start)"
            elif result.reason.startswith('Wrong parameter type'):
                result.reason = (f"parameter '{spec.name}' = {parameter.value!r} has the wrong type "
                                 f"({parameter.type_.name.lower()}); it must be {spec.allowed()}")
            else:
                result.reason = spec.check(parameter.value) or f"parameter '{spec.name}': {result.reason}"
        return result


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
        overrides = getattr(node, '_parameter_overrides', {}) or {}
        node.add_pre_set_parameters_callback(self._coerce)
        node.add_on_set_parameters_callback(self._validate)
        for spec in self.specs.values():
            self._declare(spec, overrides.get(spec.name))
        self.values: dict[str, Any] = {name: self._plain(node.get_parameter(name).value) for name in self.specs}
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
        try:
            self.node.declare_parameter(spec.name, value, spec.descriptor(), ignore_override=ignore)
        except InvalidParameterTypeException:
            got = override.type_.name.lower() if override is not None else '?'
            raise ConfigError(f"parameter '{spec.name}' = {override.value!r} has the wrong type ({got}); "
                              f'it must be {spec.allowed()}') from None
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


def check_config(build: Callable[[], Any]) -> str | None:
    """Run ``build`` (constructing a core dataclass); its ConfigError message, or None."""
    try:
        build()
    except ConfigError as exc:
        return str(exc)
    except (TypeError, ValueError) as exc:
        return str(exc)
    return None


# --------------------------------------------------------------------------
# Signals and main()
# --------------------------------------------------------------------------
class Stopper:
    """SIGINT/SIGTERM → a stop request (a second signal interrupts at once)."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._guards: list[Any] = []
        signal.signal(signal.SIGINT, self._handler)
        signal.signal(signal.SIGTERM, self._handler)

    def _handler(self, signum: int, _frame: Any) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum
        for guard in self._guards:
            guard.trigger()

    def attach(self, guard: Any) -> None:
        """Trigger ``guard`` (an rclpy GuardCondition) on the stop request, to wake a wait."""
        self._guards.append(guard)

    @property
    def stopped(self) -> bool:
        return self.signum is not None


def run_node(factory: Callable[[Stopper], Node], args: list[str] | None = None) -> int:
    """``main()`` of every antenna_es node.

    ``factory(stopper)`` builds the node (a :class:`ConfigError` → one
    ``error:`` line, exit 2).  If the node has ``run(executor, stopper)`` that
    is its main loop, else it is spun until a signal.  ``node.on_exit()``
    (if any) runs before the node is destroyed; the exit code is 0 on
    SIGINT/SIGTERM, 1 on :class:`NodeError`.
    """
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:        # unparsable --ros-args (rclpy raises RCLError)
        print(f'error: bad command-line arguments: {str(exc).splitlines()[0]}', file=sys.stderr)
        return 2
    stopper = Stopper()
    try:
        node = factory(stopper)
    except ConfigError as exc:
        print(f'error: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    # Everything built so far (modules, messages, numpy, the node) lives as long as the process:
    # move it out of the collector's reach, so the periodic full collections of a long run do not
    # rescan it (each was a multi-millisecond stall in the control loop).
    gc.collect()
    gc.freeze()
    code = 0
    try:
        if hasattr(node, 'run'):
            node.run(executor, stopper)
        else:
            while not stopper.stopped:
                executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except NodeError as exc:
        node.get_logger().error(str(exc))
        code = 1
    finally:
        try:
            if hasattr(node, 'on_exit'):
                node.on_exit()
        except Exception as exc:            # never lose the exit code to a failed goodbye
            print(f'warning: {node.get_name()}: on exit: {type(exc).__name__}: {exc}', file=sys.stderr)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return code


def split_seconds(seconds: float) -> tuple[int, int]:
    """``seconds`` as builtin_interfaces/Time (sec, nanosec)."""
    sec = math.floor(seconds)
    return int(sec), min(int(round((seconds - sec) * 1e9)), 999_999_999)


def stamp_from_seconds(msg_stamp: Any, seconds: float) -> None:
    """Write ``seconds`` into a builtin_interfaces/Time in place (no allocation)."""
    msg_stamp.sec, msg_stamp.nanosec = split_seconds(seconds)


def seconds_from_stamp(msg_stamp: Any) -> float:
    """A builtin_interfaces/Time as seconds (the inverse of :func:`stamp_from_seconds`)."""
    return msg_stamp.sec + msg_stamp.nanosec * 1e-9


# --------------------------------------------------------------------------
# Diagnostics
# --------------------------------------------------------------------------
class Diagnostics:
    """Publishes one DiagnosticStatus for ``node`` on /diagnostics every ``period`` s of wall time.

    ``status()`` returns ``(level, message, {key: value})``; level is
    DiagnosticStatus.OK / WARN / ERROR.
    """

    OK = DiagnosticStatus.OK
    WARN = DiagnosticStatus.WARN
    ERROR = DiagnosticStatus.ERROR

    def __init__(self, node: Node, status: Callable[[], tuple[int, str, Mapping[str, Any]]],
                 period: float = 1.0) -> None:
        self.node = node
        self._status = status
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.timer = node.create_timer(period, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._hw = f'{node.get_namespace().rstrip("/")}/{node.get_name()}'

    def publish(self) -> None:
        level, message, values = self._status()
        status = DiagnosticStatus(level=level, name=f'antenna_es: {self._hw}', message=message,
                                  hardware_id=self._hw)
        status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(arr)


class WallRate:
    """Helper for 'do this about every ``period`` s of wall time' inside a busy loop."""

    def __init__(self, period: float) -> None:
        self.period = period
        self._next = time.monotonic() + period

    def due(self) -> bool:
        now = time.monotonic()
        if now >= self._next:
            self._next = now + self.period
            return True
        return False


def service_executor(executor: SingleThreadedExecutor, rounds: int = 4) -> None:
    """Run what is ready (parameter services, slow topics, timers), at most ``rounds`` callbacks,
    without blocking.

    Each round rebuilds the executor's wait set over every entity of the node (about 0.28 ms
    here, measured in-process), so this stops at the first empty one: four ``spin_once(0)``
    rounds cost 1.1 ms when idle, the usual case, and in a lockstep loop every turn stalls the
    round trip.  Each callback runs as ``SingleThreadedExecutor.spin_once`` runs it.
    """
    for _ in range(rounds):
        try:
            handler, _entity, _node = executor.wait_for_ready_callbacks(timeout_sec=0.0)
        except (TimeoutException, ShutdownException, ConditionReachedException):
            return
        handler()
        if handler.exception() is not None:
            raise handler.exception()
        handler.result()


def drain(subscription: Any, handler: Callable[[Any], None]) -> int:
    """Hand every message waiting on ``subscription`` to ``handler`` now, bypassing the executor
    (the hot loops wait on one subscription; others are emptied this way); returns how many."""
    handle, msg_type, raw, n = subscription.handle, subscription.msg_type, subscription.raw, 0
    got = handle.take_message(msg_type, raw)
    while got is not None:
        handler(got[0])
        n += 1
        got = handle.take_message(msg_type, raw)
    return n


#: How often the lockstep hot loops hand the executor a turn (parameter services, diagnostics, slow
#: topics): an executor round costs 100-300 us here, so every 50 ms of wall time, not every step.
SERVICE_PERIOD = 0.05
#: The same for the lockstep pair's loops, whose every executor turn stalls the round trip: 0.2 s
#: still answers a parameter request or a pause well within a second and runs the 1 Hz diagnostics.
#: At 0.05 s a 1.5 s paper run had about 30 turns a node at 0.5-1.2 ms each (timed in a patched
#: copy): about 3 % of its wall time.
LOCKSTEP_SERVICE_PERIOD = 0.2

def readers_short(wanted: Iterable[tuple[Any, int]]) -> list[tuple[str, int, int]]:
    """``(topic, wanted, matched)`` of each ``(publisher, wanted)`` whose writer has matched fewer
    readers than wanted (``wait_subscribers``).  The count is the writer's own; a graph query can
    list a reader the writer has not matched yet.  A None publisher or a zero want is skipped."""
    short = []
    for pub, want in wanted:
        if pub is not None and want:
            have = pub.get_subscription_count()
            if have < want:
                short.append((pub.topic_name, want, have))
    return short


__all__ += ['LOCKSTEP_SERVICE_PERIOD', 'SERVICE_PERIOD', 'WallRate', 'check_config', 'drain', 'readers_short', 'service_executor']


class FastTake:
    """Wait for and take the next message of one subscription, bypassing the executor.

    The lockstep round trip is the hot path: a wait set holding just this
    subscription and a wake-up guard (the :class:`Stopper` triggers it) costs a
    fraction of an executor ``spin_once``.  The subscription stays in the
    executor too, so either path may take a message; both call the same handler.
    """

    def __init__(self, node: Node, subscription: Any, guard: Any, busy_wait: float = 0.0) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        self._ws = _rclpy.WaitSet(1, 1, 0, 0, 0, 0, node.context.handle)
        self._sub = subscription
        self._guard = guard
        self.busy_wait = busy_wait

    def take(self, timeout: float) -> Any | None:
        """The next message, or None after ``timeout`` s (or on a wake-up).

        Polls for up to ``busy_wait`` s of the ``timeout`` first, yielding the CPU between polls
        (``sched_yield``): a process that sleeps through each ~0.2 ms round
        trip comes back with cold caches and, in a VM, on a halted vCPU that
        the hypervisor must wake; polling keeps it warm, and the yield hands
        the CPU to whatever else is runnable on it (the peer it waits for, the
        DDS threads delivering the message) instead of spinning them out.
        """
        handle = self._sub.handle
        msg_type = self._sub.msg_type
        raw = self._sub.raw                  # raw subscriptions hand over the CDR bytes (see nodes.wire)
        got = handle.take_message(msg_type, raw)
        if got is not None:
            return got[0]
        if self.busy_wait > 0.0:
            start = time.perf_counter()
            end = start + min(self.busy_wait, timeout)
            while time.perf_counter() < end:
                os.sched_yield()
                got = handle.take_message(msg_type, raw)
                if got is not None:
                    return got[0]
            timeout -= time.perf_counter() - start      # the whole call lasts at most ``timeout``
            if timeout <= 0.0:
                return None
        ws = self._ws
        ws.clear_entities()
        ws.add_subscription(handle)
        ws.add_guard_condition(self._guard.handle)
        ws.wait(int(timeout * 1e9))
        got = handle.take_message(msg_type, raw)
        return got[0] if got is not None else None


__all__ += ['FastTake']
