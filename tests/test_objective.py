"""The training objective, the masked rollout metrics and "best" are defined once
(agents.common.objective): the ES fitness, the held-out comparison and the gain tuning give
the same figures on one made-up rollout."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from agents.common.objective import Objective, episode_stats, is_better, validation_metrics
from agents.es.fitness import population_fitness
from agents.es.policy import init_theta
from agents.es.settings import ESSettings
from agents.eval.heldout import figures
from agents.tools.tune_analytic import OBJECTIVE, score_rollout

# three episodes; row 0 is the reset row; rows past an episode's length hold garbage that
# every metric must ignore (a rollout's later rows come from the autoreset next episode)
LENGTH = np.array([4, 2, 3])
TERMINATED = np.array([False, True, False])
REWARD = np.array([
    [0.0, 0.0, 0.0],
    [1.0, 2.0, 0.5],
    [1.0, 2.0, 0.5],
    [1.0, 50.0, 0.5],
    [1.0, 50.0, 50.0],
])
COST = np.array([
    [1.0, 1.0, 1.0],
    [0.0, 1.0, 0.0],
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 1.0],
    [0.0, 1.0, 1.0],
])
YAW = np.array([
    [9.0, 9.0, 9.0],
    [0.1, 0.2, 0.0],
    [0.1, 0.0, 0.3],
    [0.1, 9.0, 0.0],
    [0.1, 9.0, 9.0],
])


def made_up_rollout() -> SimpleNamespace:
    return SimpleNamespace(reward=REWARD, length=LENGTH, terminated=TERMINATED,
                           data={"cost": COST, "yaw_rate": YAW, "yaw_rate_ref": np.zeros_like(YAW)})


def by_hand(cost_weight: float, spin_weight: float) -> np.ndarray:
    # episode 0: 4 steps of reward 1, 1 of 4 outside; episode 1: 2 steps of 2, 1 of 2 outside,
    # spun; episode 2: 3 steps of 0.5, 1 of 3 outside
    return np.array([
        1.0 - cost_weight * 0.25,
        2.0 - cost_weight * 0.5 - spin_weight,
        0.5 - cost_weight / 3.0,
    ])


class ReplayEnv:
    """Plays the made-up rollout back to :func:`population_fitness` (one member, three
    episodes), with garbage after each episode's end as a real NEXT_STEP env would give."""

    num_envs = 3
    single_action_space = SimpleNamespace(shape=(2,))

    def reset(self, seed: object = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        self.k = 0
        return np.zeros((3, 16)), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        self.k += 1
        k = min(self.k, REWARD.shape[0] - 1)
        end = self.k == LENGTH
        return np.zeros((3, 16)), REWARD[k], end & TERMINATED, end & ~TERMINATED, {"cost": COST[k]}


@pytest.mark.parametrize("weights", [(2.0, 1.0), (OBJECTIVE.cost_weight, OBJECTIVE.spin_weight), (0.5, 0.0)])
def test_es_fitness_heldout_and_tuning_agree_on_one_rollout(weights: tuple[float, float]) -> None:
    objective = Objective(*weights)
    want = by_hand(*weights)
    np.testing.assert_allclose(objective.per_episode(episode_stats(made_up_rollout())), want)
    # the ES fitness of one member over the three episodes (the mean: cvar_fraction 1)
    s = ESSettings(hidden=2, pairs=1, episodes=3)
    theta = init_theta(np.random.default_rng(0), 16, 2, 2)[None]
    es = population_fitness(ReplayEnv(), theta, np.zeros(16), np.ones(16), s, 2, np.arange(3), None, objective)
    np.testing.assert_allclose(es["fitness"], [want.mean()])
    np.testing.assert_allclose(es["steps"], [LENGTH.sum()])
    # the held-out comparison's objective
    held, reward_per_step = figures(made_up_rollout(), objective)
    assert held["objective"] == pytest.approx(want.mean())
    np.testing.assert_allclose(reward_per_step, [1.0, 2.0, 0.5])
    # the gain tuning's
    tuned, per_episode = score_rollout(made_up_rollout(), objective)
    np.testing.assert_allclose(per_episode, want)
    assert tuned == held


def test_masked_metrics_use_each_episodes_own_steps_only() -> None:
    m = validation_metrics(made_up_rollout())
    assert m["mean_reward"] == pytest.approx((1.0 + 2.0 + 0.5) / 3)
    assert m["time_outside"] == pytest.approx(3 / 9)  # 3 of the 9 steps driven
    assert m["spin_rate"] == pytest.approx(1 / 3)
    assert m["yaw_rmse"] == pytest.approx(np.sqrt((4 * 0.01 + 0.04 + 0.09) / 9))
    assert m["objective"] == pytest.approx(by_hand(2.0, 1.0).mean())  # the default weights


def test_best_is_the_highest_validation_objective() -> None:
    assert is_better({"objective": 0.5, "mean_reward": 0.0}, None)
    assert is_better({"objective": 0.5, "mean_reward": 0.0}, 0.4)
    assert not is_better({"objective": 0.4, "mean_reward": 9.9}, 0.5)  # reward alone does not make it best


def test_objective_weights_are_validated() -> None:
    with pytest.raises(ValueError, match=r"objective.cost_weight=-1.0 is out of range"):
        Objective(cost_weight=-1.0)
