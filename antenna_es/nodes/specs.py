"""The nodes' parameter tables: name, default, meaning, unit and what is allowed, one :class:`Param` each.

Kept apart from the node adapters, as generate_parameter_library keeps a ROS 2
node's parameters in a definition file of their own; docs/nodes.md lists them.
Each node module exposes its table as ``PARAMS``.
"""
from __future__ import annotations

import json
import math
from dataclasses import fields

import numpy as np

from antenna_es.bag.writer import DEFAULT_CHUNK_SIZE
from antenna_es.core.acquisition import PATTERNS, SearchParams
from antenna_es.core.baselines import BASELINES
from antenna_es.core.beacon import BeaconParams
from antenna_es.core.es_law import DITHERS, ESParams
from antenna_es.core.modes import LOSS_POLICIES
from antenna_es.core.plant import MODELS, PlantParams, initial_state
from antenna_es.core.pointing import ModesConfig
from antenna_es.core.power import POWER_MODELS, PowerParams
from antenna_es.core.receiver import ReceiverParams
from antenna_es.core.scenario import Scenario
from antenna_es.core.source import MOTIONS, SourceParams
from antenna_es.errors import ConfigError
from antenna_es.nodes.params import Param, check_config

__all__ = ['BAG_PLAYER', 'BAG_RECORDER', 'BASELINE_CONTROLLER', 'ES_CONTROLLER', 'FOXGLOVE_SERVER', 'MAX_DEPTH',
           'PLANT_SIMULATOR', 'SCENE_MARKERS',
           'POWER_OPTIONAL', 'SIGNAL_SOURCE', 'controller_check', 'parse_custom_data', 'plant_check', 'plant_from',
           'player_check', 'power_from', 'receiver_from', 'recorder_check', 'ES_KEYS', 'SAFETY_KEYS', 'law_from',
           'safety_from', 'MODES', 'modes_from']


_PLANT = PlantParams()
_SCENARIO = Scenario()
_POWER_TEXT = {
    'p_ref': ('paper model: p = p_ref − h', 'paper units'),
    'offset': ('paper model: constant of h = ½|θ − θd|² + offset', 'paper units'),
    'peak_dbm': ('gaussian/airy: power on boresight', 'dBm'),
    'beamwidth': ('gaussian/airy: half-power beamwidth θ3dB', 'rad'),
    'floor_dbm': ('receiver noise floor (added in linear power)', 'dBm'),
    'noise_std': ('measurement noise standard deviation (live)', 'power unit'),
    'quantization_db': ('receiver reading step, dB patterns (0: none)', 'dB'),
    'dish_diameter': ('dish diameter D; with frequency_hz sets beamwidth = 70 λ/D deg (0: use beamwidth)', 'm'),
    'frequency_hz': ('carrier frequency; with dish_diameter sets beamwidth (0: use beamwidth)', 'Hz'),
}
#: PowerParams fields that are None when not set; their parameter is 0.0 then.
POWER_OPTIONAL = ('dish_diameter', 'frequency_hz')


def _power_params() -> list[Param]:
    """One ``power.<field>`` parameter per number field of :class:`PowerParams`."""
    out = [Param('power.model', PowerParams().model, 'received-power model', choices=POWER_MODELS)]
    d = PowerParams()
    for f in fields(PowerParams):
        value = getattr(d, f.name)
        if value is None and f.name in POWER_OPTIONAL:
            value = 0.0
        if f.name == 'model' or isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        text, unit = _POWER_TEXT.get(f.name, (f'PowerParams.{f.name} (antenna_es.core.power)', ''))
        live = f.name == 'noise_std'
        low = 0.0 if f.name in ('noise_std', 'quantization_db', *POWER_OPTIONAL) else None
        out.append(Param(f'power.{f.name}', float(value), text, unit, read_only=not live, low=low,
                         low_open=False))
    return out


_RECEIVER_TEXT = {
    'rate_hz': ('beacon receiver: reports per second, at most sample_rate_hz (0: one per sample)', 'Hz'),
    'latency_s': ('beacon receiver: delay from measurement to delivery', 's'),
    'jitter_s': ('beacon receiver: extra delay per report, uniform in [0, jitter_s) (seeded)', 's'),
    'time_constant_s': ('beacon receiver: first-order post-detection low-pass (0: none)', 's'),
    'drop_probability': ('beacon receiver: share of reports lost (seeded)', ''),
}


