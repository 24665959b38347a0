# signal_source: the paper's static source, theta_d = (pi/4, pi/2).
# ros2 run antenna_es signal_source --ros-args --params-file config/signal_source.yaml
# Every parameter but seed, rate_hz, publish_on_clock and frame_id is live (ros2 param set).
# Row lists (steps, waypoints, dropouts) are strings of YAML rows, e.g.
#   ros2 param set /signal_source steps '"[[25.0, 0.010384, 0.0], [50.0, -0.010384, 0.0]]"'
signal_source:
  ros__parameters:
    motion: static                                    # static | drift | step | leo_pass | waypoints
    theta: [0.7853981633974483, 1.5707963267948966]   # rad (zenith, azimuth); start of drift/step
    direction: [0.0, 0.0, 0.0]                        # base frame; [0, 0, 0]: use theta
    drift_rate: [0.0, 0.0]                            # drift: rad/s on (theta1, theta2)
    steps: ""                                         # step: "[[t, dtheta1, dtheta2], ...]", cumulative
    peak_elevation: 1.3962634015954636                # leo_pass: rad (80 deg)
    pass_azimuth: 0.0                                 # leo_pass: rad, azimuth of closest approach
    pass_duration: 600.0                              # leo_pass: s, horizon to horizon
    pass_peak_time: 300.0                             # leo_pass: s, time of closest approach
    waypoints: ""                                     # waypoints: "[[t, theta1, theta2], ...]" (slerp)
    waypoints_file: ""                                # waypoints: YAML/CSV file (wins over waypoints)
    fading_depth_db: 0.0                              # beacon: slow fading std, dB (0: none)
    fading_corr_time: 10.0                            # beacon: s
    dropouts: ""                                      # beacon: "[[t_start, t_end], ...]" no signal
    seed: 0                                           # fading generator (the scenario seed)
    rate_hz: 50.0                                     # publish rate on the node clock
    publish_on_clock: false                           # true: once per /clock tick (plant source_sync)
    frame_id: base
    use_sim_time: true
