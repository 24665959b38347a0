"""core.controller: the controller node's logic without ROS (episodes, zero before samples, diagnostics)."""
import math

import numpy as np
import pytest

from antenna_es.core.controller import ERROR, OK, WARN, Controller
from antenna_es.core.es_law import ESController, ESParams
from antenna_es.core.input_monitor import InputMonitor
from antenna_es.core.safety import SafetyParams, Supervisor

RATE = 500.0


def _controller(**safety) -> Controller:
    return Controller(ESController(ESParams()), Supervisor(SafetyParams(resume_ramp_s=0.0, **safety)), RATE,
                      lockstep=True)


def _run(ctl: Controller, n: int, p: float = 0.7, k0: int = 0) -> np.ndarray:
    out = []
    for k in range(k0, k0 + n):
        t = k / RATE
        assert ctl.receive(t, p, wall=t) is None
        out.append(ctl.command(t))
        ctl.sent(t, wall=t)
    return np.array(out)


def test_zero_torque_before_any_sample_and_the_law_after():
    ctl = Controller(ESController(ESParams()), Supervisor(SafetyParams(resume_ramp_s=0.0)), RATE, lockstep=False)
    assert ctl.command(0.0) == (0.0, 0.0) and ctl.command(0.002) == (0.0, 0.0)     # nothing measured yet
    level, message, _ = ctl.status(None, realtime_clock=False)
    assert level == WARN and 'waiting for /received_power' in message
    ctl.receive(0.004, 0.7, wall=0.004)
    assert ctl.command(0.004) != (0.0, 0.0)


def test_a_limit_that_shapes_most_commands_is_a_warning_and_a_rare_one_a_note():
    ctl = _controller(max_torque_rate=(5.0, 5.0))        # far below the law's slew: nearly every command
    _run(ctl, 200)
    level, message, values = ctl.status(None, realtime_clock=False)
    assert level == WARN and 'max_torque_rate shaped' in message and 'of the last 200 commands' in message
    assert int(values['rate_limited_count']) > 100
    free = _controller(max_torque=(1e3, 1e3))            # never reached: no word of it
    _run(free, 200)
    level, message, _ = free.status(None, realtime_clock=False)
    assert level == OK and 'shaped' not in message and 'saturating' not in message
    rare = _controller(max_torque=(5.7, math.inf))       # reached near the dither peaks only (|cos| > 0.95)
    _run(rare, 200)
    level, message, _ = rare.status(None, realtime_clock=False)
    assert level == OK and message == 'running (saturating)'


def _fed(rate_in: float, epsilon: float = 0.01, stamps_late: float | None = None, limit: float = math.inf,
         keep: bool = False):
    """A timer controller at RATE fed reports at ``rate_in`` Hz for 2 s (stamped ``stamps_late`` s
    before they arrive, when given)."""
    ctl = Controller(ESController(ESParams(epsilon=epsilon)), Supervisor(SafetyParams(resume_ramp_s=0.0)), RATE,
                     lockstep=False)
    ctl.max_delay_over_epsilon = limit
    every = int(round(RATE / rate_in))
    for k in range(int(2 * RATE)):
        t = k / RATE
        if k % every == 0:
            ctl.receive(t, 0.7, t, None if stamps_late is None else t - stamps_late)
        ctl.tick(t)
        ctl.command(t)
        ctl.sent(t, t)
    return ctl if keep else ctl.status(None, realtime_clock=False)


def test_input_rate_age_and_reports_per_dither_period():
    level, message, values = _fed(50.0, stamps_late=0.025)
    assert float(values['input_rate_hz']) == pytest.approx(50.0, rel=1e-9)
    assert float(values['input_age_p50_s']) == pytest.approx(0.025, abs=1e-9)
    assert float(values['input_jitter_s']) < 1e-9
    assert float(values['samples_per_dither_period']) == pytest.approx(50 * 2 * np.pi * 0.01, abs=0.006)
    assert level == WARN and '3.1 power reports per dither period' in message and 'raise epsilon' in message
    level, message, values = _fed(50.0, epsilon=0.05)        # 15.7 reports per period: enough
    assert 'reports per dither period' not in message and 'input_age_p50_s' not in values
    level, message, values = _fed(500.0)
    assert level == OK, message