def _receiver_params() -> list[Param]:
    """One ``receiver.<field>`` parameter per field of :class:`ReceiverParams` (core.receiver)."""
    d = ReceiverParams()
    return [Param(f'receiver.{f.name}', float(getattr(d, f.name)), *_RECEIVER_TEXT[f.name], low=0.0)
            for f in fields(ReceiverParams)]       # (drop_probability < 1: ReceiverParams says so)


PLANT_SIMULATOR = [
    Param('model', _PLANT.model, 'plant model: paper = eq. (EL) of the paper, rigid = 2-DOF gimbal Lagrangian',
          choices=MODELS),
    Param('inertia', list(_PLANT.inertia), 'principal moments (Ix, Iy, Iz)', 'kg·m²', low=0.0, low_open=True,
          length=3),
    Param('damping', list(_PLANT.damping), 'viscous damping (d1 about j, d2 about K)', 'N·m·s/rad', low=0.0,
          length=2),
    Param('physics_rate_hz', float(_SCENARIO.physics_rate_hz), 'RK4 step rate (a whole multiple of sample_rate_hz)',
          'Hz', low=0.0, low_open=True),
    Param('sample_rate_hz', float(_SCENARIO.rate_hz), 'rate of /joint_states, /received_power and /clock (the '
          'control period in lockstep)', 'Hz', low=0.0, low_open=True),
    Param('initial_position', list(_SCENARIO.initial_position), 'initial joint angles (θ1 tilt, θ2 azimuth)', 'rad',
          length=2),
    Param('initial_velocity', list(_SCENARIO.initial_velocity), 'initial joint rates', 'rad/s', length=2),
    Param('joints', ['tilt', 'azimuth'], 'joint names in /joint_states (θ1, θ2)', length=2),
    *_power_params(),
    *_receiver_params(),
    Param('publish_stamped', False, 'also publish each report on /received_power_stamped '
          '(geometry_msgs/PointStamped: point.x = power, header.stamp = when it was measured)'),
    Param('seed', int(_SCENARIO.seed), 'seed of the measurement-noise generator', low=0, high=2 ** 63 - 1),
    Param('mode', 'lockstep', 'lockstep: step when the controller answered; realtime: wall-clock paced',
          choices=('lockstep', 'realtime')),
    Param('real_time_factor', 1.0, 'realtime mode: simulated seconds per wall second', low=0.0, low_open=True),
    Param('rt_priority', 0, 'realtime mode: SCHED_FIFO priority of the plant loop and every thread of the process '
          '(1-99; 0: normal scheduling).  Needs CAP_SYS_NICE / root or an rtprio limit; refused with a warning '
          'otherwise (diagnostics: scheduling)', low=0, high=99),
    Param('lockstep_timeout', 1.0, 'lockstep: longest wait for the command of a sample, then the last '
          'torque is held (warning)', 's', read_only=False, low=0.0, low_open=True),
    Param('startup_timeout', 30.0, 'lockstep: longest wait for the controller and the source direction', 's',
          low=0.0, low_open=True),
    Param('duration', 0.0, 'simulated time after which the node stops and exits 0 (0: run until stopped)',
          's', low=0.0),
    Param('publish_clock', False, 'publish /clock (sim time master for nodes with use_sim_time)'),
    Param('clock_every', 1, 'publish /clock on every n-th sample only (1: every sample). Each /clock message '
          'wakes every node with use_sim_time; in lockstep the controller keeps time by the sample count, so '
          'fewer ticks cost nothing there. Sim-time timers then advance in steps of n samples',
          'samples', low=1, high=1000),
    Param('busy_wait', 0.0, 'lockstep: poll for the command this long before sleeping (keeps the CPU warm '
          'at the cost of a busy core; 0: always sleep)', 's', low=0.0, high=0.01),
    Param('paused', False, 'hold the simulation (no stepping, sim time frozen) until set false',
          read_only=False),
    Param('wait_subscribers', [0, 0], 'lockstep: before the first sample, also wait until this many readers '
          'are matched on /received_power and on /joint_states (antenna-es run: the controller and the '
          'recorder), so none misses the first volatile samples', 'readers', low=0, length=2),
    Param('source_sync', False, 'lockstep: before sample k publish /clock t_k and wait for the source\'s '
          'direction and level of t_k (signal_source publish_on_clock); needs publish_clock'),
]

