# es_controller on a real torque-controlled az-el gimbal under ros2_control (see docs/gimbal.md).
#
#   ros2 run antenna_es es_controller --ros-args --params-file config/gimbal_example.yaml \
#     -r /received_power:=/beacon/power_dbm
#   ros2 service call /es_controller/enable std_srvs/srv/SetBool "{data: true}"
#
# Commands go to /effort_controller/commands (effort_controllers/JointGroupEffortController
# named effort_controller; remap /effort_controller/commands:=/<name>/commands for another name).
# The law (k1, k2, epsilon, p0) is config/scenarios/ku_receiver.yaml's, as `antenna-es tune` chose it
# for a 1.2 m Ku dish on the paper's panel (inertia 0.0833/0.3083/0.15 kg m^2, damping 0.1 N m s/rad)
# behind a 100 Hz beacon receiver with 30 ms latency and a 10 ms filter.  Its predicted torque peak
# is 0.03 N m and its torque rate peak ~1 N m/s, so the limits below never shape it.  For your gimbal,
# describe it in a scenario and let tune choose the law, then give both files (the later one wins):
#   antenna-es tune --scenario my_gimbal.yaml --max-torque 2 --max-torque-rate 20 --params-out my_law.yaml
#   ros2 run antenna_es es_controller --ros-args --params-file config/gimbal_example.yaml \
#     --params-file my_law.yaml -r /received_power:=/beacon/power_dbm
# Set the limits from your drive and mechanics (docs/gimbal.md, "Tuning for your gimbal").
es_controller:
  ros__parameters:
    use_sim_time: false          # hardware: the controller runs on the system clock
    trigger: timer               # fixed-rate timer (never 'sample' on hardware)
    rate_hz: 500.0               # command rate, Hz
    rt_priority: 50              # SCHED_FIFO for the loop and its threads; needs an rtprio limit or
                                 # CAP_SYS_NICE (docs/gimbal.md), else a warning and normal scheduling
    start_enabled: false         # zero torque is published at rate_hz until ~/enable true

    # Joint names of theta1 (tilt: zenith angle of the boresight) and theta2 (azimuth), in the
    # order of the command array. List them in the same order in effort_controller's `joints`.
    # /joint_states is matched by these names (soft limits only).
    joints: [tilt_joint, azimuth_joint]

    # Beacon receiver power. dB: p, p0 and max_abs_power in dBm (nothing is converted;
    # h = p0 - p is then a dB margin, so k1/k2 are in N m per dB).
    power_units: dB
    p0: -57.0                    # dBm: the beacon's peak power (-60 dBm) + the tuning's h* = 3 dB (h > 0)
    max_abs_power: 200.0         # dBm; a sample with |p| above this is dropped and counted

    # ES law: tau_i = (k_i / epsilon) u_i(phi) h, from antenna-es tune (the stiffness scales with
    # h* = p0 - peak power: keep that at the h* tune printed, or re-tune).
    k1: 0.000303                 # N m/dB, tilt (live)
    k2: 0.00037                  # N m/dB, azimuth (live)
    epsilon: 0.0755              # s: dither period 0.47 s; the receiver's 45 ms delay is 0.6 epsilon (live)
    max_delay_over_epsilon: 1.128  # the predicted delay limit in epsilon for this law (antenna-es tune; live)
    dither: sincos               # live

    # Off the beam the power sits at the receiver's floor and the law must stop (docs/offbeam.md):
    # p_min a few dB (>= 5 noise sigma) above the floor; below it h is held and the drive fades
    # out over fade_time (>= 10 dither periods, 10 * 2 pi epsilon = 3.1 s here), back in above it.
    # p_min: -117.0              # dBm: your receiver's floor + 3 dB (live)
    # fade_time: 3.0             # s (live)

    # Safety (all live)
    max_torque: [2.0, 2.0]               # N m per joint: |tau_i| <= max_torque[i]
    max_torque_rate: [20.0, 20.0]        # N m/s per joint
    power_timeout: 0.1                   # s without a valid power sample -> zero torque (watchdog)
    resume_ramp_s: 2.0                   # s: after the watchdog or on enable, torque ramps up from 0
    soft_limit_lower: [0.05, -3.0]       # rad (tilt, azimuth): below, torque pushing further is zeroed
    soft_limit_upper: [1.50, 3.0]        # rad: above, torque pushing further is zeroed
    joint_state_timeout: 0.2             # s: older /joint_states switch the limit check off (diagnostic)

    publish_state: true          # ~/state: h, dither phase, u(phi), published torque
