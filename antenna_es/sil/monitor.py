"""The run's monitor: an rclpy node in the calling process, in the graph's domain."""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from antenna_es.launch import NodeFailed


class Monitor:
    """Follows the plant's and the controller's /diagnostics and sets parameters; ``dds_profile``: the graph's Fast DDS
    profiles file, for this process's participant too (Fast DDS reads it when the first one starts)."""

    def __init__(self, domain_id: int, dds_profile: Path | None = None) -> None:
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        os.environ.pop('ROS_LOCALHOST_ONLY', None)
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        self.rclpy = rclpy
        self.context = rclpy.Context()
        if dds_profile is not None:
            os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(dds_profile)
        try:
            rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=_no_signals())
            self.node = rclpy.create_node('antenna_es_run', context=self.context)
        finally:
            if dds_profile is not None:          # for this process only, not for the nodes it starts
                os.environ.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.plant_status: dict[str, str] = {}
        #: es_controller's last status (values, and its message as '_message')
        self.controller_status: dict[str, str] = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 50)

    def _on_diag(self, msg: Any) -> None:
        for st in msg.status:
            node = st.hardware_id.rsplit('/', 1)[-1]
            if node in ('plant_simulator', 'es_controller'):
                values = {kv.key: kv.value for kv in st.values}
                values['_message'] = st.message
                if node == 'plant_simulator':
                    self.plant_status = values
                else:
                    self.controller_status = values

    def spin(self, seconds: float) -> None:
        self.executor.spin_once(timeout_sec=seconds)

    def subscribers(self, topic: str) -> set[str]:
        return {info.node_name for info in self.node.get_subscriptions_info_by_topic(topic)}

    def set_parameter(self, node: str, name: str, value: Any, timeout: float) -> None:
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient
        client = AsyncParameterClient(self.node, node)
        if not client.wait_for_services(timeout_sec=timeout):
            raise NodeFailed(f'{node} offers no parameter services after {timeout:g} s')
        future = client.set_parameters([Parameter(name, value=value)])
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise NodeFailed(f'{node} did not answer setting {name} within {timeout:g} s')
            self.executor.spin_once(timeout_sec=0.05)
        result = future.result().results[0]
        if not result.successful:
            raise NodeFailed(f'{node} refused {name} = {value!r}: {result.reason}')

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def _no_signals() -> Any:
    from rclpy.signals import SignalHandlerOptions
    return SignalHandlerOptions.NO
