# A LEO pass with 80° peak elevation tracked by a 0.6 m S-band dish
# (2.25 GHz: θ3dB = 70 λ/D = 15.5°).  The pass is a great-circle arc,
# horizon to horizon in 600 s (5.2 mrad/s); at its closest approach the
# azimuth rate is ω / sin(10°) ≈ 30 mrad/s (the az-el keyhole).  Gains scaled
# from ku_1m2 for the wider beam (k ∝ θ3dB): see docs/scenarios.md.
name: leo_pass
description: 0.6 m S-band dish following an 80° peak-elevation LEO pass (600 s).
duration: 600.0
seed: 1
plant:
  model: paper
  inertia: [0.0833, 0.3083, 0.15]
  damping: [0.1, 0.1]
  physics_rate_hz: 1000.0
  initial_position: [1.2217, -1.5708]  # 20° elevation where the pass rises (t ≈ 77 s)
  initial_velocity: [0.0, 0.0]
power:
  model: gaussian
  peak_dbm: -90.0
  dish_diameter: 0.6
  frequency_hz: 2.25e+9
  floor_dbm: -130.0
  noise_std: 0.05
source:
  motion: leo_pass
  peak_elevation: 1.3962634015954636   # 80°
  pass_azimuth: 0.0                    # closest approach due +I (azimuth 0)
  pass_duration: 600.0
controller:
  k1: 8.0e-3
  k2: 1.2e-2
  epsilon: 0.01
  p0: -87.0
  p_min: -127.0      # floor + 3 dB, and the drive fades over 1 s below it (docs/offbeam.md)
  fade_time: 1.0
  dither: sincos
  rate_hz: 500.0
postures:
  rise: [1.2217, -1.5708]
sil:
  duration: 60.0
  posture: rise
  mode: lockstep
