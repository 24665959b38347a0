# ku_1m2 with two beacon dropouts (no signal: the receiver sees its noise
# floor) of 2 s and 5 s.  Without a gate, h = p0 − floor would be 43 dB,
# 14x its normal size, and the dither would drive the dish off the beam (the
# ∝ h² averaged drift of docs/averaging.md).  p_min = −80 dBm (20 dB above
# the floor) is the controller's signal-lost gate: below it the law uses the
# last valid h, so the dither keeps its amplitude but (h constant in θ) the
# mean drive is ~0 and the dish holds; it re-peaks when the beacon returns.
# (Zeroing the torque instead leaves the dither's O(1) velocity to coast the
# dish a beamwidth away.)
name: dropout
description: ku_1m2 with dropouts at 20–22 s and 35–40 s.
duration: 60.0
seed: 1
plant:
  model: paper
  inertia: [0.0833, 0.3083, 0.15]
  damping: [0.1, 0.1]
  physics_rate_hz: 1000.0
  initial_position: [0.95, 2.79]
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
  theta: [0.96, 2.8]
beacon:
  dropouts:
    - [20.0, 22.0]
    - [35.0, 40.0]
controller:
  k1: 7.5e-4
  k2: 1.125e-3
  epsilon: 0.01
  p0: -57.0
  p_min: -80.0
  fade_time: 1.0     # and the drive fades out below the gate, in again above (docs/offbeam.md)
  dither: sincos
  rate_hz: 500.0
postures:
  near: [0.95, 2.79]
sil:
  duration: 30.0
  posture: near
  mode: lockstep
