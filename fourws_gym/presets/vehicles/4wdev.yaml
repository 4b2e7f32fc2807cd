# Four-wheel-independent-drive electric vehicle of seed 001 (Niu, Lu, Lin, ICIEA 2017),
# Table I: m = 1022 kg, J = 1471 kg m^2, a = 1.197 m, b = 1.203 m, track d = 1.367 m,
# friction coefficient 0.5 (the scenarios set mu, not the vehicle).
# Stiffness conversion (seed 001 writes per-tire values with a negative sign; eq. 12 has 2*k):
#   front cornering  k1 = -70000 N/rad per tire -> C_f = -2*k1 = 1.4e+5 N/rad (axle)
#   rear cornering   k2 = -90000 N/rad per tire -> C_r = -2*k2 = 1.8e+5 N/rad (axle)
#   front "sliding" (longitudinal) -70000 per tire -> k_x,f = 1.4e+5 N per unit slip (axle)
#   rear  "sliding" (longitudinal) -90000 per tire -> k_x,r = 1.8e+5 N per unit slip (axle)
# Not in Table I, assumed: CoG height, steering ratio, roll split, UniTire E, actuators
# (rear steer as the sedan; in-wheel motors give +-1500 N m of yaw moment from left/right
# drive-force difference, eq. 8, with a 20 ms torque response).
name: 4wdev
model: two_track
mass: 1022.0
yaw_inertia: 1471.0
cg_to_front_axle: 1.197
cg_to_rear_axle: 1.203
cg_height: 0.45              # assumed
track: 1.367
steering_ratio: 16.0         # assumed
drive_split_front: 0.5       # four equal in-wheel motors
brake_split_front: 0.6       # assumed
roll_stiffness_front_share: 0.5    # assumed
min_speed: 3.0               # m/s
road_wheel_angle_max: 0.7853981633974483   # rad (45 deg), assumed: the steering rack's end stop
tire:
  model: unitire
  cornering_stiffness_front: 1.4e+5
  cornering_stiffness_rear: 1.8e+5
  longitudinal_stiffness_front: 1.4e+5
  longitudinal_stiffness_rear: 1.8e+5
  curvature_factor: 0.0        # assumed (not given in seed 001): neutral curvature
actuators:
  rear_steer_max: 0.0873
  rear_steer_rate_max: 0.5236
  rear_steer_time_constant: 0.05
  front_overlay_max: 0.0524
  front_overlay_rate_max: 0.6981
  front_overlay_time_constant: 0.04
  yaw_moment_max: 1500.0       # N m, assumed
  yaw_moment_rate_max: 2.0e+4  # N m/s
  yaw_moment_time_constant: 0.02
