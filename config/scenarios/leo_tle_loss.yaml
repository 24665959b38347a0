# leo_tle with the beacon off for 30 s mid-pass (175-205 s, around the 45.4° peak at
# 190 s, where the aged ephemeris's error changes fastest).  During the loss the receiver
# sees its noise floor (-100 dBm); the controller's policy is program track: the ES
# law's p_min gate (-80 dBm, 20 dB above the floor) fades its drive out over fade_time,
# so the offset ES had put on the ephemeris's target stops where it was and the servo
# follows the ephemeris (plus that offset) until the beacon returns; then the drive
# fades back in and ES re-peaks.  ES alone stops driving too, coasts, and loses the satellite.
# Compare: antenna-es study leo_tle_loss (program alone, program + ES, ES alone).
# The modes: section is for the pointing modes (core.pointing / core.modes: PEAKING →
# PROGRAM on the loss, back to PEAKING when the beacon is present again); the study's
# controllers do not read it.
name: leo_tle_loss
description: leo_tle with the beacon lost for 30 s around the pass's peak; program track carries the loss.
duration: 375.0
seed: 1
plant:
  model: paper
  inertia: [0.0833, 0.3083, 0.15]
  damping: [0.1, 0.1]
  physics_rate_hz: 1000.0
  initial_position: [1.3903, 2.3137]    # the aged ephemeris's target at t = 0 (the study starts there)
  initial_velocity: [0.0, 0.0]
power:
  model: gaussian
  peak_dbm: -60.0
  dish_diameter: 1.2
  frequency_hz: 12.0e+9
  floor_dbm: -100.0
  noise_std: 0.05
source:
  motion: tle
  tle_file: tle/iss_2019-12-09.tle     # under config/
  satellite: ISS (ZARYA)
  site: [40.0375, -75.3420, 130.0]     # latitude deg, longitude deg (east +), height m (WGS-84)
  start_utc: '2019-12-10T22:03:30Z'
  i_azimuth_deg: 90.0
beacon:
  dropouts:
    - [175.0, 205.0]                   # s: no signal (the receiver's floor and noise only)
controller:                            # the ES law: ku_1m2's tuning, with dropout's signal-lost gate
  k1: 7.5e-4
  k2: 1.125e-3
  epsilon: 0.01
  p0: -57.0
  p_min: -80.0                         # dBm: below it the sample is "no beacon"
  fade_time: 1.0                       # s: the drive fades out below p_min, in again above
  dither: sincos
  rate_hz: 500.0
program:
  along_track_s: 2.0                   # the controller's TLE: 2 s (15 km) behind the true ISS
  bandwidth: 5.0
  damping_ratio: 1.0
  offset_gain: [5.0, 0.65]
  offset_time_constant: 0.5
modes:
  enabled: true
  loss_policy: program                 # beacon lost → PROGRAM (the ephemeris), back to PEAKING on return
  lost_margin: 3.0                     # dB above the floor: lost below -97 dBm for dwell_s
  acquire_margin: 6.0                  # dB above the floor: present again above -94 dBm for dwell_s
  dwell_s: 0.3
  blend_s: 0.5
  start_mode: PEAKING
