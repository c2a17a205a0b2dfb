# safety_node parameters (declared with descriptors in nodes/safety_node.py).
# Vehicle parameters default to config/vehicle.yaml; override here as vehicle.<field>, e.g. vehicle.mass.
/**/safety_node:
  ros__parameters:
    rate_hz: 20.0
    horizon: 120.0
    stages: 100
    road_model: nonplanar
    follow: lane
    mu: 1.0
    odom_timeout: 0.2
    sample_window: 0.02   # [s] on sim time read odom/imu/pedal only this long before a cycle (0: every message)
    imu_timeout: 0.2
    pedal_timeout: 0.5
    patch_timeout: 1.0
    pedal_delay: 0.0     # [s] plan with the pedal stamped <= t - this (0: latest; demo_graph: 0.01)
    patch_delay: 0.0     # [s] the same for the road patch
    solver_time_limit: 0.05  # [s] wall-clock limit per solve (solver_budget wall_clock)
    solver_budget: wall_clock  # or iterations: no wall-clock limit, deterministic (lockstep simulation)
    friction_utilisation: 0.95  # fraction of mu the planned friction cone uses (1: the paper's full cone)
    actuation_delay: 0.15     # [s] brake lag + latency: plan from the state predicted this far ahead (0: none)
    map_frame: map            # odometry and patches in another frame are rejected (no transform is applied)
    base_frame: base_link     # odometry twist and IMU in another frame are rejected
    patch_max_points: 50000   # larger patches are refused by their size, before conversion
    patch_max_length: 5000.0  # [m] of s; longer patches are refused
    heartbeat_period: 1.0     # [s] of wall time without a cycle before an ERROR says why (e.g. no /clock)
    brake_release: friction_limit  # release the driver's brake only to keep grip (friction_limit), never, always
