# Acquisition on the 1.2 m Ku dish (ku_1m2, θ3dB = 1.457° = 0.0254 rad): the dish starts
# 4 beamwidths off the GEO beacon, where the power is flat at the -100 dBm floor and ES has
# no gradient.  The pointing modes (core.pointing, docs/acquisition.md) search a spiral of
# 5 beamwidths around the start, confirm the beacon 6 dB over the floor, cross-scan to its
# best point and hand over to ES peaking.  Acceptance (issue 16): from any start within
# 5 beamwidths, pointing error < θ3dB/10 in under 60 s and a steady loss <= 0.1 dB RMS
# (test/test_pointing.py; --theta0 or a posture for other starts).
name: acquire_ku
description: Ku 1.2 m dish starting 4 beamwidths off a GEO beacon; search, acquire, ES peaking.
duration: 60.0
seed: 1
plant:
  model: paper
  inertia: [0.0833, 0.3083, 0.15]
  damping: [0.1, 0.1]
  physics_rate_hz: 1000.0
  initial_position: [1.0617, 2.8]     # 4 θ3dB off in θ1 (0.1017 rad)
  initial_velocity: [0.0, 0.0]
power:
  model: gaussian
  peak_dbm: -60.0
  dish_diameter: 1.2
  frequency_hz: 12.0e+9
  floor_dbm: -100.0
  noise_std: 0.05
source:
  motion: static
  theta: [0.96, 2.8]                  # zenith 55° (elevation 35°), azimuth 160°
controller:                           # ku_1m2's law (its tuning: config/scenarios/ku_1m2.yaml)
  k1: 7.5e-4
  k2: 1.125e-3
  epsilon: 0.01
  p0: -57.0
  p_min: -97.0
  fade_time: 1.0
  dither: sincos
  rate_hz: 500.0
modes:
  enabled: true
  start_mode: SEARCH                  # search around the start (the pointing estimate)
  acquire_margin: 6.0                 # dB over the floor (power.floor_dbm) for the beacon to be present
  lost_margin: 3.0
  dwell_s: 0.3
  blend_s: 0.5
  loss_policy: search                 # beacon lost while peaking: hold, then search again after 5 s
  search_after_s: 5.0
  search:
    pattern: spiral
    extent: 5.0                       # beamwidths around the start
    step: 1.0                         # beamwidths between turns: every point within 0.5 θ3dB of the
                                      # path, well inside the 1.7 θ3dB the 6 dB margin is met at
    speed: 4.0                        # beamwidths/s on the sky (0.10 rad/s)
    max_accel: 1.0                    # rad/s²: the spiral's tight centre turns faster (the search's
                                      # feed-forward takes <= 0.33 N·m on this panel)
postures:
  off3_az: [0.96, 2.893]              # 3 θ3dB off in cross-elevation (0.0763 rad on the sky)
  off4: [1.0617, 2.8]
  off5_diag: [1.0499, 2.911]          # about 5 θ3dB off, on a diagonal
  on_beacon: [0.96, 2.8]
sil:
  duration: 60.0
  posture: off4
  mode: lockstep
