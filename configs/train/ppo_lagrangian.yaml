# PPO-Lagrangian on FourWS-v0 (reference; the safe-RL baseline, the task of ppo.yaml): PPO on
# reward - lambda x info["cost"], lambda adapted after every rollout towards a mean cost per
# step of at most cost_limit (0.04: the share of steps AnalyticFourWS is outside S_c on
# training episodes); agents/sb3/lagrangian.py.
base: ppo.yaml
algo: ppo_lagrangian
algo_kwargs:
  cost_limit: 0.04
  lambda_lr: 0.5
  lambda_init: 0.0
