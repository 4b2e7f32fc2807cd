# ES residual, the first recipe (archived). Evolution strategies (OpenAI-ES: antithetic pairs,
# common random numbers; agents/es/train.py) for a mirror-symmetric 16-unit tanh residual
# (agents/es/policy.py) x 0.5 on AnalyticFourWS, on FourWS-v0 (sedan, front overlay + rear
# steer, random curriculum with plant randomization). Objective per episode: reward per step
# - 2 x the share of steps outside S_c (no spin penalty). The base is pinned to the gains of
# the training-only tuning (agents/results/analytic_tuning_training_only.json), the base this
# recipe was run on.
env_id: FourWS-v0
algo: es
seed: 0
residual_scale: 0.5
total_timesteps: 300000000
eval_interval: 10000000
eval_seeds: [0, 1]
eval_episodes: 32
resume_interval_s: 60
objective: {cost_weight: 2.0, spin_weight: 0.0}
residual_gains:
  k_yaw: 1.0
  k_yaw_rear: 0.1
  k_yaw_rear_4ws: 0.75
  k_beta_rate: 0.0
  k_beta: 0.0
  front_margin: 0.5
  rear_margin: 1.0
  rear_release: 0.5
  yaw_margin: 0.7
  ay_slack: 0.3
  ff_nonlinear: 1.0
  yaw_moment_bandwidth: 8.0
  front_gate: 0.0
  threshold: 0.05
env_kwargs:
  vehicle: sedan
  actuators: front_rear
  scenario: random
  randomize_vehicle: true
algo_kwargs:
  hidden: 16
  pairs: 32
  episodes: 32
  sigma: 0.05
  lr: 0.02
