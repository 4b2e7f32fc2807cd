# The innovation recipe (es_residual_innovation_sedan's): es_residual_gated.yaml's gated risk-averse
# ES residual (OpenAI-ES, a mirror-symmetric 16-unit tanh residual on AnalyticFourWS; fitness per
# episode = reward per step - 2 x the share of steps outside S_c - 1 per spin-out, each member
# scored on its worst quarter of the generation's episodes), with
# - the EKF's a_y innovation in the observation (env_kwargs observe_innovation: true: measured
#   minus predicted a_y, low-passed over 0.1 s), which sees a friction drop at once, while the
#   friction estimate lags 0.3 s and the observed envelope margin even grows;
# - a gate that opens on it (innovation_gate [0.08, 0.2] m/s^2) besides the margin gate, which
#   now acts closer to the edge (residual_gate [0.15, 0.35]: off where 1 - the largest estimated
#   utilization is >= 0.35), so that the slalom and the linear range stay the baseline's;
# - twice the authority (residual_scale 0.5): the foresight search's correction after a friction
#   jump needs up to 0.7 of the actuators' range (agents/results/recipes.md, phase 4).
# Task as ppo.yaml: FourWS-v0 (sedan, front overlay + rear steer, random curriculum with plant
# randomization).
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
env_kwargs:
  vehicle: sedan
  actuators: front_rear
  scenario: random
  randomize_vehicle: true
  observe_innovation: true
algo_kwargs:
  hidden: 16
  pairs: 32
  episodes: 32
  sigma: 0.05
  lr: 0.02
  cost_weight: 2.0
  spin_weight: 1.0
  cvar_fraction: 0.25
  residual_gate: [0.15, 0.35]
  innovation_gate: [0.08, 0.2]