_ES = ESParams()
ES_CONTROLLER = [
    Param('k1', _ES.k1, 'ES gain of joint 1 (tilt, θ1)', 'N·m/(cost unit)', read_only=False, low=0.0),
    Param('k2', _ES.k2, 'ES gain of joint 2 (azimuth, θ2)', 'N·m/(cost unit)', read_only=False, low=0.0),
    Param('epsilon', _ES.epsilon, 'dither time scale ε: φ̇ = 1/ε; changes keep the phase continuous', 's',
          read_only=False, low=0.0, low_open=True),
    Param('p0', _ES.p0, 'cost reference: h = p0 − p (the law needs h > 0)', 'power unit', read_only=False),
    Param('dither', _ES.dither, 'dither pair u(φ)', read_only=False, choices=tuple(DITHERS)),
    Param('p_min', -math.inf, 'signal-lost gate: a sample below it (a dropout at the noise floor) is replaced '
          'by the last valid h, so the dish holds its pointing (-inf: no gate; must be below p0)',
          'power unit', read_only=False, allow_inf=True),
    Param('fade_time', _ES.fade_time, 'with p_min: below it the drive fades out linearly over this time, and '
          'back in above it (and from zero at start-up), so the dish does not slew off at the floor (0: no fade)',
          's', read_only=False, low=0.0),
    Param('max_torque', [math.inf, math.inf], 'per-joint torque limit |τi| (inf: none)', 'N·m',
          read_only=False, low=0.0, low_open=True, length=2, allow_inf=True),
    Param('max_torque_rate', [math.inf, math.inf], 'per-joint torque rate limit |dτi/dt| (inf: none)', 'N·m/s',
          read_only=False, low=0.0, low_open=True, length=2, allow_inf=True),
    Param('resume_ramp_s', 1.0, 'after the power stream returns or on enable, the torque ramps from 0 to the '
          "law's over this time (0: no ramp)", 's', read_only=False, low=0.0),
    Param('max_abs_power', 1e6, 'a power sample with |p| above this is absurd: dropped and counted',
          'power unit', read_only=False, low=0.0, low_open=True),
    Param('start_enabled', True, 'publish the law from the start; false: zero torque until ~/enable true'),
    Param('joints', ['tilt', 'azimuth'], 'joint names of θ1 (tilt/elevation) and θ2 (azimuth): the order of '
          'the command array (list them in the same order in the effort controller) and of ~/state; '
          '/joint_states is matched by these names', length=2),
    Param('power_units', 'linear', 'unit of the power topic, p0 and max_abs_power: linear (e.g. W, paper '
          'units) or dB (dBm, dBW); h = p0 − p either way, nothing is converted', choices=('linear', 'dB')),
    Param('soft_limit_lower', [-math.inf, -math.inf], 'soft joint limits from /joint_states (safety only): '
          'below it, torque pushing further down is zeroed (-inf: none)', 'rad', read_only=False, length=2,
          allow_inf=True),
    Param('soft_limit_upper', [math.inf, math.inf], 'soft joint limits: above it, torque pushing further up '
          'is zeroed (inf: none)', 'rad', read_only=False, length=2, allow_inf=True),
    Param('joint_state_timeout', 0.5, 'joint states older than this disable the soft-limit check (not the '
          'controller)', 's', read_only=False, low=0.0, low_open=True),
    Param('rate_hz', 500.0, 'command rate (trigger timer) / power sample rate of the plant (trigger sample)',
          'Hz', low=0.0, low_open=True),
    Param('trigger', 'timer', 'timer: fixed-rate timer on the node clock; sample: answer each power sample '
          '(lockstep)', choices=('timer', 'sample')),
    Param('power_timeout', 0.5, 'watchdog: no fresh valid power sample for this long gives zero torque '
          '(trigger sample: law time)', 's', read_only=False, low=0.0, low_open=True),
    Param('busy_wait', 0.0, 'poll (yielding the CPU) this long for the next power sample before sleeping in '
          'each wait: trigger sample, and the paced loop (pacing loop) between ticks, where a vCPU that sleeps '
          'can wake late (0: always sleep)', 's', low=0.0, high=0.01),
    Param('pacing', 'auto', 'trigger timer: timer (an rclpy timer on the node clock), loop (a wall-clock paced '
          'loop that takes power samples without the executor), clock (use_sim_time: a tick at each /clock time '
          'that reaches the next slot, without the executor) or auto (loop on the system clock, as on a '
          'gimbal; clock with use_sim_time, where ticks must follow /clock)',
          choices=('auto', 'timer', 'loop', 'clock')),
    Param('rt_priority', 0, 'trigger timer: SCHED_FIFO priority of the control loop and every thread of the '
          'process (1-99; 0: normal scheduling).  Needs CAP_SYS_NICE / root or an rtprio limit; refused with a '
          'warning otherwise (diagnostics: scheduling). Not with busy_wait > 0', low=0, high=99),
    Param('power_input', 'plain', 'plain: /received_power (std_msgs/Float64); stamped: /received_power_stamped '
          '(geometry_msgs/PointStamped, point.x = power, header.stamp = measurement time on this node\'s clock), '
          'so the diagnostics also give the sample age', choices=('plain', 'stamped')),
    Param('max_delay_over_epsilon', 1.35, 'predicted delay limit δc of the measurement chain, in units of '
          'epsilon (core.latency; 1.35 for the default gains, antenna-es tune writes yours): diagnostics ERROR '
          'and a live change is refused when the measured delay reaches it (inf: unchecked)', 'epsilon',
          read_only=False, low=0.0, low_open=True, allow_inf=True),
    Param('publish_state', True, 'publish ~/state (h, phase, dither, torque)'),
    Param('wait_subscribers', [0, 0], 'trigger sample: subscribe to /received_power only once this many readers '
          'are matched on /effort_controller/commands and on ~/state (antenna-es run: the plant and the '
          'recorder; ~/state only with publish_state). The lockstep plant waits for that subscription, so no '
          'reader misses the first volatile answers', 'readers', low=0, length=2),
]
_MODES = ModesConfig()
_SEARCH_TEXT = {
    'pattern': ('search pattern: spiral (Archimedean) or square (expanding square)', ''),
    'extent': ('radius of the disc searched around where the search begins', 'beamwidths'),
    'step': ('no point of the disc is farther than step/2 from the path', 'beamwidths'),
    'speed': ('speed along the search path, on the sky (at most max_rate / beamwidth)', 'beamwidths/s'),
    'max_rate': ('joint-rate limit of the search target', 'rad/s'),
    'max_accel': ('joint-acceleration limit of the search target (its torque must be within 75 % of '
                  'max_torque)', 'rad/s²'),
    'margin_db': ('acquisition: the despiked power this far above modes.floor', 'dB'),
    'dwell_s': ('acquisition: ... for this long', 's'),
    'lost_timeout_s': ("the search's own loss test after acquisition", 's'),
    'floor_quantile': ('unused here (the floor is modes.floor)', ''),
    'floor_learn_s': ('unused here (the floor is modes.floor)', 's'),
    'despike': ('running median over this many samples before the acquisition test (odd)', 'samples'),
    'refine_extent': ('half length of each cross-scan pass after acquisition', 'beamwidths'),
    'refine_speed': ('speed of the cross-scan passes', 'beamwidths/s'),
    'min_zenith': ('a search keeps this far from the zenith and nadir (its azimuth rate grows as 1/sin θ1)',
                   'rad'),
}


