# RLlib PPO on FourWS-v0 (new API stack), native vector env in every env runner.
#   fourws rllib --config configs/train/rllib_ppo.yaml [--address auto]
# Keys are the fields of agents.ray.train.RLlibTrainConfig; unknown keys are errors.
# Train batch = num_env_runners x num_envs_per_env_runner x rollout_fragment_length
#             = 2 x 256 x 64 = 32768 env steps per iteration.
env_id: FourWS-v0
algo: ppo
seed: 0
total_timesteps: 5000000
stop_iters: 0
num_env_runners: 2
num_envs_per_env_runner: 256
rollout_fragment_length: 64
num_cpus_per_env_runner: 1.0
num_cpus_for_main_process: 1.0
num_learners: 0
num_gpus_per_learner: 0.0
torch_threads: 1
learner_torch_threads: 0
obs_normalization: false
env_infos: false
checkpoint_interval: 10
keep_checkpoints: 3
export_policy: true
env_kwargs:               # FourWSEnv constructor kwargs (as configs/train/ppo.yaml)
  vehicle: sedan
  actuators: front_rear
  scenario: random
  randomize_vehicle: true
  reward_weights: {inside: 0.2, violation: 0.3, tracking: 0.5, sideslip: 0.1, effort: 0.02, rate: 0.05, termination: 10.0}
algo_kwargs:              # RLlib PPOConfig.training() kwargs, exactly their names
  lr: 3.0e-4
  gamma: 0.99
  lambda_: 0.95
  clip_param: 0.2
  entropy_coeff: 0.0
  vf_loss_coeff: 0.5
  grad_clip: 0.5
  use_kl_loss: false      # SB3's PPO has no KL penalty; keep the two comparable
  num_epochs: 10
  minibatch_size: 4096
  train_batch_size_per_learner: 32768
model:                    # RLlib DefaultModelConfig fields
  fcnet_hiddens: [64, 64]
  fcnet_activation: tanh
  vf_share_layers: false  # separate policy and value nets, as SB3's MlpPolicy
