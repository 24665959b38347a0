# Program track with ES peaking: a 1.2 m Ku-band dish (as ku_1m2: θ3dB = 1.457°,
# gaussian pattern, 0.05 dB noise, the paper's panel) follows an ISS pass seen from
# Villanova University, PA (the paper's authors' site; 40.0375° N, 75.3420° W, 130 m).
# The source is on the true orbit: the ISS TLE of config/tle/ (epoch 2019-12-09
# 16:38:29 UTC) through SGP4; the pass starts at 10° elevation 1.22 days after the
# epoch, peaks at 45.4° elevation 190 s later (no zenith keyhole: the azimuth rate
# stays below 2 ω) and ends at 10° after 380 s.  The controller's ephemeris is the
# same TLE aged by program.along_track_s: its satellite runs that many seconds
# behind the true one (an old TLE's error is mostly along track).
# Compare: antenna-es study leo_tle (program alone, program + ES, ES alone).
name: leo_tle
description: 1.2 m Ku dish on an ISS pass (45° peak) from a TLE; program track aged 2 s, ES peaking on top.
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
  i_azimuth_deg: 90.0                  # base axis I east, J north, K up (REP 103 ENU)
controller:                            # the ES law: ku_1m2's tuning
  k1: 7.5e-4
  k2: 1.125e-3
  epsilon: 0.01
  p0: -57.0
  dither: sincos
  rate_hz: 500.0
program:
  along_track_s: 2.0                   # the controller's TLE: 2 s (15 km) behind the true ISS
  bandwidth: 5.0                       # rad/s, servo PD (critically damped)
  damping_ratio: 1.0
  offset_gain: [5.0, 0.65]             # rad/s per N·m: averaged ES torque into the target offset
  offset_time_constant: 0.5            # s
sil:
  duration: 60.0
  mode: lockstep
