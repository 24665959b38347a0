"""CPU placement (``--pin``) and real-time priorities of a SIL run's nodes."""
from __future__ import annotations

import os

from antenna_es.errors import ConfigError
from antenna_es.sil.params import FOXGLOVE, REALTIME_HELPER_PRIORITY, RECORDER, SCENE_MARKERS


def cpu_layout(mode: str, pin: str, available: set[int] | None = None) -> dict[str, set[int]]:
    """CPU affinity per node for ``pin`` = ``auto`` (empty: no pinning).

    Lockstep is a strict ping-pong between plant_simulator and es_controller,
    and both poll for the other's message (``busy_wait``, yielding between
    polls).  Each gets a CPU of its own, so the waiting side stays on a warm,
    running CPU: a sleeping one comes back with cold caches and, in a VM, on a
    halted vCPU that the hypervisor must wake for every message.  The source,
    the recorder, scene_markers and foxglove_server share the plant's CPU, which idles while the controller
    works (it polls, yielding, meanwhile).  Two pollers on one CPU hand over
    worse than two sleepers (a yield is no sleep), so with a single CPU
    run_sil leaves ``busy_wait`` at 0.  Measurements: docs/nodes.md.

    Realtime: es_controller gets a CPU of its own, as a control loop does on a
    gimbal computer (``taskset``/``isolcpus``), so the plant, the source and
    the recorder never preempt its ticks.
    """
    if pin == 'off':
        return {}
    if pin != 'auto':
        raise ConfigError(f'pin {pin!r} is unknown; allowed: auto, off')
    cpus = sorted(available if available is not None else os.sched_getaffinity(0))
    if len(cpus) < 2:
        return {}
    first, rest = {cpus[0]}, set(cpus[1:])
    if mode == 'lockstep':
        second = {cpus[1]}
        others = first | set(cpus[2:])
        return {'plant_simulator': first, 'es_controller': second, 'signal_source': others, RECORDER: others,
                SCENE_MARKERS: others, FOXGLOVE: others}
    return {'es_controller': first, 'plant_simulator': rest, 'signal_source': rest, RECORDER: rest,
            SCENE_MARKERS: rest, FOXGLOVE: rest}


def helper_priorities(mode: str, loop_priority: int) -> dict[str, int]:
    """SCHED_FIFO priorities that ``antenna-es run`` gives the nodes that set none themselves
    (signal_source, the recorder): realtime only, when the plant's ``rt_priority`` (``loop_priority``)
    is set, and below it.  Normal-scheduled, they were the weak link under load: the plant and the
    controller exchange shared-memory messages with them (/clock to the source, every topic to the
    recorder), and with three busy processes a run with only the plant and the controller real-time
    still had 65 schedule resets in a minute, 5 with these two real-time too (docs/gimbal.md,
    "Real-time scheduling on a control computer")."""
    if mode != 'realtime' or loop_priority <= 0:
        return {}
    priority = max(1, min(REALTIME_HELPER_PRIORITY, loop_priority - 1))
    return {'signal_source': priority, RECORDER: priority}
