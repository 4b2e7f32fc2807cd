"""Smoke test of an installed (non-editable) fourws_gym, run from outside the checkout.

Makes, resets and steps both envs, loads the presets, drives a FourWS-v0 episode with
AnalyticFourWS and the shipped agent through its env stack. Exits non-zero (an exception) on
any failure.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import fourws_gym
from fourws_gym import AnalyticFourWS, available_vehicles, load_vehicle

here = Path.cwd().resolve()
pkg = Path(fourws_gym.__file__).resolve()
assert "site-packages" in pkg.parts, f"fourws_gym imported from {pkg}, not an installed copy"
assert not (here / "fourws_gym").exists(), f"run from outside the checkout (cwd {here})"
assert set(available_vehicles()) >= {"sedan", "4wdev"}, available_vehicles()
sedan = load_vehicle("sedan")
assert sedan.mass > 0 and load_vehicle("4wdev").has_yaw_moment

env = gym.make("FourWS-v0", scenario="seed000_wet")
obs, info = env.reset(seed=0)
ctrl = AnalyticFourWS.from_env(env)
steps = 0
while True:
    action, _ = ctrl.predict(obs)
    obs, reward, terminated, truncated, info = env.step(action)
    steps += 1
    if terminated or truncated:
        break
assert truncated and not terminated and steps == 500, (steps, terminated)
print(f"FourWS-v0: AnalyticFourWS drove seed000_wet for {steps} steps, final beta {info['beta']:.4f} rad")

venv = gym.make_vec("FourWS-v0", num_envs=8, vectorization_mode="vector_entry_point")
obs, _ = venv.reset(seed=0)
obs, *_ = venv.step(np.zeros((8, 2), dtype=np.float32))
assert obs.shape == (8, 16)

os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
track = gym.make("FourWSTrack-v0")
obs, _ = track.reset(seed=0)
for _ in range(20):
    obs, r, te, tr, info = track.step(track.action_space.sample())
assert np.all(np.isfinite(obs))
print(f"FourWSTrack-v0: 20 steps, progress {info['progress']:.1f} m")
# the shipped agent loads from the installed agents package and drives its own env stack
from agents.loading import PRETRAINED, load_agent  # noqa: E402
from fourws_gym.evaluation import rollout  # noqa: E402

assert "site-packages" in PRETRAINED.parts, PRETRAINED
agent = load_agent(PRETRAINED / "es_residual_multicar_sedan")
roll = rollout(agent, agent.make_env(2, vehicle="sedan", scenario="iso7401_step"), seed=0)
assert np.all(np.isfinite(roll.reward)) and (roll.length > 100).all()
print(f"shipped agent from {PRETRAINED}: {int(roll.length[0])} steps of iso7401_step")
print("installed package OK:", pkg.parent, file=sys.stderr)
