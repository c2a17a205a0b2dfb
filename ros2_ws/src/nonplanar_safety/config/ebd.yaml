# ebd_node parameters (ROS 2 parameter file). The EBD core's parameters sit under `ebd`
# (ROS names `ebd.<field>`); field names, units and meaning: nonplanar_safety/ebd_params.py
# (EbdParams, one description per field). The tracking feedback's parameters sit under `tracking`
# (nonplanar_safety/tracking.py, TrackingParams). Node-level parameters (topics, timeouts) go beside `ebd`.
# tests/core/test_ebd.py checks that every field here is a valid EbdParams field.
/**/ebd_node:
  ros__parameters:
    yaw_moment_target: 0.0                 # [N m]
    correction_timeout: 0.2                # [s]
    pedal_timeout: 0.5                     # [s]
    pedal_delay: 0.0                       # [s] use the pedal stamped <= t - this for the IMU sample t (0: latest)
    correction_delay: 0.0                  # [s] the same for the safety correction (demo_graph: lockstep delays)
    odom_timeout: 0.2                      # [s]
    imu_timeout: 0.2                       # [s] static-load watchdog (checks every imu_timeout / 4); 20 periods at 100 Hz
    imu_max_accel: 100.0                   # [m/s^2] larger |a| samples are implausible: dropped
    imu_max_rate: 10.0                     # [rad/s] larger |w| samples are implausible: dropped
    mu: 1.0
    ebd:
      rolling_radius: 0.31                 # [m] effective rolling radius
      wheel_inertia: 1.2                   # [kg m^2] per wheel (the simulator's); braking wheels get I_w a / r more
      torque_limits: [3000.0, 3000.0, 1500.0, 1500.0]  # [N m] fl, fr, rl, rr actuator limits
      gyro_derivative_time_constant: 0.04  # [s] low-pass on the finite-difference gyro derivative
      max_sample_gap: 0.25                 # [s] larger IMU gaps reset the derivative filter
      rear_not_above_front: true           # UN R13 / 71/320/EEC Annex II adhesion-utilisation rule
      rear_utilisation_margin: 0.05        # [1] preferred rear utilisation = 0.95 x front
      weight_force: 1.0                    # [1] QP weight, total force error
      weight_yaw_moment: 1.0               # [1] QP weight, yaw moment error
      weight_regularisation: 0.001         # [1] QP weight, deviation from the preferred split
      saturation_force_tolerance: 10.0     # [N]
      saturation_moment_tolerance: 10.0    # [N m]
      osqp_eps_abs: 1.0e-9
      osqp_eps_rel: 1.0e-9
      osqp_max_iter: 10000
      osqp_time_limit: 0.0                 # [s] 0 disables
      osqp_polishing: false
      osqp_warm_starting: true
    tracking:
      enable: true                         # bounded integral feedback on the IMU-measured brake force
      integral_time: 0.5                   # [s] T_i, about 4 x the brake actuator lag
      reference_time_constant: 0.04        # [s] brake actuator lag the plan is compared through (the fastest)
      authority_fraction: 0.3              # [1] |feedback| <= 0.3 |correction| + authority_absolute, <= |correction|
      authority_absolute: 200.0            # [N]
      max_sample_gap: 0.25                 # [s] larger IMU gaps reset the feedback
