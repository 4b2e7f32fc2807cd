# es_residual_cvar.yaml with the residual gated by the observed envelope margin (archived):
# off where 1 - the largest estimated utilization is >= 0.5, whole at <= 0.3, so that far
# inside S_c the agent is exactly AnalyticFourWS; on today's AnalyticFourWS (no pinned gains).
base: es_residual_cvar.yaml
residual_gains: null
algo_kwargs:
  residual_gate: [0.3, 0.5]
