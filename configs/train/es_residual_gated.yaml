# The gated risk-averse recipe (es_residual_gated_sedan's): es_residual_cvar.yaml (OpenAI-ES, a mirror-symmetric 16-unit
# tanh residual x 0.25 on AnalyticFourWS; fitness per episode = reward per step - 2 x the share
# of steps outside S_c - 1 per spin-out, each member scored on its worst quarter of the
# generation's episodes) with the residual gated by the observed envelope margin
# (residual_gate [0.3, 0.5]: off where 1 - the largest estimated utilization is >= 0.5, whole
# at <= 0.3), so that far inside S_c (the linear range, where the worst-quarter fitness never
# looks) the agent is exactly AnalyticFourWS (agents/results/recipes.md).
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
  residual_gate: [0.3, 0.5]
