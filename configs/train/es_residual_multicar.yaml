# The innovation recipe (es_residual_innovation.yaml, residual 0.5) on a curriculum over nominal
# vehicles: the 32 episodes of every generation are spread over four cars (8 each, the same
# for every member), each with its own AnalyticFourWS base and an ECU that knows it, plus the
# plant randomization around each. The cars: the sedan and three training variants of it in
# configs/vehicles/ (sedan_two_track: the two-track UniTire chassis; sedan_light_aft: mass and
# inertia x 0.75, CoG 0.15 m aft; sedan_heavy_fore: x 1.25, 0.15 m forward, two-track UniTire).
# Why: a residual trained on the sedan alone learns what the sedan's saturation allows; on the
# 4WDEV (held out) it can hold the front axle past saturation in a steady near-limit corner to
# track the yaw demand better (agents/results/recipes.md, phase 6). The 4WDEV and
# configs/vehicles/suv_like.yaml stay out of training.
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
  vehicle: [sedan, configs/vehicles/sedan_two_track.yaml, configs/vehicles/sedan_light_aft.yaml,
            configs/vehicles/sedan_heavy_fore.yaml]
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
