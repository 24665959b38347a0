"""``baseline_controller``: the comparison baselines (classical ES, step-track, cernml_es) as a drop-in node.

Same topics, parameters and safety layer as ``es_controller`` (it *is* that
node with another law): power on ``/received_power``, commands on
``/effort_controller/commands``, ``~/enable``, the watchdog, saturation and
the rest of :mod:`antenna_es.core.safety`.  Unlike the ES law, the baselines
need the encoder angles: it subscribes to ``/joint_states`` for the law (that
is their point of comparison, see docs/results.md).

Extra parameters: ``controller`` (``classical_es`` | ``step_track`` | ``cernml_es``),
``power_model`` and ``beamwidth`` (rad) to scale the baseline to the pattern
(:func:`antenna_es.core.baselines.make_baseline`), and ``cernml.*`` for
``cernml_es`` (the library's gain and amplitude, the adaptive target; h uses the
law's ``p0``).  The node keeps the name
``es_controller`` (its parameters file, ``~/state`` and diagnostics are that
slot's), so ``antenna-es run --controller NAME`` swaps only the law; rename it
with ``--ros-args -r __node:=...`` when running both.
"""
from __future__ import annotations

import sys
from typing import Any

import numpy as np
from sensor_msgs.msg import JointState

from antenna_es.core.baselines import BaselineLaw, cernml_tuning, make_baseline
from antenna_es.nodes.es_controller import EsController
from antenna_es.nodes.lockstep import take_until
from antenna_es.nodes.qos import LOCKSTEP_QOS
from antenna_es.nodes.rclpy_private import FastTake, drain
from antenna_es.nodes.runtime import Stopper, exit_process, run_node, seconds_from_stamp
from antenna_es.nodes.specs import BASELINE_CONTROLLER
from antenna_es.nodes.wire import joint_values

#: lockstep: longest wait for the joint state of the sample being answered, s (the plant's own
#: lockstep_timeout: a lockstep run must not depend on the host's speed)
JOINT_WAIT = 1.0


class BaselineController(EsController):
    EXTRA_PARAMS = BASELINE_CONTROLLER

    def __init__(self, stopper: Stopper) -> None:
        super().__init__(stopper)
        v = self.params.values
        bw = v['beamwidth']
        baseline = make_baseline(v['controller'], v['power_model'], bw if bw > 0 else None, self._cernml(v))
        self._theta = None
        self._theta_dot = None
        self._js_time: float | None = None          # stamp of the latest joint state, s
        self._waited_first = False                  # waited (once) for the first joint state
        self._js_sub = self.create_subscription(JointState, '/joint_states', self._on_encoders, LOCKSTEP_QOS)
        self._js_fast: FastTake | None = None
        self.ctl.law = BaselineLaw(self.ctl.law.params, baseline, self._latest_encoders)
        self.get_logger().info(f'baseline {v["controller"]} (scaled to {v["power_model"]}'
                               f'{f", θ3dB {bw:g} rad" if bw > 0 else ""}) on encoder angles from /joint_states')

    @staticmethod
    def _cernml(v: dict[str, Any]) -> dict[str, Any]:
        """cernml_es's fields: the pattern's tuning, then the cernml.* parameters that are set."""
        bw = v['beamwidth']
        fields = cernml_tuning('', v['power_model'], bw if bw > 0 else None, v['p0'], None)
        for name in ('gain', 'amplitude', 'cost_target'):
            if v[f'cernml.{name}'] > 0:
                fields[name] = v[f'cernml.{name}']
        return fields

    def run(self, executor: Any, stopper: Stopper) -> None:
        self._js_fast = FastTake(self, self._js_sub, self.guard, executor)
        self._stopper = stopper
        super().run(executor, stopper)

    def _latest_encoders(self, t: float):
        """The encoder reading for law time ``t``: every pending /joint_states message is taken now
        (the lockstep hot path services only the power subscription, so waiting for the executor
        would close the PD loop on stale angles).

        In lockstep (``trigger:=sample``) the plant publishes sample k's joint states just after
        its power sample, and the polling controller can take the power first.  A joint state
        stamped exactly one period before ``t`` is that race: wait (at most ``JOINT_WAIT`` s) for
        the one of ``t``, so the loop closes on θ(t_k) as core.loop does, run after run; the
        first sample waits (once) for the first joint state the same way.  Any other stamp (a
        gimbal's wall-clock stamps, a gap) is used as it is.
        """
        drain(self._js_sub, self._on_encoders)
        if self.trigger == 'sample' and self._behind(t):
            self._waited_first = True
            self._await_joint_state(t)
        return self._theta, self._theta_dot

    def _behind(self, t: float) -> bool:
        """Lockstep: is the joint state of ``t`` still on its way (none yet at the first sample,
        or the latest is stamped exactly one period before ``t``)?"""
        if self._js_time is None:
            return not self._waited_first          # sample 0's comes just after it
        period = 1.0 / self.rate_hz
        return abs(t - period - self._js_time) < 0.25 * period

    def _await_joint_state(self, t: float) -> None:
        """Take joint states until one of ``t`` (within half a period) is in, at most JOINT_WAIT s."""
        half = 0.5 / self.rate_hz
        if not take_until(self._js_fast, self._on_encoders, lambda: self._js_time is not None
                          and self._js_time >= t - half, JOINT_WAIT, self._stopper):
            last = 'none yet' if self._js_time is None else f'the one of {self._js_time:.3f} s'
            self.get_logger().warning(f'no /joint_states for t = {t:.3f} s within {JOINT_WAIT:g} s; '
                                      f'closing the loop on {last}', throttle_duration_sec=5.0)

    def _on_encoders(self, msg: JointState) -> None:
        values = joint_values(msg, self.joints)
        if values is None or not np.all(np.isfinite(values[0])):
            self.get_logger().warning(f'/joint_states lacks joints {self.joints}', throttle_duration_sec=5.0)
            return
        self._theta = np.array(values[0])
        self._theta_dot = np.nan_to_num(np.array(values[1]))      # (no rates in the message: zero)
        self._js_time = seconds_from_stamp(msg.header.stamp)


def main(args: list[str] | None = None) -> None:
    exit_process(run_node(BaselineController, args))


if __name__ == '__main__':
    sys.exit(main())
