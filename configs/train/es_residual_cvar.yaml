# es_residual.yaml made risk-averse (archived): a quarter of the authority (residual_scale
# 0.25), a spin-out costs 1 in the objective, and each ES member is scored on its worst
# quarter of the generation's episodes (cvar_fraction 0.25), so the search weighs the
# episodes where the car is near losing it.
base: es_residual.yaml
residual_scale: 0.25
objective: {cost_weight: 2.0, spin_weight: 1.0}
algo_kwargs:
  cvar_fraction: 0.25
