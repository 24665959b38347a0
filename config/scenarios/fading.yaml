# ku_1m2 with slow beacon fading: 1 dB standard deviation, 5 s correlation
# time (rain/scintillation-like), seeded.  The controller must keep the peak.
name: fading
description: ku_1m2 with 1 dB slow fading (5 s correlation time).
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
  fading_depth_db: 1.0
  fading_corr_time: 5.0
controller:
  k1: 7.5e-4
  k2: 1.125e-3
  epsilon: 0.01
  p0: -54.0          # 6 dB above the peak: h stays > 0 through +3σ fades
  p_min: -97.0       # floor + 3 dB, and the drive fades over 1 s below it (docs/offbeam.md)
  fade_time: 1.0
  dither: sincos
  rate_hz: 500.0
postures:
  near: [0.95, 2.79]
sil:
  duration: 30.0
  posture: near
  mode: lockstep
