# Simulator configuration (SI units). Sections:
#   vehicle: nonplanar_safety.vehicle.VehicleParams fields (rigid body; shared with the safety core)
#   sim:     nonplanar_sim_bridge.params.SimParams (per-corner lists are fl, fr, rl, rr)
#   tire:    nonplanar_sim_bridge.params.TireParams (Magic Formula, Pacejka 3rd ed. sec. 4.3.2)
#   driver:  nonplanar_sim_bridge.driver.DriverParams
#   loc:     nonplanar_sim_bridge.loc.LocParams (loss-of-control thresholds)
vehicle:
  mass: 1500.0
  inertia_roll: 500.0
  inertia_pitch: 2000.0
  inertia_yaw: 2200.0
  l_front: 1.2
  l_rear: 1.5
  half_track_front: 0.8
  half_track_rear: 0.8
  com_height: 0.55
  drag_coefficient: 0.4      # 0.5 rho c_d A = 0.5 * 1.2 * 0.30 * 2.2 m^2 [N s^2/m^2]
  lift_coefficient: 0.0
  mu: 1.0

sim:
  dt: 0.001                  # 1 kHz
  wheel_radius: 0.31
  wheel_inertia: 1.2
  suspension_stiffness: [35000.0, 35000.0, 35000.0, 35000.0]   # equal: steady loads = vehicle.wheel_loads
  suspension_damping: [3500.0, 3500.0, 3500.0, 3500.0]
  suspension_max_droop: 0.15
  brake_tau: 0.04            # brake actuator first-order lag [s] (e.g. 0.12: a slow actuator the planner does not know)
  brake_rate: 40000.0        # brake torque rate limit [N m/s]
  brake_torque_max: [3000.0, 3000.0, 2000.0, 2000.0]
  slip_control: true
  slip_target: 0.10
  slip_on: 0.14
  slip_kp: 20000.0
  slip_ki: 400000.0
  steer_tau: 0.05
  steer_rate: 1.0
  steer_max: 0.6
  geometry_refresh_distance: 0.25
  v_regularization: 0.5
  tires_enabled: true
  # Plant mismatch the planner does not know; all off here. sim_node: its own parameters of the same
  # meaning (imu_*, odom_*, imu_seed, mu_profile) override these when set (non-zero / non-empty).
  sensor_noise:              # nonplanar_sim_bridge.sensors.SensorNoise: white noise std per axis, constant bias
    accel_std: 0.0           # accelerometer [m/s^2]
    accel_bias: [0.0, 0.0, 0.0]   # body x, y, z [m/s^2]
    gyro_std: 0.0            # [rad/s]
    gyro_bias: [0.0, 0.0, 0.0]    # [rad/s]
    position_std: 0.0        # odometry position, per world axis [m]
    velocity_std: 0.0        # odometry velocity, per body axis [m/s]
    heading_std: 0.0         # odometry heading (yaw about the world vertical) [rad]
    wheel_speed_std: 0.0     # each wheel-speed sensor [rad/s]
  seed: 0                    # sensor noise generator seed (runs repeat exactly)
  mu_profile: []             # road adherence by station: [[s_start, s_end, mu], ...] [m, m, 1], e.g. [[120.0, 160.0, 0.3]]

tire:
  fz0: 4000.0
  pCx1: 1.6
  pDx1: 1.0
  pDx2: -0.05
  pEx1: 0.0
  pEx2: 0.0
  pEx3: 0.0
  pEx4: 0.0
  pKx1: 20.0
  pKx2: 0.0
  pKx3: 0.0
  pCy1: 1.3
  pDy1: 1.0
  pDy2: -0.05
  pEy1: -0.5
  pEy2: 0.0
  pKy1: 15.0
  pKy2: 1.7
  rBx1: 12.0
  rBx2: 10.0
  rCx1: 1.0
  rBy1: 10.0
  rBy2: 8.0
  rBy3: 0.0
  rCy1: 1.0

driver:
  k_y: 0.12
  k_i: 0.02
  k_theta: 0.9
  preview_time: 0.3
  integral_limit: 5.0
  steer_max: 0.6
  brake_profile: none        # none | impulsive | constant
  brake_force: 0.0           # [N], negative = braking (safety-planner sign of F1)
  brake_decel: 0.0           # [m/s^2] > 0 overrides brake_force with -mass * brake_decel
  brake_delay: 0.0
  brake_duration: 0.0        # [s] impulsive profile releases after this long; 0 = held
  speed_hold: false
  speed_target: 0.0
  speed_kp: 2000.0

loc:
  lane_width: 3.5            # used only when the road has no lane_width
  vehicle_half_width: 0.9
  lane_margin: 0.0
  sideslip_max_deg: 10.0
  heading_error_max_deg: 45.0
  yaw_rate_excess: 0.6
  yaw_window_time: 0.5       # [s] spin check: band of the road heading rate over this time either side
  min_speed: 3.0
  lift_load: 50.0
  lift_time: 0.05
