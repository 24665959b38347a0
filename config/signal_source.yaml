# signal_source: the paper's static source, theta_d = (pi/4, pi/2).
# ros2 run antenna_es signal_source --ros-args --params-file config/signal_source.yaml
signal_source:
  ros__parameters:
    theta: [0.7853981633974483, 1.5707963267948966]   # rad (zenith, azimuth), live
    direction: [0.0, 0.0, 0.0]                        # base frame, live; [0, 0, 0]: use theta
    rate_hz: 50.0
    frame_id: base
    use_sim_time: true
