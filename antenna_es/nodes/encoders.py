"""The encoder reading a controller closes a loop on: ``/joint_states``, and in lockstep the one of the
sample being answered (baseline_controller's law, es_controller's SEARCH and PROGRAM modes)."""
from __future__ import annotations

from typing import Any, Callable

import numpy as np
from sensor_msgs.msg import JointState

from antenna_es.nodes.lockstep import take_until
from antenna_es.nodes.qos import LOCKSTEP_QOS
from antenna_es.nodes.rclpy_private import FastTake, drain
from antenna_es.nodes.runtime import Stopper, seconds_from_stamp
from antenna_es.nodes.wire import joint_values

#: lockstep: longest wait for the joint state of the sample being answered, s (the plant's own
#: lockstep_timeout: a lockstep run must not depend on the host's speed)
JOINT_WAIT = 1.0


class Encoders:
    """``/joint_states`` of ``joints`` for ``node`` (``rate_hz``: its control rate; ``lockstep``: trigger
    sample).  ``on_reading(stamp, θ, θ̇)`` is called with each valid message (angles rad, rates rad/s
    with a missing rate as 0, stamp s)."""

    def __init__(self, node: Any, joints: list[str], rate_hz: float, lockstep: bool,
                 on_reading: Callable[[float, np.ndarray, np.ndarray], None] | None = None) -> None:
        self.node, self.joints, self.rate_hz, self.lockstep = node, joints, rate_hz, lockstep
        self.on_reading = on_reading
        self.sub = node.create_subscription(JointState, '/joint_states', self.on_message, LOCKSTEP_QOS)
        self.theta: np.ndarray | None = None
        self.theta_dot: np.ndarray | None = None
        self.time: float | None = None             # stamp of the latest joint state, s
        self._waited_first = False                 # waited (once) for the first joint state
        self._fast: FastTake | None = None
        self._stopper: Stopper | None = None

    def attach(self, executor: Any, stopper: Stopper) -> None:
        """Before the control loop runs: the fast path that takes joint states without the executor."""
        self._fast = FastTake(self.node, self.sub, self.node.guard, executor)
        self._stopper = stopper

    def latest(self, t: float) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The encoder reading for law time ``t``: every pending /joint_states message is taken now
        (the lockstep hot path services only the power subscription, so waiting for the executor
        would close the loop on stale angles).

        In lockstep the plant publishes sample k's joint states just after its power sample, and
        the polling controller can take the power first.  A joint state stamped exactly one period
        before ``t`` is that race: wait (at most ``JOINT_WAIT`` s) for the one of ``t``, so the loop
        closes on θ(t_k) as core.loop does, run after run; the first sample waits (once) for the
        first joint state the same way.  Any other stamp (a gimbal's wall-clock stamps, a gap) is
        used as it is.
        """
        drain(self.sub, self.on_message)
        if self.lockstep and self._fast is not None and self._behind(t):
            self._waited_first = True
            self._await(t)
        return self.theta, self.theta_dot

    def _behind(self, t: float) -> bool:
        if self.time is None:
            return not self._waited_first          # sample 0's comes just after it
        period = 1.0 / self.rate_hz
        return abs(t - period - self.time) < 0.25 * period

    def _await(self, t: float) -> None:
        """Take joint states until one of ``t`` (within half a period) is in, at most JOINT_WAIT s."""
        half = 0.5 / self.rate_hz
        if not take_until(self._fast, self.on_message, lambda: self.time is not None and self.time >= t - half,
                          JOINT_WAIT, self._stopper):
            last = 'none yet' if self.time is None else f'the one of {self.time:.3f} s'
            self.node.get_logger().warning(f'no /joint_states for t = {t:.3f} s within {JOINT_WAIT:g} s; '
                                           f'closing the loop on {last}', throttle_duration_sec=5.0)

    def on_message(self, msg: JointState) -> None:
        values = joint_values(msg, self.joints)
        if values is None or not np.all(np.isfinite(values[0])):
            self.node.get_logger().warning(f'/joint_states lacks joints {self.joints} (or a finite angle of them)',
                                           throttle_duration_sec=5.0)
            return
        self.theta = np.array(values[0])
        self.theta_dot = np.nan_to_num(np.array(values[1]))      # (no rates in the message: zero)
        self.time = seconds_from_stamp(msg.header.stamp)
        if self.on_reading is not None:
            self.on_reading(self.time, self.theta, self.theta_dot)
