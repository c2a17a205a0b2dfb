# sim_node parameters (declared with descriptors in nonplanar_sim_bridge/nodes/sim_node.py).
# The vehicle, tire, suspension, brake and loss-of-control parameters come from sim_config
# ('' = this package's config/sim.yaml). sim_node is the time source: it runs on the system
# clock (never set use_sim_time) and stamps everything with the simulation time.
/**/sim_node:
  ros__parameters:
    road: uturn                  # built-in name or road YAML path; the driver/safety nodes must use the same
    road_params: ''              # e.g. 'radius=30 cross_slope=-0.2'
    sim_config: ''
    mu: 1.0
    initial_speed: 20.0          # [m/s]
    initial_s: 0.0               # [m]
    initial_y: 0.0               # [m]
    mode: lockstep               # realtime | lockstep
    dt: 0.001                    # [s] physics step (1 kHz)
    publish_rate_hz: 100.0       # odom/imu/ground truth/clock; its period is the lockstep control period
    publish_clock: true
    # Plant mismatch (off here). Each of these, when set (non-zero / non-empty), replaces the sim_config value
    # of the same meaning (sim.brake_tau, sim.brake_rate, sim.mu_profile, sim.sensor_noise, sim.seed).
    brake_tau: 0.0               # [s] brake actuator lag, e.g. 0.12
    brake_rate: 0.0              # [N m/s] brake torque rate limit
    mu_profile: ''               # 's_start s_end mu ...' [m m 1], e.g. '120 160 0.3' (a wet patch)
    imu_accel_noise_std: 0.0     # [m/s^2]
    imu_gyro_noise_std: 0.0      # [rad/s]
    imu_accel_bias: [0.0, 0.0, 0.0]
    imu_gyro_bias: [0.0, 0.0, 0.0]
    odom_position_noise_std: 0.0   # [m] per world axis
    odom_velocity_noise_std: 0.0   # [m/s] per body axis
    odom_heading_noise_std: 0.0    # [rad] yaw about the world vertical
    imu_seed: 0                  # sensor noise seed (IMU and odometry)
    lockstep_timeout: 0.5        # [s wall] advance anyway (WARN) after this long without an answer
    lockstep_wait_for_brake: false   # true when an ebd_node answers every period
    lockstep_correction_period: 0.0  # [s sim] 1 / safety_node rate_hz: the planner is in the lockstep; 0 = not
    lockstep_correction_latency: 0.01  # [s sim] no advance from t_k + this without the correction of tick t_k
    lockstep_startup_timeout: 10.0   # [s wall] wait for the driver before the first step
    lockstep_start_subscribers: 1    # ... and for this many odom subscribers (driver, safety, recorder)
    lockstep_start_state_subscribers: 0   # ... and sim/state subscribers (nonplanar-launch sets 1: its outcome recorder)
    brake_command_timeout: 0.1   # [s sim] EBD command / pedal older than this is not used
    duration: 0.0                # [s sim] 0 = no end by time
    stop_at_road_end: false      # true: stop at the road's end (s >= its s_max), e.g. nonplanar-launch --duration 0
    exit_on_done: false          # exit the process when the run is done (duration or road's end)
    diagnostics_period: 1.0      # [s sim]
