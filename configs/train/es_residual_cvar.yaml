# The risk-averse recipe: evolution strategies (OpenAI-ES, antithetic pairs, common random
# numbers) for a mirror-symmetric 16-unit tanh residual on AnalyticFourWS (agents/es.py), with
# a quarter of es_residual.yaml's authority (residual_scale 0.25); fitness per episode = reward
# per step - 2 x the share of steps outside S_c - 1 per spin-out, and each ES member is scored on
# its worst quarter of the generation's episodes (cvar_fraction 0.25), so the search weighs the
# episodes where the car is near losing it. Fewer spin-outs and less time outside after friction
# changes than es_residual.yaml, more yaw error (agents/results/recipes.md).
# Task as ppo.yaml: FourWS-v0 (sedan, front overlay + rear steer, random curriculum with plant
# randomization).
env_id: FourWS-v0
algo: es
seed: 0
residual_scale: 0.25
n_envs: 1                      # unused by es: the batch is (2 pairs + 1) x episodes sub-envs
total_timesteps: 300000000
eval_interval: 10000000
eval_seeds: [0, 1]
eval_episodes: 32
symmetric: false               # the residual is mirror-symmetric by construction
resume_interval_s: 60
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
  spin_weight: 1.0
  cvar_fraction: 0.25
