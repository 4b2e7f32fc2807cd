env_id: FourWS-v0
algo: es
total_timesteps: 300000000
seed: 1
resume_interval_s: 60.0
eval_interval: 10000000
eval_seeds:
- 0
- 1
eval_episodes: 32
objective:
  cost_weight: 2.0
  spin_weight: 1.0
residual_scale: 0.5
residual_gains:
  k_yaw: 0.7
  k_yaw_rear: 0.1
  k_yaw_rear_4ws: 1.5
  k_beta_rate: 0.1
  k_beta: 0.2
  front_margin: 0.5
  rear_margin: 1.2
  rear_release: 0.0
  yaw_margin: 0.7
  ay_slack: 0.1
  ff_nonlinear: 1.0
  yaw_moment_bandwidth: 8.0
  front_gate: 0.0
  threshold: 0.05
  yaw_deadband: 0.005
env_kwargs:
  vehicle:
  - sedan
  - sedan_two_track
  - sedan_light_aft
  - sedan_heavy_fore
  actuators: front_rear
  scenario: random
  randomize_vehicle: true
  observe_innovation: true
reward: null
wrappers: []
algo_kwargs:
  hidden: 16
  pairs: 32
  episodes: 32
  sigma: 0.05
  lr: 0.02
  cvar_fraction: 0.25
  residual_gate:
  - 0.15
  - 0.35
  innovation_gate:
  - 0.08
  - 0.2
