"""The lockstep nodes' per-sample work for the plain case, in as few steps as the general path allows.

In a lockstep run each node's share of a step is a handful of Python calls,
but in the graph it runs after a middleware wait with cold caches, at four to
five times its cost hot in a loop (``step_trace``, docs/nodes.md).  For the
plain case this module does the same arithmetic in fewer calls:

* :class:`PlantSample`: the plant's sample ``k -> k + 1`` and its power in one
  compiled call: hold the torque, the RK4 steps (the very kernel
  :class:`~antenna_es.core.plant.Trajectory` calls), the finiteness check and
  the ``paper`` power model's arithmetic as :class:`~antenna_es.core.power.PowerMeter`
  does it in Python floats (no FMA contraction: the kernel's ``contract`` flag
  stays inside the kernel).  Plain: the ``paper`` power model with no noise,
  at beacon level 0 dB.
* :func:`plain_sample`: the controller's screening, law step and supervisor
  for one power sample, when the supervisor would pass the law's torque
  through unchanged (enabled, fresh, the resume ramp over, no torque, rate or
  soft limits) and the law has no gate or saturation and a valid cost
  ``h > 0``.

Both give the general path's numbers bit for bit and leave the same state
(tests drive both paths side by side); outside the plain case they change
nothing and the caller takes the general path.
"""
from __future__ import annotations

import math

import numpy as np

from antenna_es.core.es_law import SCALAR_DITHERS, ESController
from antenna_es.core.geometry import direction_to_angles
from antenna_es.core.plant import MODELS, PlantParams, Trajectory
from antenna_es.core.power import PowerParams
from antenna_es.core.safety import SafetyParams, Supervisor

__all__ = ['PlantSample', 'plain_power', 'plain_params', 'plain_sample']


def plain_power(params: PowerParams, beacon_db: float = 0.0) -> bool:
    """Whether :class:`PlantSample` computes this power model's samples (else PowerMeter does)."""
    return params.model == 'paper' and params.noise_std == 0.0 and beacon_db == 0.0   # (paper: no quantisation)


class PlantSample:
    """One plant sample in one compiled call (see the module text).

    ``c`` holds the call's constants: model index, inertias, dampings, dt,
    steps, the source's angles (:meth:`set_source`), p_ref and offset.
    """

    def __init__(self, plant: PlantParams, power: PowerParams, dt: float, steps: int) -> None:
        from antenna_es.core import _rk4
        self._kernel = _rk4.step_paper_power
        self.c = np.array([MODELS.index(plant.model), *plant.inertia, *plant.damping, dt, steps, 0.0, 0.0,
                           power.p_ref, power.offset], dtype=float)

    def set_source(self, direction: np.ndarray) -> None:
        """The source's unit direction (base frame), as :meth:`PowerMeter.set_source
        <antenna_es.core.power.PowerMeter.set_source>` takes it."""
        self.c[8:10] = direction_to_angles(np.array(direction, dtype=float))

    def __call__(self, traj: Trajectory, tau1: float, tau2: float) -> float:
        """Hold ``(tau1, tau2)`` in ``traj.tau``, step ``traj`` and return the received power of its new
        posture; NaN when the state is no longer finite (then ``traj`` holds that state)."""
        return self._kernel(traj.x, traj.tau, tau1, tau2, self.c)


def plain_params(law: ESController, safety: SafetyParams) -> bool:
    """Whether this law and these limits allow :func:`plain_sample` at all: the paper's law itself (a
    subclass's ``step_one`` is its own), with no gate and no saturation, and no torque, rate or soft
    limits in the supervisor."""
    prm = law.params
    return (type(law) is ESController and prm.p_min == -math.inf and math.isinf(prm.max_torque[0])
            and math.isinf(prm.max_torque[1])
            and not (safety.has_torque_limit or safety.has_rate_limit or safety.has_soft_limits))


def plain_sample(law: ESController, sup: Supervisor, t: float, p: float) -> tuple[float, float] | None:
    """``sup.accept_sample(t, p)``, ``law.step_one(t, p)`` and ``sup.command_pair(t, τ)`` in one, for the
    plain case (only where :func:`plain_params` holds; the caller checks that once per parameter
    change or change of law); None, with nothing changed, when this sample is not plain.

    The state it writes is exactly what the three calls write for such a sample (this module and the
    two classes are one package: it sets their private fields as their own methods do).
    """
    st = sup.status
    prm = law.params
    h = prm.p0 - p
    # not plain: a screened-out sample (NaN fails the comparison), disabled, or stale before it
    # (the general path counts the episode's end and starts the resume ramp), an invalid cost
    if not (abs(p) <= sup.params.max_abs_power) or not st.enabled or st.stale or not h > 0.0:
        return None
    resume = sup._t_resume
    if resume is not None and sup.params.resume_ramp_s != 0 and (t - resume) / sup.params.resume_ramp_s < 1.0:
        return None                                # the resume ramp still scales the torque
    # accept_sample
    sup._t_sample = t
    # step_one (no gate: valid and not lost; no saturation)
    if law.t_last is not None:
        law.phase += (t - law.t_last) / prm.epsilon
    law.t_last = t
    u1, u2 = SCALAR_DITHERS[prm.dither](law.phase)
    scale = h / prm.epsilon
    tau1 = scale * (prm.k1 * u1)
    tau2 = scale * (prm.k2 * u2)
    # command_pair: fresh (t - _t_sample = 0), enabled, ramp 1 (1.0 * x is x), no limits
    st.flags = []
    sup._t_last = t
    st.ramp = 1.0
    st.saturating = st.rate_limited = st.limit_active = st.limits_checked = False
    sup._last_tau = (tau1, tau2)
    return tau1, tau2