def _search_params() -> list[Param]:
    """One ``modes.search.<field>`` parameter per field of :class:`SearchParams` (checked there)."""
    out = []
    for f in fields(SearchParams):
        value = getattr(_MODES.search, f.name)
        text, unit = _SEARCH_TEXT[f.name]
        if f.name == 'pattern':
            out.append(Param('modes.search.pattern', value, text, choices=PATTERNS))
        elif f.name == 'despike':
            out.append(Param('modes.search.despike', int(value), text, unit, low=1, high=101))
        else:
            out.append(Param(f'modes.search.{f.name}', float(value), text, unit, low=0.0))
    return out


#: es_controller's pointing modes (core.pointing; docs/gimbal.md, "Pointing modes on a real gimbal")
MODES = [
    Param('modes.enabled', False, 'pointing modes around the law (SEARCH, PEAKING, HOLD, PROGRAM, LOST; '
          'mode on ~/mode); false: the ES law alone'),
    Param('modes.start_mode', _MODES.start_mode, 'the mode at start; SEARCH needs /joint_states',
          choices=('SEARCH', 'PEAKING', 'HOLD', 'PROGRAM')),
    Param('modes.beamwidth', 0.0, "half-power beamwidth θ3dB of the dish, the search's unit (required with "
          'modes.enabled)', 'rad', low=0.0, high=math.pi / 4),
    Param('modes.floor', -100.0, "the receiver's noise floor, in the power's unit: the beacon is present at "
          'floor + acquire_margin and lost below floor + lost_margin', 'power unit'),
    Param('modes.acquire_margin', _MODES.acquire_margin, 'beacon present this far above the floor (for dwell_s)',
          'dB', low=0.0, low_open=True),
    Param('modes.lost_margin', _MODES.lost_margin, 'beacon lost below floor + this (for dwell_s); below '
          'acquire_margin, the hysteresis', 'dB', low=0.0),
    Param('modes.dwell_s', _MODES.dwell_s, 'present or lost this long before the mode changes (a fade or a spike '
          'does not)', 's', low=0.0),
    Param('modes.blend_s', _MODES.blend_s, 'at a mode switch the torque goes linearly from the old mode\'s to the '
          'new one\'s over this time (no torque step)', 's', low=0.0),
    Param('modes.loss_policy', _MODES.loss_policy, 'beacon lost while peaking: hold (the law on the held cost), '
          'program (the ephemeris track), search (hold, then SEARCH after search_after_s)', choices=LOSS_POLICIES),
    Param('modes.search_after_s', _MODES.search_after_s, 'lost this long: search again around the current '
          'pointing (inf: never; loss_policy search needs a finite one)', 's', low=0.0, low_open=True,
          allow_inf=True),
    Param('modes.track_bandwidth', _MODES.track_bandwidth, 'the encoder servo that follows the search target: '
          'PD natural frequency (well below 1/epsilon)', 'rad/s', low=0.0, low_open=True),
    Param('modes.track_damping', _MODES.track_damping, 'the encoder servo: damping ratio', '', low=0.0,
          low_open=True),
    Param('modes.plant_model', _PLANT.model, "the drive's dynamics for the servo's computed torque (as "
          "plant_simulator's model)", choices=MODELS),
    Param('modes.inertia', list(_PLANT.inertia), "the gimbal's principal moments (Ix, Iy, Iz) for the servo",
          'kg·m²', low=0.0, low_open=True, length=3),
    Param('modes.damping', list(_PLANT.damping), "the gimbal's viscous damping (d1, d2) for the servo",
          'N·m·s/rad', low=0.0, length=2),
    *_search_params(),
]
ES_CONTROLLER.extend(MODES)


