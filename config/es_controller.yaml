# es_controller: eq. (control) with the paper's Section 4 gains.
# ros2 run antenna_es es_controller --ros-args --params-file config/es_controller.yaml
es_controller:
  ros__parameters:
    k1: 0.2                  # live
    k2: 0.1                  # live
    epsilon: 0.01            # s, live (phase continuous)
    p0: 1.0                  # h = p0 - p, live
    dither: sincos           # sincos | sincos2 | square, live
    max_torque: [.inf, .inf] # N m per joint, live (inf: no limit)
    p_min: -.inf             # signal-lost gate: below it h is held, live (-inf: none)
    fade_time: 0.0           # s, with p_min: the drive fades out below it and in above, live (0: none)
    rate_hz: 500.0
    trigger: sample          # sample (lockstep plant) | timer (realtime plant, hardware)
    power_timeout: 0.5       # s, watchdog: no valid sample for this long gives zero torque (sample trigger: law time)
    resume_ramp_s: 1.0       # s, torque ramps up after the watchdog or on enable (not on a lockstep start)
    max_torque_rate: [.inf, .inf]   # N m/s per joint, live (inf: no limit)
    max_abs_power: 1.0e+6    # |p| above this: dropped and counted, live
    start_enabled: true      # false: zero torque until ros2 service call /es_controller/enable ... "{data: true}"
    joints: [tilt, azimuth]  # theta1, theta2 names: command order, ~/state names, /joint_states lookup
    power_units: linear      # linear | dB: the unit of p, p0 (h = p0 - p either way; nothing converted)
    soft_limit_lower: [-.inf, -.inf]   # rad, live; a finite limit subscribes to /joint_states
    soft_limit_upper: [.inf, .inf]     # rad, live
    joint_state_timeout: 0.5 # s, older joint states switch the soft-limit check off
    publish_state: true
    use_sim_time: true       # the plant publishes /clock
