# es_residual_sedan's recipe (shipped until es_residual_gated_sedan replaced it): evolution strategies (OpenAI-ES, antithetic pairs, common random
# numbers) for a mirror-symmetric 16-unit tanh residual on AnalyticFourWS (agents/es.py);
# fitness = reward per step - 2 x the share of steps outside S_c.
# Task as ppo.yaml: FourWS-v0 (sedan, front overlay + rear steer, random curriculum with plant
# randomization). Why ES and what else was tried: agents/results/recipes.md.
env_id: FourWS-v0
algo: es
seed: 0
residual_scale: 0.5
n_envs: 1                      # unused by es: the batch is (2 pairs + 1) x episodes sub-envs
total_timesteps: 300000000
eval_interval: 10000000
eval_seeds: [0, 1]
eval_episodes: 32
symmetric: false               # the residual is mirror-symmetric by construction
resume_interval_s: 60
residual_gains:                # the base these recipes were run on: AnalyticFourWS's gains of
  k_yaw: 1.0                   # the training-only tuning (agents/results/analytic_tuning_training_only.json),
  k_yaw_rear: 0.1              # pinned so that the command reproduces the recorded runs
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
  cost_weight: 2.0
