# SAC on FourWS-v0 (reference; the task of ppo.yaml); algo_kwargs are stable-baselines3 SAC arguments.
env_id: FourWS-v0
algo: sac
seed: 0
n_envs: 4
total_timesteps: 300000
torch_threads: 1
vec_normalize: true
checkpoint_interval: 50000
eval_interval: 25000
eval_seeds: [0, 1]
eval_episodes: 32
symmetric: true
env_kwargs:
  vehicle: sedan
  actuators: front_rear
  scenario: random
  randomize_vehicle: true
algo_kwargs:
  learning_rate: 3.0e-4
  buffer_size: 200000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_kwargs:
    net_arch: [64, 64]
