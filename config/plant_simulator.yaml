# plant_simulator: the paper's Section 4 (config/scenarios/paper.yaml), posture red.
# ros2 run antenna_es plant_simulator --ros-args --params-file config/plant_simulator.yaml
plant_simulator:
  ros__parameters:
    model: paper                        # paper = eq. (EL); rigid = 2-DOF gimbal Lagrangian
    inertia: [0.0833, 0.3083, 0.15]     # Ix, Iy, Iz, kg m^2
    damping: [0.1, 0.1]                 # d1 (about j), d2 (about K), N m s/rad
    physics_rate_hz: 1000.0             # RK4 step
    sample_rate_hz: 500.0               # /joint_states, /received_power, /clock; the control period
    initial_position: [1.9775, 0.7854]  # rad (posture red)
    initial_velocity: [0.0, 0.0]        # rad/s
    joints: [tilt, azimuth]
    power:
      model: paper                      # paper | gaussian | airy
      p_ref: 1.0                        # paper: p = p_ref - h
      offset: 0.2                       # paper: h = 1/2 |theta - theta_d|^2 + offset
      noise_std: 0.0                    # live
      peak_dbm: -60.0                   # gaussian/airy: power on boresight
      beamwidth: 0.02548180707911721    # gaussian/airy: theta_3dB, rad (1.46 deg)
      dish_diameter: 0.0                # m; with frequency_hz: beamwidth = 70 lambda/D deg (0: use beamwidth)
      frequency_hz: 0.0                 # Hz (0: use beamwidth)
      floor_dbm: -200.0                 # receiver noise floor, added in linear power
      quantization_db: 0.0              # AGC reading step, dB patterns only (0: none)
    seed: 0
    mode: lockstep                      # lockstep (needs es_controller trigger: sample) | realtime
    real_time_factor: 1.0               # realtime only
    rt_priority: 0                      # realtime: SCHED_FIFO priority, 1-99 (antenna-es run --mode realtime: 50)
    lockstep_timeout: 1.0               # s, live
    startup_timeout: 30.0               # s
    duration: 0.0                       # s of sim time, then exit 0 (0: run until stopped)
    publish_clock: true
    paused: false                       # live
    source_sync: false                  # lockstep: wait for the source of t_k (signal_source publish_on_clock)
