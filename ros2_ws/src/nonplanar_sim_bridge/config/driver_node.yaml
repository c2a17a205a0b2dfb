# driver_node parameters (declared with descriptors in nonplanar_sim_bridge/nodes/driver_node.py).
# Steering: delta = L kappa(s + v preview_time) - k_y y - k_i int(y) - k_theta theta_s (clipped).
# Pedal: B [N] <= 0 brakes; profiles none | impulsive (step to B at brake_delay after the first odometry,
# released after brake_duration unless 0) | constant.
/**/driver_node:
  ros__parameters:
    use_sim_time: true           # the simulator publishes /clock
    road: uturn                  # the same road as sim_node
    road_params: ''
    sim_config: ''               # vehicle mass and wheelbase ('' = nonplanar_sim_bridge config/sim.yaml)
    k_y: 0.12
    k_i: 0.02
    k_theta: 0.9
    preview_time: 0.3
    integral_limit: 5.0
    steer_max: 0.6
    brake_profile: none
    brake_force: 0.0
    brake_decel: 0.0             # [m/s^2] > 0 overrides brake_force with -mass * brake_decel
    brake_delay: 0.0             # [s]
    brake_duration: 0.0          # [s] 0 = held
    diagnostics_period: 1.0
