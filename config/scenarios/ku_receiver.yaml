# Tuned by `antenna-es tune --scenario depoint --set receiver.rate_hz=100 --set
#     receiver.latency_s=0.03 --set receiver.time_constant_s=0.01 --set 'description=1.2 m Ku dish at
#     12 GHz behind a 100 Hz beacon receiver (30 ms latency, 10 ms filter); the four 2 dB depoint
#     steps of depoint.' --set sil.duration=125 --max-converge 20`
# (docs/scenarios.md, "Tuning with antenna-es tune"):
# predicted: convergence 16.2 s (worst of 5 check postures, band 0.1 dB)
#   steady loss 0.00995 dB RMS; torque RMS (0.00851, 0.0104) N·m, peak (0.0232, 0.0283) N·m, rate peak (0.874, 1.07) N·m/s
#   latency: effective delay 44.9 ms = 0.595 ε, margin 2.12
# closed-loop check (5 postures, 32 s, source held): convergence <= 15.9 s, steady loss <= 0.0212 dB RMS
#   torque peak (0.024, 0.0302) N·m, rate peak (0.518, 0.685) N·m/s
name: ku_receiver
description: 1.2 m Ku dish at 12 GHz behind a 100 Hz beacon receiver (30 ms latency,
  10 ms filter); the four 2 dB depoint steps of depoint.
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
  frequency_hz: 12000000000.0
  floor_dbm: -100.0
  noise_std: 0.05
source:
  motion: step
  theta: [0.96, 2.8]
  steps:
  - [25.0, 0.010384, 0.0]
  - [50.0, -0.010384, 0.0]
  - [75.0, 0.0, 0.012676]
  - [100.0, 0.0, -0.012676]
controller:
  k1: 0.000303
  k2: 0.00037
  epsilon: 0.0755
  p0: -57.0
  dither: sincos
  rate_hz: 500.0
postures:
  on_beacon: [0.96, 2.8]
sil:
  duration: 125
  posture: on_beacon
  mode: lockstep
receiver:
  rate_hz: 100
  latency_s: 0.03
  time_constant_s: 0.01