def modes_from(values: dict):
    """``(ModesConfig, PlantParams, beamwidth)`` of es_controller's ``modes.*`` values (ConfigError naming
    the parameter when they do not go together)."""
    search = SearchParams(**{k[len('modes.search.'):]: v for k, v in values.items()
                             if k.startswith('modes.search.')})
    keys = ('enabled', 'floor', 'acquire_margin', 'lost_margin', 'dwell_s', 'blend_s', 'loss_policy',
            'search_after_s', 'start_mode', 'track_bandwidth', 'track_damping')
    cfg = ModesConfig(search=search, **{k: values[f'modes.{k}'] for k in keys})
    plant = PlantParams(model=values['modes.plant_model'], inertia=tuple(values['modes.inertia']),
                        damping=tuple(values['modes.damping']))
    if cfg.enabled and values['modes.beamwidth'] <= 0.0:
        raise ConfigError("parameter 'modes.beamwidth' is required with modes.enabled: the dish's θ3dB in rad "
                          '(> 0), the unit of the search')
    return cfg, plant, float(values['modes.beamwidth'])


#: baseline_controller: es_controller's table and these
BASELINE_CONTROLLER = [
    Param('controller', 'step_track', 'baseline law', choices=BASELINES),
    Param('power_model', 'paper', 'pattern the baseline is scaled to', choices=('paper', 'gaussian', 'airy')),
    Param('beamwidth', 0.0, 'θ3dB of the pattern (0: paper-unit defaults)', 'rad', low=0.0),
    Param('cernml.gain', 0.0, "cernml_es: the library's gain, dither phase per unit of h (0: the pattern's "
          'tuning, core.baselines.CERNML_TUNED)', '1/power unit', low=0.0),
    Param('cernml.amplitude', 0.0, "cernml_es: setpoint dither amplitude, the library's oscillation_size "
          "(0: the pattern's tuning)", 'rad', low=0.0),
    Param('cernml.cost_target', 0.0, 'cernml_es: h = p0 − p on boresight, the target of the adaptive '
          'amplitude (0: a fixed amplitude)', 'power unit', low=0.0),
]

