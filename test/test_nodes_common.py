"""Helpers shared by the node tests (QoS, parameter-service calls); holds no tests itself."""
from __future__ import annotations

import math

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Lossless reception of a few seconds of 500 Hz topics in the probe.
DEEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000, reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def set_params(probe, node_name: str, params: dict, timeout: float = 10.0):
    """Set parameters through the node's services; returns the SetParametersResult list."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(probe.node, node_name)
    probe.spin_until(lambda: client.services_are_ready(), timeout, f'{node_name} parameter services')
    future = client.set_parameters([Parameter(k, value=v) for k, v in params.items()])
    probe.spin_until(future.done, timeout, f'{node_name} set_parameters reply')
    return future.result().results


def get_params(probe, node_name: str, names: list[str], timeout: float = 10.0) -> dict:
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(probe.node, node_name)
    probe.spin_until(lambda: client.services_are_ready(), timeout, f'{node_name} parameter services')
    future = client.get_parameters(names)
    probe.spin_until(future.done, timeout, f'{node_name} get_parameters reply')
    return {n: parameter_value_to_python(v) for n, v in zip(names, future.result().values)}


def finite(x) -> bool:
    return all(math.isfinite(v) for v in x)
