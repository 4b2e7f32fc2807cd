# Ray Tune sweep over reward weights and RLlib PPO hyperparameters on FourWS-v0.
#   fourws sweep --config configs/train/rllib_sweep.yaml [--address auto]
# Writes <output_dir>/<name>/results.{csv,md}, best_config.yaml (stable-baselines3 format,
# for fourws train), best_rllib_config.yaml and best_policy.pt.
# Keys are the fields of agents.ray.sweep.SweepConfig; unknown keys are errors.
base: configs/train/rllib_ppo.yaml
overrides:                 # training-config keys set for every trial (dicts are merged)
  num_env_runners: 1       # per trial: 1 driver CPU + 1 runner CPU
  num_envs_per_env_runner: 256
  rollout_fragment_length: 64
  total_timesteps: 0
  stop_iters: 30           # 30 x 16384 = 0.5 M env steps per trial
  checkpoint_interval: 0
  export_policy: false
  algo_kwargs: {train_batch_size_per_learner: 16384, minibatch_size: 2048}
search_space:              # dotted paths into the training config: {sampler: args} or a value
  env_kwargs.reward_weights.tracking: {uniform: [0.2, 1.0]}
  env_kwargs.reward_weights.violation: {uniform: [0.1, 0.6]}
  env_kwargs.reward_weights.sideslip: {uniform: [0.0, 0.3]}
  env_kwargs.reward_weights.rate: {loguniform: [1.0e-2, 2.0e-1]}
  algo_kwargs.lr: {loguniform: [1.0e-4, 1.0e-3]}
  algo_kwargs.lambda_: {uniform: [0.9, 0.99]}
  algo_kwargs.clip_param: {choice: [0.1, 0.2, 0.3]}
  algo_kwargs.entropy_coeff: {choice: [0.0, 1.0e-3, 1.0e-2]}
num_samples: 16
max_concurrent_trials: 0   # 0: as many as the cluster's CPUs allow
metric: score              # 1 - time_outside - tracking_error - spin_rate (reward-weight free)
mode: max
rank_last_n: 5             # rank by the mean of the last 5 iterations
scheduler: asha            # fifo | asha (early-stops weak trials after grace_period iterations)
grace_period: 10
output_dir: runs/sweeps
sb3:                       # best_config.yaml: the SB3 run settings not taken from the sweep
  n_envs: 8
  total_timesteps: 300000
  torch_threads: 1
  vec_normalize: true
  checkpoint_interval: 50000
  eval_interval: 25000
  eval_seeds: [0, 1]