def test_a_held_report_sent_again_is_not_a_new_one():
    mon = InputMonitor()
    for k in range(100):                       # 500 Hz messages carrying a 100 Hz report each 5th
        t = k / 500
        assert mon.arrived(t, stamp=(k // 5) * 0.01 - 0.02) == (k % 5 == 0)
    s = mon.stats()
    assert s['rate_hz'] == pytest.approx(100.0) and s['age_p50_s'] == pytest.approx(0.02, abs=1e-12)


def test_the_measured_delay_against_the_predicted_limit():
    """d = age + half the report interval; ERROR at d/ε ≥ the limit, WARN within 30 % of it."""
    level, message, _ = _fed(100.0, stamps_late=0.012, limit=1.35)       # (12 + 5) ms = 1.7 ε
    assert level == ERROR and 'measured delay 17.0 ms' in message and 'predicted unstable' in message
    assert 'epsilon must exceed 0.01259 s' in message
    level, message, _ = _fed(100.0, stamps_late=0.006, limit=1.35)       # 1.1 ε
    assert level == WARN and 'within 30% of the predicted limit' in message
    level, message, _ = _fed(100.0, stamps_late=0.002, limit=1.35)       # 0.7 ε
    assert level == OK, message
    ctl = _fed(100.0, stamps_late=0.012, limit=1.35, keep=True)
    assert 'predicted unstable' in ctl.refuse_law(ESParams(epsilon=0.01))
    assert ctl.refuse_law(ESParams(epsilon=0.02)) is None                # 0.85 ε


def test_two_reports_per_dither_period_alias_it():
    level, message, _ = _fed(31.25, epsilon=0.01)                          # 1.96 per 62.8 ms
    assert level == ERROR and 'alias the dither' in message


PERIOD = 1 / RATE


def _timer_controller() -> Controller:
    return Controller(ESController(ESParams()), Supervisor(SafetyParams(resume_ramp_s=0.0)), RATE, lockstep=False)


def _tick(ctl: Controller, ks, late=(), lateness: float = 1.5e-3, given: bool = True) -> None:
    """Ticks for slots k·period (``ks``), 0.1 ms after their slot or ``lateness`` for ``k`` in ``late``."""
    for k in ks:
        t = k * PERIOD + (lateness if k in late else 1e-4)
        ctl.receive(t, 0.7, wall=t)
        ctl.tick(t, k * PERIOD if given else None)
        ctl.command(t)
        ctl.sent(t, wall=t)


def test_late_ticks_and_missed_slots_are_counted_and_a_noticeable_share_warns():
    rare = _timer_controller()                       # 1 late and 1 missed of 402 slots: 0.5 %
    _tick(rare, [k for k in range(1, 403) if k != 200], late={100})
    level, message, values = rare.status(1000, realtime_clock=False)
    assert level == OK and (values['ticks_late'], values['overruns']) == (1, 1)
    assert values['late_threshold_s'] == '0.001000' and values['tick_lateness_max_s'] == '0.001500'
    often = _timer_controller()                      # 2 late and 1 missed of 202 slots: 1.5 %
    _tick(often, [k for k in range(1, 203) if k != 150], late={50, 120})
    level, message, values = often.status(1000, realtime_clock=False)
    assert level == WARN and '2 ticks late (> 1 ms) and 1 missed of the last 202 slots (1.5%)' in message


def test_the_share_is_over_the_last_status_interval_and_the_final_status_over_the_run():
    ctl = _timer_controller()
    _tick(ctl, range(1, 501), late=set(range(10, 25)))      # 15 of 500 late
    assert ctl.status(1000, realtime_clock=False)[0] == WARN
    _tick(ctl, range(501, 1001))                            # none late since
    level, message, values = ctl.status(1000, realtime_clock=False)
    assert level == OK and values['ticks_late'] == 15
    level, message, values = ctl.status(None, realtime_clock=False)    # es_controller's 'stopped' status
    assert level == WARN and '15 ticks late (> 1 ms) and 0 missed of the last 1000 slots (1.5%)' in message


def test_sim_time_timer_ticks_a_slot_late_count_as_missed_not_late():
    ctl = _timer_controller()
    for k in (1, 2, 3, 5, 6, 7, 8):                  # /clock of slot 4 went by before the timer ran
        ctl.tick(k * PERIOD)
    level, message, values = ctl.status(1000, realtime_clock=False)
    assert values['overruns'] == 1 and values['ticks_late'] == 0
    assert level == WARN and '0 ticks late (> 1 ms) and 1 missed of the last 8 slots' in message


def test_a_sample_below_the_gate_is_not_reported_as_h_not_positive():
    """p_min holds h below the floor: that is no 'h <= 0, raise p0' episode; a real h <= 0 still is."""
    law = ESController(ESParams(k1=1e-3, k2=1e-3, p0=-57.0, p_min=-97.0, fade_time=1.0))
    ctl = Controller(law, Supervisor(SafetyParams(resume_ramp_s=0.0)), RATE, lockstep=True)
    events = []
    for k, p in enumerate([-60.0] * 3 + [-100.0] * 3 + [-50.0] * 2):
        t = k / RATE
        ctl.receive(t, p, wall=t)
        ctl.command(t)
        events += ctl.sent(t, wall=t)
    assert law.lost_samples == 3
    assert len(events) == 1 and events[0][0] == 'warning'
    assert events[0][1].startswith('h = p0 - p = -7 <= 0')
