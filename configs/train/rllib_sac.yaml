# RLlib SAC on FourWS-v0 (new API stack), native vector env in every env runner.
#   fourws rllib --config configs/train/rllib_sac.yaml [--address auto]
# Keys are the fields of agents.ray.train.RLlibTrainConfig; unknown keys are errors.
# Each iteration samples num_env_runners x num_envs_per_env_runner x rollout_fragment_length
# = 2 x 32 x 4 = 256 env steps and trains on batches of 256 from the replay buffer
# (training_intensity: trained / sampled steps).
env_id: FourWS-v0
algo: sac
seed: 0
total_timesteps: 1000000
stop_iters: 0
num_env_runners: 2
num_envs_per_env_runner: 32
rollout_fragment_length: 4
num_cpus_per_env_runner: 1.0
num_cpus_for_main_process: 1.0
num_learners: 0
num_gpus_per_learner: 0.0
torch_threads: 1
learner_torch_threads: 0
obs_normalization: false
env_infos: false
checkpoint_interval: 500
keep_checkpoints: 3
export_policy: true
env_kwargs:
  vehicle: sedan
  actuators: front_rear
  scenario: random
  randomize_vehicle: true
  reward_weights: {inside: 0.2, violation: 0.3, tracking: 0.5, sideslip: 0.1, effort: 0.02, rate: 0.05, termination: 10.0}
algo_kwargs:              # RLlib SACConfig.training() kwargs, exactly their names
  actor_lr: 3.0e-4
  critic_lr: 3.0e-4
  alpha_lr: 3.0e-4
  gamma: 0.99
  tau: 0.005
  initial_alpha: 1.0
  train_batch_size_per_learner: 256
  num_steps_sampled_before_learning_starts: 5000
  training_intensity: 1.0
  replay_buffer_config: {type: PrioritizedEpisodeReplayBuffer, capacity: 200000}
model:                    # RLlib DefaultModelConfig fields
  fcnet_hiddens: [256, 256]
  fcnet_activation: relu
