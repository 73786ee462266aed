"""Small pieces several test modules share."""

import os
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th

from sb3_rlad import OfflineReplayBuffer
from sb3_rlad.detectors import DeepSVDD
from sb3_rlad.rlad import RLADMixin

# A detector small and quick enough for tests, and how to fit it
SMALL_SVDD: dict[str, Any] = {"hidden_sizes": (16,), "rep_dim": 4}
DETECTOR_FIT: dict[str, Any] = {"epochs": 1, "batch_size": 256}


def current_umask() -> int:
    """:return: The process's umask (read by setting it, then set back)"""
    umask = os.umask(0o022)
    os.umask(umask)
    return umask


def small_net(**extra: Any) -> dict[str, Any]:
    """Tiny policy kwargs, a fresh dict each time: SB3 writes into the policy_kwargs it is given."""
    return {"net_arch": [32, 32], **extra}


class StepCounter(gym.Wrapper):
    """Counts the steps an env is asked to take."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.n_steps = 0

    def step(self, action: Any) -> Any:
        self.n_steps += 1
        return super().step(action)


class RecordingDetector(DeepSVDD):
    """Records the pairs it scores."""

    def _score(self, inputs: th.Tensor) -> th.Tensor:
        self.scored = inputs.clone()
        return super()._score(inputs)


# A one-step bandit with a known best action, and datasets of a known behaviour on it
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


def bandit_dataset(
    noise: float, n: int = 4000, seed: int = 0, good_fraction: float = 0.0, terminal: bool = True
) -> OfflineReplayBuffer:
    """
    Bandit data: actions s @ BEHAVIOUR + noise, or s @ BEST + noise for a ``good_fraction`` of them; with
    ``terminal=False`` no transition terminates (the targets bootstrap from s' = s).
    """
    rng = np.random.default_rng(seed)
    obs = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    centres = obs @ BEHAVIOUR
    if good_fraction > 0:
        centres = np.where(rng.random((n, 1)) < good_fraction, obs @ BEST, centres)
    actions = np.clip(centres + noise * rng.normal(size=(n, 1)), -1, 1).astype(np.float32)
    return OfflineReplayBuffer.from_arrays(
        observations=obs, actions=actions, rewards=-((actions - obs @ BEST) ** 2).sum(axis=1),
        next_observations=obs, terminations=np.full(n, terminal), truncations=np.zeros(n, bool),
        observation_space=OBS_SPACE, action_space=ACTION_SPACE, device="cpu",
    )  # fmt: skip


def policy_error(model: Any, target: np.ndarray) -> float:
    """Mean squared distance of the policy's actions to s @ target on fresh observations."""
    obs = np.random.default_rng(1).uniform(-1, 1, (500, 2)).astype(np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    return float(((actions - obs @ target) ** 2).mean())


def make(algo: type, dataset: OfflineReplayBuffer, env: gym.Env | None = None, **kwargs: Any) -> Any:
    settings = {"batch_size": 256, "learning_rate": 1e-3, "seed": 0, "device": "cpu", "policy_kwargs": small_net()}
    return algo("MlpPolicy", env or Bandit(), dataset=dataset, **(settings | paper_setting(algo) | kwargs))


def paper_setting(algo: type) -> dict[str, Any]:
    """The RLAD paper's setting for an RLAD class (the terms the tests leave out, as they were written for it)."""
    return {"setting": "paper"} if issubclass(algo, RLADMixin) else {}
