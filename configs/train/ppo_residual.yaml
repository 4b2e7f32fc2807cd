# ppo.yaml as a residual on AnalyticFourWS (reference): applied action = clip(analytic + 0.5 x
# agent, -1, 1), a smaller initial action noise, 800 k steps.
base: ppo.yaml
residual_scale: 0.5
total_timesteps: 800000
checkpoint_interval: 100000
eval_interval: 50000
algo_kwargs:
  policy_kwargs:
    log_std_init: -1.5
