"""BC, GaussianBC and TD3BC: learning tests with known answers, save/load, and no env steps during offline learn()."""

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_rlad import BC, TD3BC, OfflineReplayBuffer
from sb3_rlad.bc import GaussianBC

from helpers import StepCounter, small_net

OBS_SPACE = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
ACTION_SPACE = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
BEST = np.array([[0.6], [-0.3]], dtype=np.float32)  # the reward's optimal action is s @ BEST
BEHAVIOUR = np.array([[-0.5], [0.2]], dtype=np.float32)  # the dataset's actions centre on s @ BEHAVIOUR


class Bandit(gym.Env):
    """One-step episodes: observation uniform in [-1, 1]^2, reward -(a - s @ BEST)^2."""

    observation_space = OBS_SPACE
    action_space = ACTION_SPACE

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._obs = self.np_random.uniform(-1, 1, 2).astype(np.float32)
        return self._obs, {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        reward = -float(((action - self._obs @ BEST) ** 2).sum())
        return self._obs, reward, True, False, {}


def bandit_dataset(noise: float, n: int = 4000, seed: int = 0, good_fraction: float = 0.0) -> OfflineReplayBuffer:
    """Bandit data: actions s @ BEHAVIOUR + noise, or s @ BEST + noise for a ``good_fraction`` of them."""
    rng = np.random.default_rng(seed)
    obs = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    centres = obs @ BEHAVIOUR
    if good_fraction > 0:
        centres = np.where(rng.random((n, 1)) < good_fraction, obs @ BEST, centres)
    actions = np.clip(centres + noise * rng.normal(size=(n, 1)), -1, 1).astype(np.float32)
    return OfflineReplayBuffer.from_arrays(
        observations=obs, actions=actions, rewards=-((actions - obs @ BEST) ** 2).sum(axis=1),
        next_observations=obs, terminations=np.ones(n, bool), truncations=np.zeros(n, bool),
        observation_space=OBS_SPACE, action_space=ACTION_SPACE, device="cpu",
    )  # fmt: skip


def policy_error(model: Any, target: np.ndarray) -> float:
    """Mean squared distance of the policy's actions to s @ target on fresh observations."""
    obs = np.random.default_rng(1).uniform(-1, 1, (500, 2)).astype(np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    return float(((actions - obs @ target) ** 2).mean())


def make(algo: type, dataset: OfflineReplayBuffer, env: gym.Env | None = None, **kwargs: Any) -> Any:
    settings = {"batch_size": 256, "learning_rate": 1e-3, "seed": 0, "device": "cpu", "policy_kwargs": small_net()}
    return algo("MlpPolicy", env or Bandit(), dataset=dataset, **(settings | kwargs))


def test_bc_recovers_a_linear_behaviour() -> None:
    model = make(BC, bandit_dataset(noise=0.0))
    untrained = policy_error(model, BEHAVIOUR)
    model.learn(1500)
    error = policy_error(model, BEHAVIOUR)
    assert error < 0.02 * untrained and error < 2e-3, (untrained, error)
    assert policy_error(model, BEST) > 0.1  # it clones the data, not the reward's optimum
    # The policy is the actor alone: no critic is built
    assert sum(p.numel() for p in model.policy.parameters()) == sum(p.numel() for p in model.actor.parameters())


def test_gaussian_bc_recovers_the_behaviour_mean_and_std() -> None:
    model = make(GaussianBC, bandit_dataset(noise=0.1), learning_rate=3e-3)
    model.learn(1000)
    assert policy_error(model, BEHAVIOUR) < 2e-3
    assert model.actor.clamped_log_std().exp().item() == pytest.approx(0.1, rel=0.15)
    obs = np.random.default_rng(1).uniform(-1, 1, (2000, 2)).astype(np.float32)
    sampled, _ = model.predict(obs, deterministic=False)
    assert np.std(sampled - obs @ BEHAVIOUR) == pytest.approx(0.1, rel=0.15)
    assert sum(p.numel() for p in model.policy.parameters()) == sum(p.numel() for p in model.actor.parameters())


@pytest.mark.parametrize(("alpha", "follows", "ignores"), [(1e4, BEST, BEHAVIOUR), (1e-6, BEHAVIOUR, BEST)])
def test_td3bc_alpha_moves_from_td3_to_bc(alpha: float, follows: np.ndarray, ignores: np.ndarray) -> None:
    """Huge alpha: TD3 (the reward's optimum, away from the data); alpha -> 0: BC (the data's actions)."""
    model = make(TD3BC, bandit_dataset(noise=0.5), alpha=alpha)
    model.learn(2000)
    assert policy_error(model, follows) < 0.02
    assert policy_error(model, ignores) > 0.2


def test_td3bc_defaults_are_the_papers() -> None:
    model = TD3BC("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5), device="cpu")
    assert (model.alpha, model.learning_rate, model.batch_size, model.policy_delay) == (2.5, 3e-4, 256, 2)
    assert (model.target_policy_noise, model.target_noise_clip, model.tau, model.gamma) == (0.2, 0.5, 0.005, 0.99)
    assert model.policy_kwargs["net_arch"] == [256, 256]
    assert not model.uses_detector
    with pytest.raises(ValueError, match="weight_fn must be 'none'"):
        TD3BC("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5), device="cpu", weight_fn="inverse")


@pytest.mark.parametrize("algo", [BC, GaussianBC, TD3BC])
def test_learn_never_steps_the_env_and_save_load_round_trips(algo: type[BC] | type[TD3BC], tmp_path: Path) -> None:
    env = StepCounter(Bandit())
    dataset = bandit_dataset(noise=0.5, n=500)
    model = make(algo, dataset, env)
    model.learn(20)
    assert env.n_steps == 0 and model.num_timesteps == 20
    obs = np.random.default_rng(2).uniform(-1, 1, (8, 2)).astype(np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "model.zip")
    assert not (tmp_path / "model.detector.pt").exists()
    loaded = algo.load(tmp_path / "model.zip", env=Bandit(), device="cpu", dataset=dataset)
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], actions)
    for before, after in zip(model.policy.state_dict().values(), loaded.policy.state_dict().values(), strict=True):
        assert th.equal(before, after)
    loaded.learn(4, reset_num_timesteps=False)  # training continues on the dataset
    assert loaded.num_timesteps == 24
