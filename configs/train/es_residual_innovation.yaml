# es_residual_gated.yaml with the EKF's a_y innovation (reference: the recommended recipe on
# the sedan alone). The innovation (measured minus predicted a_y, low-passed over 0.1 s) is
# in the observation and opens the gate (0.08-0.2 m/s^2): it sees a friction drop at once,
# while the friction estimate lags 0.3 s and the observed envelope margin even grows. The
# margin gate acts closer to the edge ([0.15, 0.35]) and the residual has twice the authority
# (0.5): a correction after a friction jump needs up to 0.7 of the actuators' range.
base: es_residual_gated.yaml
residual_scale: 0.5
env_kwargs:
  observe_innovation: true
algo_kwargs:
  residual_gate: [0.15, 0.35]
  innovation_gate: [0.08, 0.2]
