# TQC on FourWS-v0 (reference; sb3-contrib's truncated quantile critics on SAC, the task of
# ppo.yaml); algo_kwargs are sb3-contrib TQC arguments.
base: sac.yaml
algo: tqc
algo_kwargs:
  top_quantiles_to_drop_per_net: 2