_SOURCE = SourceParams()
_BEACON = BeaconParams()
SIGNAL_SOURCE = [
    Param('motion', _SOURCE.motion, 'source motion', read_only=False, choices=MOTIONS),
    Param('theta', [float(v) for v in _SOURCE.theta], 'source angles (θ1 zenith, θ2 azimuth), as the joint angles '
          'that point at it (static; the start of drift and step)', 'rad', read_only=False, length=2),
    Param('direction', [0.0, 0.0, 0.0], 'source direction in the base frame (normalised; [0, 0, 0]: use theta)',
          read_only=False, length=3),
    Param('drift_rate', [0.0, 0.0], 'drift: rate of (θ1, θ2)', 'rad/s', read_only=False, length=2),
    Param('steps', '', 'step: offsets [[t, dθ1, dθ2], ...] (YAML rows or a flat list t, dθ1, dθ2, ...), '
          'cumulative from their times on ("": none)', read_only=False),
    Param('peak_elevation', float(_SOURCE.peak_elevation), 'leo_pass: highest elevation of the pass', 'rad',
          read_only=False, low=0.0, low_open=True, high=math.pi / 2),
    Param('pass_azimuth', float(_SOURCE.pass_azimuth), 'leo_pass: azimuth of closest approach', 'rad',
          read_only=False),
    Param('pass_duration', float(_SOURCE.pass_duration), 'leo_pass: horizon to horizon', 's', read_only=False,
          low=0.0, low_open=True),
    Param('pass_peak_time', float(_SOURCE.pass_duration) / 2, 'leo_pass: time of closest approach', 's',
          read_only=False),
    Param('waypoints', '', 'waypoints: [[t, θ1, θ2], ...] (YAML rows or a flat list), slerp-interpolated',
          read_only=False),
    Param('waypoints_file', '', 'waypoints: YAML or CSV file of t, θ1, θ2 rows (wins over waypoints; "": none)',
          read_only=False),
    Param('tle_file', '', 'tle: TLE file (2- or 3-line sets; a relative path is also looked up under config/)',
          read_only=False),
    Param('satellite', '', 'tle: the set to use, by name or catalog number ("": the file\'s first)',
          read_only=False),
    Param('site', [0.0, 0.0, 0.0], 'tle: ground site (WGS-84 latitude deg, longitude deg east, height m)',
          read_only=False, length=3),
    Param('start_utc', '', 'tle: UTC of time t = 0, ISO 8601 (e.g. 2019-12-10T22:03:30Z)', read_only=False),
    Param('i_azimuth_deg', float(_SOURCE.i_azimuth_deg), 'tle: compass azimuth of the base axis I (90: I east, '
          'J north, K up; REP 103 ENU)', 'deg', read_only=False, low=-360.0, high=360.0),
    Param('fading_depth_db', float(_BEACON.fading_depth_db), 'beacon: slow-fading standard deviation (0: none)', 'dB',
          read_only=False, low=0.0),
    Param('fading_corr_time', float(_BEACON.fading_corr_time), 'beacon: fading correlation time', 's',
          read_only=False, low=0.0, low_open=True),
    Param('dropouts', '', 'beacon: intervals with no signal [[t_start, t_end], ...] (YAML rows or a flat list; '
          '"": none)', read_only=False),
    Param('seed', 0, 'seed of the beacon fading (the scenario seed)', low=0, high=2 ** 63 - 1),
    Param('rate_hz', 50.0, 'publish rate of direction, level and angles (node clock)', 'Hz', low=0.0,
          low_open=True),
    Param('publish_on_clock', False, 'publish once per /clock message at its time instead of at rate_hz '
          '(lockstep with plant_simulator source_sync)'),
    Param('frame_id', 'base', 'frame of the direction (the base frame I, J, K)'),
]


