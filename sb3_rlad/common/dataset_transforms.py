"""The statistics of an offline dataset and the transforms applied to it once, when it is loaded."""

import warnings
from dataclasses import dataclass
from typing import Any, Literal, TypedDict

import numpy as np
from gymnasium import spaces

from sb3_rlad.common.files import FileContentError
from sb3_rlad.common.validation import is_finite_number


class TransformOptions(TypedDict, total=False):
    """
    Optional transforms applied once when a dataset is loaded (``**transforms`` of the constructors).

    :param normalize_observations: Standardize observations with the dataset's mean and std
    :param obs_epsilon: Added to the std before dividing (1e-3 as in TD3+BC)
    :param reward_scale: Multiplies rewards; ``"return_range"`` means ``1000 / (max - min episode return)``
        (the IQL convention)
    :param reward_bias: Added to rewards after scaling
    """

    normalize_observations: bool
    obs_epsilon: float
    reward_scale: float | Literal["return_range"]
    reward_bias: float


@dataclass(frozen=True)
class DatasetTransforms:
    """
    The transforms a model was trained with: its ``predict()`` applies them to the environment's own observations.

    :param obs_mean: Subtracted from observations (None: observations are left as they are)
    :param obs_std: Divides centred observations
    :param reward_scale: Multiplies rewards
    :param reward_bias: Added to scaled rewards
    """

    obs_mean: np.ndarray | None = None
    obs_std: np.ndarray | None = None
    reward_scale: float = 1.0
    reward_bias: float = 0.0

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        """
        :param obs: Raw observations, shape (..., obs_dim)
        :return: The observations the model was trained on, in float32
        """
        if self.obs_mean is None or self.obs_std is None:
            return obs
        return ((obs - self.obs_mean) / self.obs_std).astype(np.float32)

    def to_dict(self) -> dict[str, Any]:
        """:return: The transforms as JSON-compatible primitives (lists and floats)"""
        return {
            "obs_mean": None if self.obs_mean is None else self.obs_mean.tolist(),
            "obs_std": None if self.obs_std is None else self.obs_std.tolist(),
            "reward_scale": self.reward_scale,
            "reward_bias": self.reward_bias,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "DatasetTransforms":
        """
        :param data: Output of :meth:`to_dict`
        :return: The transforms
        """
        obs_mean, obs_std = data.get("obs_mean"), data.get("obs_std")
        return cls(
            obs_mean=None if obs_mean is None else np.asarray(obs_mean, dtype=np.float32),
            obs_std=None if obs_std is None else np.asarray(obs_std, dtype=np.float32),
            reward_scale=float(data.get("reward_scale", 1.0)),
            reward_bias=float(data.get("reward_bias", 0.0)),
        )


@dataclass(frozen=True)
class DatasetStatistics:
    """
    Statistics of the raw dataset (before any transform).

    :param n_transitions: Number of transitions
    :param n_episodes: Number of episodes (a source's unfinished last episode counts)
    :param n_terminations: Transitions that end an episode in a terminal state
    :param n_truncations: Transitions that end an episode by a time limit (they keep bootstrapping)
    :param obs_mean: Per-feature observation mean
    :param obs_std: Per-feature observation standard deviation
    :param action_min: Per-dimension smallest action in the data
    :param action_max: Per-dimension largest action in the data
    :param reward_mean: Mean reward
    :param reward_std: Reward standard deviation
    :param reward_min: Smallest reward
    :param reward_max: Largest reward
    :param episode_returns: Undiscounted return of every episode
    :param episode_lengths: Length of every episode
    """

    n_transitions: int
    n_episodes: int
    n_terminations: int
    n_truncations: int
    obs_mean: np.ndarray
    obs_std: np.ndarray
    action_min: np.ndarray
    action_max: np.ndarray
    reward_mean: float
    reward_std: float
    reward_min: float
    reward_max: float
    episode_returns: np.ndarray
    episode_lengths: np.ndarray

    @property
    def return_range(self) -> float:
        """:return: Largest minus smallest episode return"""
        return float(self.episode_returns.max() - self.episode_returns.min())


def compute_statistics(data: np.ndarray, episode_ends: np.ndarray, columns: tuple[int, ...]) -> DatasetStatistics:
    obs_dim, _, action_dim, _, _ = columns
    observations = data[:, :obs_dim]
    actions = data[:, 2 * obs_dim : 2 * obs_dim + action_dim]
    rewards, dones = data[:, -2], data[:, -1]
    episode_starts = np.flatnonzero(np.concatenate(([True], episode_ends[:-1])))
    n_terminations = int(dones.sum())
    return DatasetStatistics(
        n_transitions=len(data),
        n_episodes=len(episode_starts),
        n_terminations=n_terminations,
        n_truncations=int(episode_ends.sum()) - n_terminations,
        obs_mean=observations.mean(axis=0, dtype=np.float64).astype(np.float32),
        obs_std=observations.std(axis=0, dtype=np.float64).astype(np.float32),
        action_min=actions.min(axis=0),
        action_max=actions.max(axis=0),
        reward_mean=float(rewards.mean(dtype=np.float64)),
        reward_std=float(rewards.std(dtype=np.float64)),
        reward_min=float(rewards.min()),
        reward_max=float(rewards.max()),
        episode_returns=np.add.reduceat(rewards.astype(np.float64), episode_starts),
        episode_lengths=np.diff(np.append(episode_starts, len(data))),
    )


def make_transforms(
    stats: DatasetStatistics,
    normalize_observations: bool = False,
    obs_epsilon: float = 1e-3,
    reward_scale: float | Literal["return_range"] = 1.0,
    reward_bias: float = 0.0,
) -> DatasetTransforms:
    if reward_scale == "return_range":
        if stats.return_range <= 0:
            raise ValueError("reward_scale='return_range' needs episodes with different returns")
        reward_scale = 1000.0 / stats.return_range
    elif isinstance(reward_scale, str):
        raise ValueError(f"reward_scale must be a number or 'return_range', got {reward_scale!r}")
    for name, value in (("reward_scale", reward_scale), ("reward_bias", reward_bias), ("obs_epsilon", obs_epsilon)):
        if not is_finite_number(value):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
    if not isinstance(normalize_observations, (bool, np.bool_)):
        raise ValueError(f"normalize_observations must be True or False, got {normalize_observations!r}")
    if normalize_observations and not obs_epsilon > 0:
        raise ValueError(
            f"obs_epsilon must be positive (it keeps a constant observation from dividing by 0), got {obs_epsilon!r}"
        )
    if not normalize_observations:
        return DatasetTransforms(reward_scale=float(reward_scale), reward_bias=float(reward_bias))
    return DatasetTransforms(stats.obs_mean, stats.obs_std + np.float32(obs_epsilon), float(reward_scale), float(reward_bias))


def scale_actions(actions: np.ndarray, action_space: spaces.Box, dataset_name: str, scaled: bool = False) -> None:
    """
    Rescale ``actions`` in place from the (bounded) action space to [-1, 1], SB3's ``scale_action``, after checking
    that they lie in it (within float32 rounding): a policy trained on them could never reproduce the others.

    :param actions: The dataset's actions
    :param action_space: Their space
    :param dataset_name: Name of the dataset, for the messages
    :param scaled: The actions are in [-1, 1] already (an SB3 replay buffer's): checked there, left as they are
    """
    low, high = action_space.low, action_space.high
    bounded = bool(np.all(np.isfinite(low)) and np.all(np.isfinite(high)))
    in_units = not (bounded and not (np.all(low == -1.0) and np.all(high == 1.0)))
    if scaled:
        low, high = -np.ones_like(low), np.ones_like(high)
    tolerance = 1e-5 * np.maximum(1.0, np.where(np.isfinite(high - low), high - low, 1.0))
    outside = (actions < low - tolerance) | (actions > high + tolerance)
    if outside.any():
        row, column = np.argwhere(outside)[0]
        cause = (
            "scaled actions must lie in [-1, 1]: are they in the action space's units (action_units='env')?"
            if scaled
            else "are they another space's actions, or unclipped ones?"
        )
        raise FileContentError(
            f"Dataset {dataset_name}: {int(outside.sum())} actions lie outside [{low[column]:g}, {high[column]:g}], the "
            f"first at row {row}, column {column}: {actions[row, column]:g}; {cause}"
        )
    if scaled or in_units:
        return
    if len(actions) > 1 and np.abs(actions).max() <= 1.0 < np.minimum(np.abs(low), np.abs(high)).min():
        warnings.warn(
            f"Dataset {dataset_name}: every action lies in [-1, 1] but the action space is {describe_bounds(low, high)}: "
            "if they are SB3's scaled actions (a replay buffer's), pass action_units='scaled' (or use from_sb3())",
            UserWarning,
            stacklevel=3,
        )
    actions[:] = 2.0 * (actions - low) / (high - low) - 1.0


def describe_bounds(low: np.ndarray, high: np.ndarray) -> str:
    """:return: ``[low, high]`` of a box whose dimensions share their bounds, else the per-dimension bounds"""
    if np.all(low == low.flat[0]) and np.all(high == high.flat[0]):
        return f"[{low.flat[0]:g}, {high.flat[0]:g}]"
    return f"[{low.tolist()}, {high.tolist()}]"


def apply_transforms(data: np.ndarray, transforms: DatasetTransforms, obs_dim: int) -> None:
    """Transform ``data`` in place (once, at load time)."""
    if transforms.obs_mean is not None:
        for block in (slice(0, obs_dim), slice(obs_dim, 2 * obs_dim)):
            data[:, block] = transforms.normalize_obs(data[:, block])
    if transforms.reward_scale != 1.0 or transforms.reward_bias != 0.0:
        data[:, -2] = data[:, -2] * transforms.reward_scale + transforms.reward_bias
