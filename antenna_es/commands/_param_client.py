"""A parameter client of a live node through the standard parameter services (rcl_interfaces), for
``antenna-es param``: what ros2cli's ros2param does, without ros2cli.

Every wait is bounded by the command's ``--timeout``: discovering the node, its services coming up, each
answer.  The ROS domain is $ROS_DOMAIN_ID's (0 when unset), as for any ROS 2 process.
"""
from __future__ import annotations

import os
import re
import time
from typing import Any

from antenna_es.errors import AntennaEsError

#: a fully qualified node name: /name or /ns/.../name (ROS 2 name tokens)
_NODE_NAME = re.compile(r'/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*')
#: settled once the list of nodes seen has not changed for this long (``list`` without a node)
GRAPH_SETTLE_S = 0.5


class ParamError(AntennaEsError):
    """A node, service, parameter or answer ``antenna-es param`` could not get (exit 2)."""


def absolute_name(name: str) -> str:
    """``es_controller`` → ``/es_controller`` (as ros2node's get_absolute_node_name); bad names refused."""
    if not _NODE_NAME.fullmatch(name):
        raise ParamError(f'node name {name!r} is not a ROS node name; expected NAME or /NAMESPACE/NAME '
                         '(letters, digits, underscores), e.g. es_controller')
    return name if name.startswith('/') else '/' + name


def domain_id(environ: dict[str, str] | None = None) -> int:
    """$ROS_DOMAIN_ID (0 when unset or empty), checked: rclpy would fail on it with a traceback."""
    text = (os.environ if environ is None else environ).get('ROS_DOMAIN_ID', '').strip()
    if not text:
        return 0
    if not text.isdigit() or int(text) > 232:
        raise ParamError(f'ROS_DOMAIN_ID={text!r} is not a ROS domain id; allowed: a whole number 0-232')
    return int(text)


def _full(namespace: str, name: str) -> str:
    return namespace.rstrip('/') + '/' + name


def _hidden(full_name: str) -> bool:
    return full_name.rsplit('/', 1)[-1].startswith('_')


class ParamClient:
    """A hidden rclpy node in a context of its own that calls other nodes' parameter services.

    A context manager; ``timeout``: the longest wait, in seconds, for each step.
    """

    def __init__(self, timeout: float):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.timeout = float(timeout)
        self.domain = domain_id()
        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context, domain_id=self.domain)
        self.node = rclpy.create_node(f'_antenna_es_param_{os.getpid()}', context=self.context,
                                      start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._clients: dict[str, Any] = {}

    def __enter__(self) -> 'ParamClient':
        return self

    def __exit__(self, *exc) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)

    # -- the graph ---------------------------------------------------------------------------
    def node_names(self, include_hidden: bool = False) -> list[str]:
        names = {_full(ns, n) for n, ns in self.node.get_node_names_and_namespaces()}
        names.discard(self.node.get_fully_qualified_name())
        return sorted(n for n in names if include_hidden or not _hidden(n))

    def wait_for_node(self, name: str) -> str:
        """``name`` as an absolute node name, once discovered; ParamError after the timeout."""
        full = absolute_name(name)
        deadline = time.monotonic() + self.timeout
        while full not in self.node_names(include_hidden=True):
            if time.monotonic() > deadline:
                seen = ', '.join(self.node_names()) or 'none'
                raise ParamError(f'node {full!r} not found in ROS domain {self.domain} within {self.timeout:g} s '
                                 f'(nodes seen: {seen}); is it running, with this ROS_DOMAIN_ID?')
            self.executor.spin_once(timeout_sec=0.02)
        return full

    def wait_for_graph(self, include_hidden: bool = False) -> list[str]:
        """Every node seen once the list has settled (:data:`GRAPH_SETTLE_S`), or at the timeout."""
        deadline = time.monotonic() + self.timeout
        seen, since = self.node_names(include_hidden), time.monotonic()
        while time.monotonic() < deadline and (not seen or time.monotonic() - since < GRAPH_SETTLE_S):
            self.executor.spin_once(timeout_sec=0.02)
            now = self.node_names(include_hidden)
            if now != seen:
                seen, since = now, time.monotonic()
        return seen

    # -- service calls -----------------------------------------------------------------------
    def _client(self, node: str) -> Any:
        if node not in self._clients:
            from rclpy.parameter_client import AsyncParameterClient
            client = AsyncParameterClient(self.node, node)
            deadline = time.monotonic() + self.timeout
            while not client.services_are_ready():
                if time.monotonic() > deadline:
                    raise ParamError(f'node {node!r} offers no parameter services within {self.timeout:g} s '
                                     f'({node}/list_parameters, get_parameters, set_parameters, ...)')
                self.executor.spin_once(timeout_sec=0.02)
            self._clients[node] = client
        return self._clients[node]

    def _call(self, node: str, service: str, future: Any) -> Any:
        self.executor.spin_until_future_complete(future, timeout_sec=self.timeout)
        if not future.done():
            future.cancel()
            raise ParamError(f'no answer from {node}/{service} within {self.timeout:g} s')
        if future.exception() is not None:
            raise ParamError(f'{node}/{service} failed: {future.exception()}')
        return future.result()

    def list(self, node: str, prefixes: list[str] | None = None) -> list[str]:
        """Parameter names of ``node`` (sorted), those under ``prefixes`` if given."""
        answer = self._call(node, 'list_parameters', self._client(node).list_parameters(prefixes=prefixes or None))
        return sorted(answer.result.names)

    def describe(self, node: str, names: list[str]) -> dict[str, Any]:
        """``ParameterDescriptor`` of each name; a name the node lacks is missing from the dict."""
        client = self._client(node)
        answer = self._call(node, 'describe_parameters', client.describe_parameters(names))
        if len(answer.descriptors) == len(names):
            return {d.name: d for d in answer.descriptors}
        out = {}                                 # one undeclared name empties the whole answer: one by one
        for name in names:
            got = self._call(node, 'describe_parameters', client.describe_parameters([name])).descriptors
            if got:
                out[name] = got[0]
        return out

    def get(self, node: str, names: list[str]) -> dict[str, Any]:
        """``ParameterValue`` of each name; a name that is not declared or has no value is missing."""
        client = self._client(node)
        answer = self._call(node, 'get_parameters', client.get_parameters(names))
        if len(answer.values) == len(names):
            return dict(zip(names, answer.values))
        out = {}                                 # one unset name empties the whole answer: one by one
        for name in names:
            got = self._call(node, 'get_parameters', client.get_parameters([name])).values
            if got:
                out[name] = got[0]
        return out

    def set(self, node: str, parameters: list[Any]) -> list[Any]:
        """Set ``rcl_interfaces/msg/Parameter`` messages, each on its own (SetParameters, as
        ``ros2 param set`` and ``load``); one ``SetParametersResult`` each, in order."""
        answer = self._call(node, 'set_parameters', self._client(node).set_parameters(parameters))
        if len(answer.results) != len(parameters):
            raise ParamError(f'{node}/set_parameters answered {len(answer.results)} results for '
                             f'{len(parameters)} parameters')
        return list(answer.results)
