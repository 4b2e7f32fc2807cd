# A training variant of the sedan preset (not a real car's data) for the curriculum over
# nominal vehicles (configs/train/es_residual_multicar.yaml; a preset, so that the shipped
# agent trained on it loads from an installed package): a symmetric spread around the sedan
# (mass and yaw inertia x 0.75 or x 1.25, the CoG 0.15 m aft or forward, both chassis
# models), the ECU knowing the car it drives. Everything not named here is the sedan's.
# Here: 1.25 x mass and yaw inertia, CoG 0.15 m forward (a 1.118 m, b 1.770 m); two-track, UniTire.
name: sedan_heavy_fore
model: two_track
mass: 1955.0
yaw_inertia: 2787.5
cg_to_front_axle: 1.118
cg_to_rear_axle: 1.770
cg_height: 0.55              # assumed
track: 1.56                  # assumed
steering_ratio: 16.0         # assumed
drive_split_front: 0.0       # rear-wheel drive
brake_split_front: 0.65      # assumed (typical brake balance)
roll_stiffness_front_share: 0.55   # assumed (two-track only)
min_speed: 3.0               # m/s
road_wheel_angle_max: 0.7853981633974483   # rad (45 deg), assumed: the steering rack's end stop
tire:
  model: unitire
  cornering_stiffness_front: 1.4e+5   # N/rad, axle (2 x 70000)
  cornering_stiffness_rear: 1.4e+5    # N/rad, axle
  longitudinal_stiffness_front: 2.4e+5  # N per unit slip, axle, assumed (UniTire only)
  longitudinal_stiffness_rear: 2.4e+5   # assumed
  curvature_factor: 0.0                 # UniTire E, neutral (UniTire only)
actuators:
  rear_steer_max: 0.0873              # rad (5 deg)
  rear_steer_rate_max: 0.5236         # rad/s (30 deg/s)
  rear_steer_time_constant: 0.05      # s
  front_overlay_max: 0.0524           # rad (3 deg)
  front_overlay_rate_max: 0.6981      # rad/s (40 deg/s)
  front_overlay_time_constant: 0.04   # s
  yaw_moment_max: 0.0                 # N m: no yaw-moment actuator
  yaw_moment_rate_max: 1.0            # N m/s (unused)
  yaw_moment_time_constant: 0.05      # s (unused)
