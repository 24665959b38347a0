# A 1.2 m Ku-band dish at 12 GHz tracking a geostationary beacon.
# θ3dB = 70 λ/D = 1.457°; gaussian pattern in dBm, 0.05 dB receiver noise.
#
# Tuning (docs/scenarios.md): the cost is h = p0 − p = h0 + 12 (α/θ3dB)² dB
# with h0 = p0 − P0 = 3 dB, curvature c = 24/θ3dB² ≈ 3.7e4 dB/rad² (the
# paper's quadratic has 1).  The averaged θ1 stiffness is k1² h0 c / Iy; k1 =
# 7.5e-4 makes it ≈ 0.1 N·m/rad, i.e. a slow pole ≈ 1 s⁻¹ with d1 = 0.1, so a
# 2 dB depoint re-peaks in seconds.  k2 = 1.5 k1 keeps azimuth about as fast
# (its effective gain carries sin²θ1).  h0 = 3 dB keeps h > 0 under the noise
# and fading of the other scenarios; a larger h0 only scales the dither.  The
# steady θ1 offset of docs/averaging.md scales as 1/c and is 1e-4 rad here
# (< 0.01 dB).
name: ku_1m2
description: 1.2 m dish, 12 GHz, gaussian pattern (dBm), static GEO beacon, 0.05 dB noise.
duration: 60.0
seed: 1
plant:
  model: paper                        # the paper's panel inertia; see docs/scenarios.md
  inertia: [0.0833, 0.3083, 0.15]
  damping: [0.1, 0.1]
  physics_rate_hz: 1000.0
  initial_position: [0.95, 2.79]      # about 0.6 beamwidths off the beacon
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
controller:
  k1: 7.5e-4
  k2: 1.125e-3
  epsilon: 0.01
  p0: -57.0                           # P0 + 3 dB
  p_min: -97.0                        # floor + 3 dB: below it h is held and the drive
  fade_time: 1.0                      # fades out over 1 s (in from 0 at start): docs/offbeam.md
  dither: sincos
  rate_hz: 500.0
postures:
  near: [0.95, 2.79]
  on_beacon: [0.96, 2.8]
sil:
  duration: 30.0
  posture: near
  mode: lockstep
