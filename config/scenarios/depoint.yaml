# Step-track acceptance test of antenna control units: the beacon steps so
# that the received power drops 2 dB, in turn along +θ1, −θ1, +θ2, −θ2
# (each step from the re-peaked position), and the controller re-peaks.
# Δθ1 = θ3dB √(2/12) = 0.010384 rad; Δθ2 = Δθ1 / sin θ1 = 0.012676 rad.
# Report: re-peak time per step, steady RMS pointing loss (target ≤ 0.1 dB).
name: depoint
description: ku_1m2 with four 2 dB source steps (+θ1, −θ1, +θ2, −θ2), 25 s apart.
duration: 125.0
seed: 1
plant:
  model: paper
  inertia: [0.0833, 0.3083, 0.15]
  damping: [0.1, 0.1]
  physics_rate_hz: 1000.0
  initial_position: [0.96, 2.8]
  initial_velocity: [0.0, 0.0]
power:
  model: gaussian
  peak_dbm: -60.0
  dish_diameter: 1.2
  frequency_hz: 12.0e+9
  floor_dbm: -100.0
  noise_std: 0.05
source:
  motion: step
  theta: [0.96, 2.8]
  steps:                      # [t, dθ1, dθ2]: +θ1, back (−θ1), +θ2, back (−θ2)
    - [25.0, 0.010384, 0.0]
    - [50.0, -0.010384, 0.0]
    - [75.0, 0.0, 0.012676]
    - [100.0, 0.0, -0.012676]
controller:
  k1: 7.5e-4
  k2: 1.125e-3
  epsilon: 0.01
  p0: -57.0
  p_min: -97.0                        # floor + 3 dB: below it h is held and the drive
  fade_time: 1.0                      # fades out over 1 s (in from 0 at start): docs/offbeam.md
  dither: sincos
  rate_hz: 500.0
postures:
  on_beacon: [0.96, 2.8]
sil:
  duration: 50.0
  posture: on_beacon
  mode: lockstep