def controller_check(v: dict) -> str | None:
    """Why es_controller's parameter values ``v`` do not go together, or None."""
    if v['trigger'] == 'timer' and v['rt_priority'] > 0 and v['busy_wait'] > 0:
        return (f"parameter 'busy_wait' = {v['busy_wait']:g} with rt_priority {v['rt_priority']}: a SCHED_FIFO loop "
                f"that polls never lets a normal process run on its CPU; allowed: busy_wait 0 with rt_priority "
                f"> 0 (or rt_priority 0)")
    return None


def plant_from(values: dict) -> PlantParams:
    """The plant model of plant_simulator's parameter values."""
    return PlantParams(model=values['model'], inertia=tuple(values['inertia']), damping=tuple(values['damping']))


def power_from(values: dict) -> PowerParams:
    """The power model of plant_simulator's ``power.*`` values (0 for an optional field: not set)."""
    kwargs = {k[len('power.'):]: val for k, val in values.items() if k.startswith('power.')}
    for name in POWER_OPTIONAL:
        if kwargs.get(name) == 0.0:
            kwargs[name] = None
    return PowerParams(**kwargs)


#: es_controller parameters of the law (core.es_law.ESParams) and of the supervisor (core.safety.SafetyParams)
ES_KEYS = ('k1', 'k2', 'epsilon', 'p0', 'dither', 'p_min', 'fade_time')
SAFETY_KEYS = ('max_torque', 'max_torque_rate', 'power_timeout', 'resume_ramp_s', 'max_abs_power',
               'soft_limit_lower', 'soft_limit_upper', 'joint_state_timeout')


def law_from(values: dict) -> ESParams:
    """The law of es_controller's values (max_torque is the supervisor's, after the ramp)."""
    return ESParams(**{k: values[k] for k in ES_KEYS})


def safety_from(values: dict):
    """The supervisor's limits of es_controller's values."""
    from antenna_es.core.safety import SafetyParams
    return SafetyParams(**{k: (tuple(values[k]) if isinstance(values[k], list) else values[k]) for k in SAFETY_KEYS})


def receiver_from(values: dict) -> ReceiverParams:
    """The receiver of plant_simulator's ``receiver.*`` values."""
    return ReceiverParams(**{k[len('receiver.'):]: val for k, val in values.items() if k.startswith('receiver.')})


def plant_check(v: dict) -> str | None:
    """Why plant_simulator's parameter values ``v`` do not go together, or None."""
    ratio = v['physics_rate_hz'] / v['sample_rate_hz']
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        return (f"parameter 'physics_rate_hz' ({v['physics_rate_hz']:g}) must be a whole multiple of "
                f"'sample_rate_hz' ({v['sample_rate_hz']:g})")
    if len(set(v['joints'])) != 2:
        return f"parameter 'joints' = {v['joints']!r}: two different names are needed"
    if v['source_sync'] and (v['mode'] != 'lockstep' or not v['publish_clock']):
        return ("parameter 'source_sync' = true needs mode:=lockstep and publish_clock:=true (the plant "
                "drives the source with its /clock ticks)")
    if v['source_sync'] and v['clock_every'] != 1:
        return (f"parameter 'clock_every' = {v['clock_every']} with source_sync: the source is synchronised on "
                f"every /clock tick; allowed: clock_every 1 with source_sync true")
    return (check_config(lambda: plant_from(v)) or check_config(lambda: power_from(v))
            or check_config(lambda: receiver_from(v).check_rate(v['sample_rate_hz']))
            or check_config(lambda: initial_state(PlantParams(), np.asarray(v['initial_position']),
                                                  np.asarray(v['initial_velocity']))))


