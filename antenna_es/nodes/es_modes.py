"""es_controller's pointing modes on ROS, and its services.

``~/mode`` (std_msgs/String, the mode's name; reliable, transient-local, depth 1: a late
joiner gets the current mode) on every change; the encoders from ``/joint_states``
(:class:`antenna_es.nodes.encoders.Encoders`) for SEARCH and PROGRAM; the services
``~/search``, ``~/peak``, ``~/hold``, ``~/program`` (std_srvs/Trigger: success false
with the reason when the switch is not possible) and ``~/enable`` (std_srvs/SetBool).
The logic is core's (:class:`antenna_es.core.controller.Controller`,
:func:`antenna_es.core.pointing.build_modes`).
"""
from __future__ import annotations

from functools import partial
from typing import Any

from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from antenna_es.core.modes import ModeManager
from antenna_es.core.pointing import build_modes
from antenna_es.core.timing import sample_time
from antenna_es.nodes.encoders import Encoders
from antenna_es.nodes.qos import LATCHED_QOS
from antenna_es.nodes.specs import modes_from

#: service name → the mode it commands
MODE_SERVICES = (('search', 'SEARCH'), ('peak', 'PEAKING'), ('hold', 'HOLD'), ('program', 'PROGRAM'))


def mode_manager(values: dict[str, Any], law, safety) -> ModeManager | None:
    """The ModeManager of es_controller's ``modes.*`` values on ``law`` within the supervisor's limits
    ``safety`` (SafetyParams); None when modes.enabled is false."""
    cfg, plant, beamwidth = modes_from(values)
    if not cfg.enabled:
        return None
    soft = (safety.soft_limit_lower, safety.soft_limit_upper) if safety.has_soft_limits else None
    return build_modes(cfg, law, plant, beamwidth, float(cfg.floor), soft, safety.max_torque)


class ModesPort:
    """The mode topic, the encoders and the services of es_controller ``node`` (its ``ctl`` built)."""

    def __init__(self, node: Any) -> None:
        self.node, self.ctl = node, node.ctl
        self.encoders: Encoders | None = None
        self.pub: Any = None
        self.mode = ''
        if self.ctl.modes is not None:
            self.pub = node.create_publisher(String, '~/mode', LATCHED_QOS)
            self.encoders = Encoders(node, node.joints, node.rate_hz, node.trigger == 'sample', self._reading)
        self.services = [node.create_service(SetBool, '~/enable', self.on_enable)]
        for name, mode in MODE_SERVICES:
            self.services.append(node.create_service(Trigger, f'~/{name}', partial(self.on_mode, mode)))

    def attach(self, executor: Any, stopper: Any) -> None:
        if self.encoders is not None:
            self.encoders.attach(executor, stopper)

    def _law_time(self) -> float:
        node = self.node
        return sample_time(self.ctl.samples, node.rate_hz) if node.trigger == 'sample' else node._now()

    def _reading(self, stamp: float, theta, theta_dot) -> None:
        # lockstep: the stamp is the sample's law time; else the reading is as fresh as its arrival
        self.ctl.joint_state(stamp if self.node.trigger == 'sample' else self.node._now(), theta, theta_dot)

    def before_command(self, t: float) -> None:
        """The encoders of law time ``t`` into the controller (lockstep: waits for the sample's)."""
        if self.encoders is not None:
            self.encoders.latest(t)

    def after_command(self) -> str:
        """Publish the mode if it changed; the mode ('' with the modes off)."""
        if self.pub is not None and self.ctl.modes.mode != self.mode:
            self.mode = self.ctl.modes.mode
            self.pub.publish(String(data=self.mode))
        return self.mode

    def on_mode(self, mode: str, _request: Any, response: Any) -> Any:
        why = self.ctl.request_mode(mode, self._law_time())
        response.success = why is None
        response.message = why or f'mode {mode}'
        text = f'~/{dict((m, n) for n, m in MODE_SERVICES)[mode]}: {response.message}'
        if why is None:                    # (rclpy fixes a call site's severity: one each)
            self.node.get_logger().info(text)
        else:
            self.node.get_logger().warning(text)
        return response

    def on_enable(self, request: Any, response: Any) -> Any:
        sup = self.ctl.safety
        was = sup.status.enabled
        sup.set_enabled(bool(request.data), self._law_time())
        state = 'enabled' if request.data else 'disabled'
        response.success = True
        response.message = (f'already {state}' if was == bool(request.data) else
                            state + (f': torque ramps up over {sup.params.resume_ramp_s:g} s'
                                     if request.data else ': zero torque'))
        self.node.get_logger().info(f'~/enable: {response.message}')
        return response
