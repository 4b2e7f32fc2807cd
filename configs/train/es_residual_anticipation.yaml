# es_residual_multicar.yaml with a third way for the residual's gate to open: the gap between
# the driver's yaw-rate reference and the estimated yaw rate (0.1-0.25 rad/s). While the
# driver reverses the steer the car is still well inside S_c, so the margin gate is shut, yet
# that is when acting pays: on a sine with dwell the foresight bound is reached by moving the
# rear steer toward the new side before the reversal's peak (agents/results/recipes.md,
# phase 8). On the random curriculum under AnalyticFourWS the gap exceeds 0.1 rad/s on 2.3 %
# of the steps where the margin gate is shut.
base: es_residual_multicar.yaml
algo_kwargs:
  yaw_error_gate: [0.1, 0.25]