#: bag_recorder: a reader history this deep at most (the Fast DDS reader profile lifts its 5000 cap to it)
MAX_DEPTH = 1_000_000
BAG_RECORDER = [
    Param('output', '', 'bag directory to create (must not exist)'),
    Param('topics', [], 'topics to record; empty = all, including topics that appear later', item=str),
    Param('custom_data', '{}', 'JSON object str -> str stored in metadata.yaml custom_data; quote it as a YAML '
          'string: -p custom_data:=\'{"scenario": "paper"}\''),
    Param('qos_depth', 10000, 'subscription history depth (keep_last) per topic: what the recorder can fall '
          'behind by before it loses messages', low=1, high=MAX_DEPTH),
    Param('flush_period', 1.0, 'finish the open chunk at least this often, bounding what a crash loses '
          '(0: only when chunks fill)', 's',
          low=0.0, high=3600.0),
    Param('chunk_size', DEFAULT_CHUNK_SIZE, 'MCAP chunk size (uncompressed; rosbag2\'s default)', 'B',
          low=1024, high=1 << 30),
]

_SCENE = [
    Param('beamwidth', float(PowerParams().beamwidth), 'half-power beamwidth θ3dB of the beam cone drawn (and of '
          'the pointing error in beamwidths); antenna-es run passes the scenario\'s', 'rad', low=0.0, low_open=True,
          high=math.pi / 2),
    Param('joints', ['tilt', 'azimuth'], 'joint names in /joint_states (θ1, θ2)', length=2),
]

FOXGLOVE_SERVER = [
    Param('host', '127.0.0.1', 'address the Foxglove WebSocket server binds (0.0.0.0: every interface; the '
          'server has no authentication, so only on a trusted network)'),
    Param('port', 8765, 'TCP port of the WebSocket server (0: any free port; the log says which)', low=0,
          high=65535),
    *_SCENE,
    Param('scene_rate_hz', 10.0, 'most 3D scene updates (/antenna_es/scene) per second of wall time', 'Hz',
          low=0.0, low_open=True, high=1000.0),
    Param('error_rate_hz', 50.0, 'most pointing-error messages (/antenna_es/pointing_error) per second of wall '
          'time', 'Hz', low=0.0, low_open=True, high=10000.0),
    Param('parameter_node', 'es_controller', 'node whose ROS parameters the Foxglove parameter panel shows and '
          'sets (through its parameter services)'),
    Param('service_timeout', 5.0, 'longest wait for an answer of the parameter node', 's', low=0.0,
          low_open=True),
]

SCENE_MARKERS = [
    *_SCENE,
    Param('rate_hz', 10.0, 'MarkerArray messages (/antenna_es/markers) per second of joint-state time (sim time '
          'in a SIL run): one for the first joint state at or after each multiple of 1/rate_hz', 'Hz', low=0.0,
          low_open=True, high=1000.0),
]


def parse_custom_data(text: str) -> dict[str, str]:
    """``custom_data`` parameter: a JSON object of strings (``''`` = none)."""
    if not text.strip():
        return {}
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise ConfigError(f"parameter 'custom_data': {text!r} is not JSON ({exc}); "
                          'expected an object of strings, e.g. {"scenario": "paper"}') from None
    if not isinstance(data, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in data.items()):
        raise ConfigError(f"parameter 'custom_data': {text!r} must be a JSON object of strings "
                          '(str -> str), e.g. {"scenario": "paper"}')
    return data


def recorder_check(_changes: dict, v: dict) -> str | None:
    if not v['output']:
        return "parameter 'output' is required: the bag directory to create (e.g. -p output:=bags/run1)"
    return check_config(lambda: parse_custom_data(v['custom_data']))


BAG_PLAYER = [
    Param('bag', '', 'bag directory or .mcap file (required)'),
    Param('rate', 1.0, 'playback speed factor (2.0 = twice as fast)', low=0.0, low_open=True),
    Param('topics', [], 'topics to replay ([] = every recorded topic)', item=str),
    Param('loop', False, 'start again at the end of the bag (until SIGINT)'),
    Param('clock', False, 'publish /clock from the bag time (the recorded /clock is then not replayed)'),
    Param('clock_frequency', 100.0, '/clock messages per second of wall time', 'Hz', low=0.0, low_open=True),
    Param('start', 0.0, 'skip this much bag time at the start', 's', low=0.0),
    Param('duration', 0.0, 'play this much bag time from start (0: to the end)', 's', low=0.0),
    Param('wait_for_subscribers', 0.0, 'before playing, wait up to this long until every replayed topic has a '
          'subscriber (0: do not wait)', 's', low=0.0),
]


def player_check(_changes: dict, v: dict) -> str | None:
    return None if v['bag'] else "parameter 'bag' is required: a bag directory or .mcap file"
