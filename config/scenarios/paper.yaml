# The paper's Section 4 (Wang, Ashrafiuon, Nersesov, MECC 2025), exactly.
name: paper
description: >-
  0.6 x 0.3 x 0.1 m, 10 kg panel; quadratic cost h = ½|θ − θd|² + 0.2 with
  θd = (π/4, π/2); dither (cos, sin); ε = 0.01, k1 = 0.2, k2 = 0.1.
duration: 100.0          # s of simulated time (antenna-es reproduce)
seed: 0
plant:
  model: paper
  inertia: [0.0833, 0.3083, 0.15]     # Ix, Iy, Iz, kg m^2
  damping: [0.1, 0.1]                 # d1 (about j), d2 (about K), N m s/rad
  physics_rate_hz: 1000.0             # RK4 step
  initial_position: [1.9775, 0.7854]  # posture red
  initial_velocity: [0.0, 0.0]
power:
  model: paper
  p_ref: 1.0          # p = p_ref − h  (paper units)
  offset: 0.2
  noise_std: 0.0
source:
  theta: [0.7853981633974483, 1.5707963267948966]   # (π/4, π/2)
controller:
  k1: 0.2
  k2: 0.1
  epsilon: 0.01
  p0: 1.0             # h = p0 − p
  dither: sincos
  rate_hz: 500.0      # torque held between samples
postures:
  blue: [-0.3849, -0.7422]
  red: [1.9775, 0.7854]
  yellow: [-0.4916, 2.6121]
sil:                  # defaults of `antenna-es run`
  duration: 60.0
  posture: red
  mode: lockstep
