# es_residual.yaml with the objective weighted towards yaw tracking (archived): the share
# outside S_c weighs 0.5 instead of 2 (more tracking and reward, more time outside S_c).
base: es_residual.yaml
objective: {cost_weight: 0.5, spin_weight: 0.0}
