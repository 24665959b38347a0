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
    rate_hz: 500.0
    trigger: sample          # sample (lockstep plant) | timer (realtime plant, hardware)
    power_timeout: 0.5       # s, timer trigger: stale power gives zero torque
    publish_state: true
    use_sim_time: true       # the plant publishes /clock
