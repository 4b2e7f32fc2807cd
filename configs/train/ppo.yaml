# PPO on FourWS-v0 (reference): the sedan, front overlay + rear steer, random curriculum with
# plant randomization; algo_kwargs are stable-baselines3 PPO constructor arguments.
env_id: FourWS-v0
algo: ppo
seed: 0
n_envs: 8
total_timesteps: 1500000
torch_threads: 1
vec_normalize: true
checkpoint_interval: 250000
eval_interval: 100000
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
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0
