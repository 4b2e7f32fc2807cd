# The recommended recipe (the shipped agent es_residual_multicar_sedan is its seed 1):
# es_residual_innovation.yaml on a curriculum over four nominal cars. Every generation's 32
# episodes are spread over the sedan and three training variants of it (presets, in
# fourws_gym/presets/vehicles/: sedan_two_track, two-track UniTire; sedan_light_aft, mass and inertia x 0.75, CoG 0.15 m
# aft; sedan_heavy_fore, x 1.25, CoG 0.15 m forward, two-track), 8 each and the same for every
# member, each with its own AnalyticFourWS base and an ECU that knows it, plus the plant
# randomization around each. The 4WDEV and configs/vehicles/suv_like.yaml stay out of training.
base: es_residual_innovation.yaml
seed: 1
env_kwargs:
  vehicle: [sedan, sedan_two_track, sedan_light_aft, sedan_heavy_fore]
