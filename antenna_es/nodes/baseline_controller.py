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

from antenna_es.core.baselines import BaselineLaw, cernml_tuning, make_baseline
from antenna_es.errors import ConfigError
from antenna_es.nodes.encoders import Encoders
from antenna_es.nodes.es_controller import EsController
from antenna_es.nodes.runtime import Stopper, exit_process, run_node
from antenna_es.nodes.specs import BASELINE_CONTROLLER


class BaselineController(EsController):
    EXTRA_PARAMS = BASELINE_CONTROLLER

    def __init__(self, stopper: Stopper) -> None:
        super().__init__(stopper)
        if self.ctl.modes is not None:
            raise ConfigError("parameter 'modes.enabled' = true: the pointing modes drive es_controller's ES law; "
                              'baseline_controller runs its baseline alone (allowed: modes.enabled false)')
        v = self.params.values
        bw = v['beamwidth']
        baseline = make_baseline(v['controller'], v['power_model'], bw if bw > 0 else None, self._cernml(v))
        self.encoders = Encoders(self, self.joints, self.rate_hz, self.trigger == 'sample')
        self.ctl.law = BaselineLaw(self.ctl.law.params, baseline, self.encoders.latest)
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
        self.encoders.attach(executor, stopper)
        super().run(executor, stopper)


def main(args: list[str] | None = None) -> None:
    exit_process(run_node(BaselineController, args))


if __name__ == '__main__':
    sys.exit(main())
