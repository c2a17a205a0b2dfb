# Default vehicle for nonplanar_safety (VehicleParams fields, SI units): a mid-size passenger car.
# Load with VehicleParams.from_yaml(path); every field can be overridden by name.
vehicle:
  mass: 1500.0              # [kg]
  inertia_roll: 500.0       # I1 about body x [kg m^2]
  inertia_pitch: 2000.0     # I2 about body y [kg m^2]
  inertia_yaw: 2200.0       # I3 about body z [kg m^2]
  l_front: 1.2              # centre of mass to front axle [m]
  l_rear: 1.5               # centre of mass to rear axle [m]
  half_track_front: 0.8     # [m]
  half_track_rear: 0.8      # [m]
  com_height: 0.55          # centre-of-mass height above the road [m]
  drag_coefficient: 0.0     # F_drag = c v^2 [N s^2/m^2]; 0 disables
  lift_coefficient: 0.0     # downforce = c v^2 [N s^2/m^2]; 0 disables
  mu: 1.0                   # road adherence [1]
