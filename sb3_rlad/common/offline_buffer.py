"""A replay buffer that holds a whole offline dataset as torch tensors."""

import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NamedTuple, TypedDict

import gymnasium as gym
import h5py
import minari
import numpy as np
import torch as th
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecEnv, VecNormalize
from typing_extensions import Self, Unpack

from sb3_rlad.common.env_util import make_env
from sb3_rlad.common.reference_scores import D4RL_GYMNASIUM_ENVS, ReferenceScores, d4rl_reference_scores, env_family

D4RL_REQUIRED_KEYS = ("observations", "actions", "rewards", "terminals", "timeouts")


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
    The transforms a model was trained with, to apply again to the observations of an evaluation env.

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
        :return: The observations the model was trained on
        """
        if self.obs_mean is None or self.obs_std is None:
            return obs
        return ((obs - self.obs_mean) / self.obs_std).astype(np.float32)

    def wrap_env(self, env: gym.Env) -> gym.Env:
        """
        :param env: An environment emitting raw (flat) observations
        :return: The env emitting normalized observations (``env`` itself when there is nothing to do)
        """
        if self.obs_mean is None:
            return env
        obs_space = env.observation_space
        assert isinstance(obs_space, spaces.Box)
        normalized_space = spaces.Box(-np.inf, np.inf, obs_space.shape, np.float32)
        return gym.wrappers.TransformObservation(env, self.normalize_obs, normalized_space)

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


class TransitionChunk(NamedTuple):
    """Consecutive transitions of one source, as flat arrays; an episode ends where it terminates or is truncated."""

    observations: np.ndarray
    next_observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    label: str


@dataclass
class _Source:
    """One dataset before concatenation."""

    name: str
    chunks: list[TransitionChunk]
    observation_space: spaces.Box
    action_space: spaces.Box
    env_spec: EnvSpec | str | None
    reference_scores: ReferenceScores | None


class OfflineReplayBuffer(ReplayBuffer):
    """
    Replay buffer holding a whole offline dataset, what every offline algorithm of sb3-rlad samples from.

    The transitions are converted once to one float32 tensor on ``device``: columns
    ``[obs | next_obs | actions | reward | done]``, so that :meth:`sample` is a single
    ``index_select`` without numpy round trips. Actions are stored rescaled to [-1, 1], as SB3's
    off-policy algorithms keep them in their replay buffers. ``dones`` are terminations only: a transition
    that ends an episode by a time limit keeps bootstrapping from its true next observation
    (SB3's ``handle_timeout_termination`` convention). The buffer is read-only.

    Build it with :meth:`from_minari`, :meth:`from_d4rl_hdf5` or :meth:`from_arrays`.
    Sampling uses torch's global random generator, which SB3's ``set_random_seed`` seeds.

    :param sources: The datasets to concatenate
    :param device: PyTorch device of the tensors
    :param transforms: Optional transforms, see :class:`TransformOptions`
    """

    # The dataset's observation space (flattened when the source space is a Dict)
    observation_space: spaces.Box
    action_space: spaces.Box

    def __init__(self, sources: Sequence[_Source], device: th.device | str = "auto", **transforms: Unpack[TransformOptions]):
        first = _check_compatible(sources)
        chunks = [chunk for source in sources for chunk in source.chunks]
        n_transitions = sum(len(chunk.rewards) for chunk in chunks)
        self.dataset_name = " + ".join(source.name for source in sources)
        if n_transitions == 0:
            raise ValueError(f"Dataset {self.dataset_name} holds no transitions")
        super(ReplayBuffer, self).__init__(n_transitions, first.observation_space, first.action_space, device, n_envs=1)
        self.full = True
        self.optimize_memory_usage = False
        self.handle_timeout_termination = True
        self.env_spec = first.env_spec
        self.reference_scores = next((s.reference_scores for s in sources if s.reference_scores is not None), None)

        obs_dim, action_dim = int(np.prod(self.obs_shape)), self.action_dim
        self._columns = (obs_dim, obs_dim, action_dim, 1, 1)
        data = np.empty((n_transitions, sum(self._columns)), dtype=np.float32)
        episode_ends = _fill_columns(data, chunks, self._columns)
        self.stats = _compute_statistics(data, episode_ends, self._columns)
        self.transforms = _make_transforms(self.stats, **transforms)
        _apply_transforms(data, self.transforms, obs_dim)
        _scale_actions(data[:, 2 * obs_dim : 2 * obs_dim + action_dim], self.action_space, self.dataset_name)
        self._data = th.from_numpy(data).to(self.device)

    # Constructors

    @classmethod
    def from_minari(
        cls,
        datasets: "str | minari.MinariDataset | Sequence[str | minari.MinariDataset]",
        device: th.device | str = "auto",
        *,
        download: bool = False,
        **transforms: Unpack[TransformOptions],
    ) -> Self:
        """
        Load one or several (concatenated) Minari datasets.

        :param datasets: Dataset id(s) (``"mujoco/hopper/medium-v0"``, ``"D4RL/pen/human-v2"``, a local id)
            or ``minari.MinariDataset`` object(s)
        :param device: PyTorch device of the tensors
        :param download: Download an id that is not in the local Minari root (never when ``HF_HUB_OFFLINE`` is set)
        :param transforms: Optional transforms, see :class:`TransformOptions`
        :return: The buffer
        """
        items = [datasets] if isinstance(datasets, str | minari.MinariDataset) else list(datasets)
        loaded = [_load_minari(item, download) if isinstance(item, str) else item for item in items]
        return cls([_minari_source(dataset) for dataset in loaded], device, **transforms)

    @classmethod
    def from_d4rl_hdf5(
        cls,
        paths: str | Path | Sequence[str | Path],
        device: th.device | str = "auto",
        *,
        env_id: str | None = None,
        reference_scores: ReferenceScores | None = None,
        **transforms: Unpack[TransformOptions],
    ) -> Self:
        """
        Load one or several (concatenated) D4RL-format HDF5 files with h5py (d4rl is not needed).

        The files hold ``observations, actions, rewards, terminals, timeouts`` and optionally
        ``next_observations``. Without ``next_observations`` the next observation is the following
        row; a timed-out transition is then dropped (its true next observation is unknown) and a
        terminal one bootstraps from nothing, so its next observation is a copy of its observation.

        :param paths: HDF5 file(s), for example ``hopper_medium-v2.hdf5``
        :param device: PyTorch device of the tensors
        :param env_id: Gymnasium env of the data; default: inferred from the file name (``hopper`` -> ``Hopper-v5``)
        :param reference_scores: Reference returns; default: D4RL's table for the env family
        :param transforms: Optional transforms, see :class:`TransformOptions`
        :return: The buffer
        """
        items = [paths] if isinstance(paths, str | Path) else list(paths)
        return cls([_d4rl_source(Path(path), env_id, reference_scores) for path in items], device, **transforms)

    @classmethod
    def from_arrays(
        cls,
        *,
        observations: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_observations: np.ndarray,
        terminations: np.ndarray,
        truncations: np.ndarray,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        env_id: str | None = None,
        reference_scores: ReferenceScores | None = None,
        device: th.device | str = "auto",
        **transforms: Unpack[TransformOptions],
    ) -> Self:
        """
        Build a buffer from per-transition arrays; episodes end where ``terminations | truncations``.

        :param observations: Shape (n, obs_dim)
        :param actions: Shape (n, action_dim)
        :param rewards: Shape (n,)
        :param next_observations: Shape (n, obs_dim)
        :param terminations: Shape (n,), true where the episode reached a terminal state
        :param truncations: Shape (n,), true where the episode was cut by a time limit
        :param observation_space: Observation space of the data
        :param action_space: Action space of the data
        :param env_id: Gymnasium env of the data, if any
        :param reference_scores: Reference returns for normalized scores, if any
        :param device: PyTorch device of the tensors
        :param transforms: Optional transforms, see :class:`TransformOptions`
        :return: The buffer
        """
        chunk = TransitionChunk(
            np.asarray(observations),
            np.asarray(next_observations),
            np.asarray(actions),
            np.asarray(rewards),
            np.asarray(terminations, dtype=bool),
            np.asarray(truncations, dtype=bool),
            "arrays",
        )
        obs_space, act_space = _check_spaces("arrays", observation_space, action_space)
        _check_chunk_shapes(chunk, obs_space, act_space)
        source = _Source("arrays", [chunk], obs_space, act_space, env_id, reference_scores)
        return cls([source], device, **transforms)

    # Data access

    @property
    def observations(self) -> th.Tensor:  # type: ignore[override]
        """:return: All observations, shape (n, obs_dim), a view of the buffer's storage"""
        return self._split(self._data)[0]

    @property
    def next_observations(self) -> th.Tensor:  # type: ignore[override]
        """:return: All next observations, shape (n, obs_dim)"""
        return self._split(self._data)[1]

    @property
    def actions(self) -> th.Tensor:  # type: ignore[override]
        """
        :return: All actions, shape (n, action_dim), rescaled from the action space's bounds to [-1, 1] as SB3's
            off-policy algorithms store them (``policy.scale_action``); ``stats`` describes the raw actions
        """
        return self._split(self._data)[2]

    @property
    def rewards(self) -> th.Tensor:  # type: ignore[override]
        """:return: All (transformed) rewards, shape (n, 1)"""
        return self._split(self._data)[3]

    @property
    def dones(self) -> th.Tensor:  # type: ignore[override]
        """:return: 1.0 where the transition ends in a terminal state, shape (n, 1)"""
        return self._split(self._data)[4]

    def _split(self, rows: th.Tensor) -> tuple[th.Tensor, ...]:
        return th.split(rows, list(self._columns), dim=1)

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> ReplayBufferSamples:
        """
        Sample transitions uniformly with replacement.

        :param batch_size: Number of transitions
        :param env: Must be None: normalization is one of the buffer's own transforms
        :return: The batch, float32 tensors on the buffer's device; rewards and dones of shape (batch_size, 1)
        """
        indices = th.randint(self.buffer_size, (batch_size,), device=self.device)
        return self._get_samples(indices, env)

    def _get_samples(self, batch_inds: np.ndarray | th.Tensor, env: VecNormalize | None = None) -> ReplayBufferSamples:
        if env is not None:
            raise ValueError("OfflineReplayBuffer does not use VecNormalize: pass normalize_observations=True when loading")
        obs, next_obs, actions, rewards, dones = self._split(self._data[th.as_tensor(batch_inds, device=self.device)])
        return ReplayBufferSamples(obs, actions, next_obs, dones, rewards)

    def add(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError(
            "OfflineReplayBuffer is read-only: it holds a fixed dataset and must not receive environment transitions"
        )

    # Dataset information

    @property
    def env_id(self) -> str | None:
        """:return: Id of the Gymnasium env the data comes from, if known"""
        return self.env_spec.id if isinstance(self.env_spec, EnvSpec) else self.env_spec

    def make_env(self, **kwargs: Any) -> gym.Env:
        """
        Make the dataset's env, emitting the observations the buffer holds (flattened, normalized).

        :param kwargs: Passed to ``gym.make``
        :return: The environment
        """
        if self.env_spec is None:
            raise ValueError(
                f"Dataset {self.dataset_name} names no environment: pass the model an env= (an environment or its id)"
            )
        env = make_env(self.env_spec, **kwargs)
        if not isinstance(env.observation_space, spaces.Box) or env.observation_space.shape != self.obs_shape:
            env = gym.wrappers.FlattenObservation(env)
        return self.transforms.wrap_env(env)

    def check_env(self, env: gym.Env | VecEnv) -> None:
        """
        Raise a ValueError if ``env``'s spaces differ from the dataset's.

        :param env: Environment (or VecEnv) the data is to be used with
        """
        env_name = _env_name(env)
        obs_space = env.observation_space
        if isinstance(obs_space, spaces.Dict):
            obs_space = spaces.flatten_space(obs_space)
        if obs_space.shape != self.obs_shape:
            raise ValueError(
                f"Dataset {self.dataset_name} has observations of shape {self.obs_shape} but env {env_name} "
                f"has {obs_space.shape}"
            )
        action_space = env.action_space
        if not isinstance(action_space, spaces.Box) or not _same_box(action_space, self.action_space):
            raise ValueError(
                f"Dataset {self.dataset_name} has actions {_describe_box(self.action_space)} but env {env_name} "
                f"has actions {_describe_box(action_space) if isinstance(action_space, spaces.Box) else action_space}"
            )

    def normalized_score(self, returns: float | np.ndarray) -> float | np.ndarray:
        """
        D4RL normalized score, ``100 * (R - ref_min) / (ref_max - ref_min)``.

        :param returns: Undiscounted episode return(s) in the dataset's env
        :return: The normalized score(s)
        """
        if self.reference_scores is None:
            raise ValueError(
                f"Dataset {self.dataset_name} has no reference scores (no ref_min_score/ref_max_score in its "
                "metadata, no D4RL entry for its env): pass reference_scores=ReferenceScores(min, max, source)"
            )
        return self.reference_scores.normalize(returns)

    @property
    def nbytes(self) -> int:
        """:return: Bytes held by the transition tensor"""
        return self._data.element_size() * self._data.nelement()

    def describe(self) -> str:
        """:return: A short human-readable summary of the dataset"""
        stats = self.stats
        returns = stats.episode_returns
        lines = [
            f"dataset      {self.dataset_name}",
            f"env          {self.env_id}",
            f"transitions  {stats.n_transitions:,} in {stats.n_episodes:,} episodes "
            f"({stats.n_terminations:,} terminations, {stats.n_truncations:,} truncations)",
            f"spaces       obs {self.obs_shape}, actions {self.action_space.shape} in "
            f"[{self.action_space.low.min():g}, {self.action_space.high.max():g}]",
            f"returns      {returns.mean():.1f} +- {returns.std():.1f} (min {returns.min():.1f}, max {returns.max():.1f})",
        ]
        if self.reference_scores is not None:
            scores = self.reference_scores.normalize(returns)
            lines.append(f"normalized   {np.mean(scores):.1f} ({self.reference_scores.source})")
        transforms = self.transforms
        lines.append(
            f"transforms   normalize_observations={transforms.obs_mean is not None}, "
            f"reward_scale={transforms.reward_scale:g}, reward_bias={transforms.reward_bias:g}"
        )
        lines.append(f"memory       {self.nbytes / 2**20:.1f} MiB on {self.device}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.dataset_name!r}, size={self.buffer_size}, device={self.device})"


# Loading


def _load_minari(dataset_id: str, download: bool) -> minari.MinariDataset:
    try:
        return minari.load_dataset(dataset_id)
    except FileNotFoundError:
        pass
    offline = os.environ.get("HF_HUB_OFFLINE", "0").lower() in ("1", "true", "yes", "on")
    if download and not offline:
        try:
            minari.download_dataset(dataset_id)
        except Exception as error:
            raise ValueError(f"Could not download Minari dataset '{dataset_id}': {error}") from error
        return minari.load_dataset(dataset_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        local_ids = sorted(minari.list_local_datasets())
    root = os.environ.get("MINARI_DATASETS_PATH", "unset, so ~/.minari/datasets")
    advice = (
        "download=True cannot fetch it because HF_HUB_OFFLINE is set"
        if download
        else f"download it with `minari download {dataset_id}` or from_minari(..., download=True)"
    )
    raise FileNotFoundError(
        f"Minari dataset '{dataset_id}' is not in the local Minari root (MINARI_DATASETS_PATH: {root}). "
        f"Local datasets: {', '.join(local_ids) or 'none'}. To use it, {advice}, "
        "or point MINARI_DATASETS_PATH at a folder that holds it."
    )


def _minari_source(dataset: minari.MinariDataset) -> _Source:
    name = dataset.spec.dataset_id
    raw_obs_space, raw_action_space = dataset.observation_space, dataset.action_space
    obs_space, action_space = _check_spaces(name, raw_obs_space, raw_action_space)
    chunks = []
    for episode in dataset.iterate_episodes():
        label = f"{name} episode {episode.id}"
        observations = _flatten(episode.observations, raw_obs_space, label)
        actions = _flatten(episode.actions, raw_action_space, label)
        if len(observations) != len(actions) + 1:
            raise ValueError(f"{label}: {len(observations)} observations for {len(actions)} actions (expected one more)")
        chunk = TransitionChunk(
            observations[:-1],
            observations[1:],
            actions,
            np.asarray(episode.rewards),
            np.asarray(episode.terminations, dtype=bool),
            np.asarray(episode.truncations, dtype=bool),
            label,
        )
        _check_chunk_shapes(chunk, obs_space, action_space)
        chunks.append(chunk)
    metadata = dataset.storage.metadata
    reference_scores = None
    if metadata.get("ref_min_score") is not None and metadata.get("ref_max_score") is not None:
        reference_scores = ReferenceScores(
            float(metadata["ref_min_score"]), float(metadata["ref_max_score"]), f"Minari metadata of {name}"
        )
    return _Source(name, chunks, obs_space, action_space, dataset.spec.env_spec, reference_scores)


def _d4rl_source(path: Path, env_id: str | None, reference_scores: ReferenceScores | None) -> _Source:
    arrays = _read_d4rl_arrays(path)
    name = str(path)
    observations, actions = arrays["observations"], arrays["actions"]
    n_rows = len(observations)
    for key, array in arrays.items():
        if len(array) != n_rows:
            shapes = ", ".join(f"{k} {v.shape}" for k, v in arrays.items())
            raise ValueError(f"{name}: '{key}' has {len(array)} rows but 'observations' has {n_rows} ({shapes})")
    terminations = arrays["terminals"].astype(bool).reshape(-1)
    truncations = arrays["timeouts"].astype(bool).reshape(-1) & ~terminations
    if "next_observations" in arrays:
        next_observations, keep = arrays["next_observations"], np.ones(n_rows, dtype=bool)
    else:
        next_observations = np.concatenate([observations[1:], observations[-1:]])
        next_observations[terminations] = observations[terminations]
        # A timed-out row (and the file's last row) has no recorded successor.
        keep = ~truncations
        keep[-1] &= terminations[-1]
    family = env_family(path.stem)
    env_id = env_id or D4RL_GYMNASIUM_ENVS.get(family)
    reference_scores = reference_scores or d4rl_reference_scores(family)
    obs_space, action_space = _check_spaces(
        name, spaces.Box(-np.inf, np.inf, observations.shape[1:], np.float32), _infer_action_space(name, actions)
    )
    chunk = TransitionChunk(
        observations[keep],
        next_observations[keep],
        actions[keep],
        arrays["rewards"].reshape(-1)[keep],
        terminations[keep],
        truncations[keep],
        name,
    )
    _check_chunk_shapes(chunk, obs_space, action_space)
    return _Source(name, [chunk], obs_space, action_space, env_id, reference_scores)


def _read_d4rl_arrays(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise FileNotFoundError(f"D4RL HDF5 file {path} does not exist")
    try:
        with h5py.File(path, "r") as file:
            missing = [key for key in D4RL_REQUIRED_KEYS if key not in file]
            if missing:
                raise ValueError(
                    f"{path} is not a D4RL dataset: it lacks {', '.join(missing)} (it holds {', '.join(sorted(file.keys()))})"
                )
            keys = [*D4RL_REQUIRED_KEYS, *(["next_observations"] if "next_observations" in file else [])]
            return {key: np.asarray(file[key][()]) for key in keys}
    except OSError as error:
        raise ValueError(f"Cannot read D4RL HDF5 file {path} (truncated or corrupt?): {error}") from error


def _infer_action_space(name: str, actions: np.ndarray) -> spaces.Box:
    """D4RL files store no spaces; their MuJoCo and Adroit actions all lie in [-1, 1]."""
    if actions.ndim != 2:
        raise ValueError(f"{name}: 'actions' must have shape (n, action_dim), got {actions.shape}")
    if len(actions) and (actions.min() < -1.0 or actions.max() > 1.0):
        warnings.warn(f"{name}: actions exceed [-1, 1]; using the data's bounds as the action space")
        return spaces.Box(actions.min(axis=0), actions.max(axis=0), dtype=np.float32)
    return spaces.Box(-1.0, 1.0, actions.shape[1:], np.float32)


# Validation


def _check_spaces(name: str, observation_space: spaces.Space, action_space: spaces.Space) -> tuple[spaces.Box, spaces.Box]:
    """:return: The flat observation and action spaces the buffer holds"""
    if not isinstance(action_space, spaces.Box):
        raise ValueError(f"{name}: only continuous Box action spaces are supported, got {action_space}")
    if isinstance(observation_space, spaces.Dict):
        for key, subspace in observation_space.spaces.items():
            if not isinstance(subspace, spaces.Box | spaces.Dict) or is_image_space(subspace, check_channels=False):
                raise ValueError(f"{name}: observation '{key}' ({subspace}) cannot be flattened into a vector")
        flat = spaces.flatten_space(observation_space)
        assert isinstance(flat, spaces.Box)
        return flat, action_space
    if not isinstance(observation_space, spaces.Box) or is_image_space(observation_space, check_channels=False):
        raise ValueError(
            f"{name}: observation space {observation_space} is not supported; OfflineReplayBuffer holds flat vector "
            "observations (Box, or a Dict of Box spaces, which it flattens)"
        )
    if len(observation_space.shape) != 1:
        flat = spaces.flatten_space(observation_space)
        assert isinstance(flat, spaces.Box)
        return flat, action_space
    return observation_space, action_space


def _flatten(data: Any, space: spaces.Space, label: str) -> np.ndarray:
    """Stack a sequence of observations or actions of ``space`` into an array of shape (length, flat_dim)."""
    if isinstance(space, spaces.Dict):
        parts = [_flatten(data[key], subspace, f"{label} '{key}'") for key, subspace in space.spaces.items()]
        return np.concatenate(parts, axis=1)
    array = np.asarray(data)
    return array.reshape(len(array), -1)


def _check_chunk_shapes(chunk: TransitionChunk, obs_space: spaces.Box, action_space: spaces.Box) -> None:
    expected = {
        "observations": (obs_space.shape[0],),
        "next_observations": (obs_space.shape[0],),
        "actions": action_space.shape,
        "rewards": (),
        "terminations": (),
        "truncations": (),
    }
    n_rows = len(chunk.rewards)
    for field, row_shape in expected.items():
        shape = getattr(chunk, field).shape
        if shape != (n_rows, *row_shape):
            raise ValueError(f"{chunk.label}: '{field}' has shape {shape}, expected {(n_rows, *row_shape)}")
        values = getattr(chunk, field)
        if values.dtype.kind == "f" and not np.isfinite(values).all():
            row = int(np.flatnonzero(~np.isfinite(values).reshape(n_rows, -1).all(axis=1))[0])
            raise ValueError(f"{chunk.label}: '{field}' holds NaN or inf at row {row}")


def _check_compatible(sources: Sequence[_Source]) -> _Source:
    """Raise if concatenated sources differ in spaces, env or reference scores; return the first."""
    if not sources:
        raise ValueError("No dataset given")
    first = sources[0]
    for other in sources[1:]:
        if other.observation_space.shape != first.observation_space.shape:
            raise ValueError(
                f"Cannot concatenate {first.name} (observations {first.observation_space.shape}) and "
                f"{other.name} (observations {other.observation_space.shape})"
            )
        if not _same_box(other.action_space, first.action_space):
            raise ValueError(
                f"Cannot concatenate {first.name} (actions {_describe_box(first.action_space)}) and "
                f"{other.name} (actions {_describe_box(other.action_space)})"
            )
        first_env, other_env = _spec_id(first.env_spec), _spec_id(other.env_spec)
        if first_env and other_env and first_env != other_env:
            raise ValueError(f"Cannot concatenate {first.name} (env {first_env}) and {other.name} (env {other_env})")
        if first.reference_scores and other.reference_scores and first.reference_scores[:2] != other.reference_scores[:2]:
            raise ValueError(
                f"Cannot concatenate {first.name} (reference scores {first.reference_scores[:2]}) and "
                f"{other.name} (reference scores {other.reference_scores[:2]})"
            )
    return first


def _same_box(space: spaces.Box, other: spaces.Box) -> bool:
    return space.shape == other.shape and bool(np.allclose(space.low, other.low) and np.allclose(space.high, other.high))


def _describe_box(space: spaces.Box) -> str:
    return f"of shape {space.shape} with low {space.low.tolist()} and high {space.high.tolist()}"


def _env_name(env: gym.Env | VecEnv) -> str:
    spec = env.get_attr("spec", indices=0)[0] if isinstance(env, VecEnv) else env.unwrapped.spec
    return spec.id if spec is not None else type(env).__name__


def _spec_id(spec: EnvSpec | str | None) -> str | None:
    return spec.id if isinstance(spec, EnvSpec) else spec


# Assembly


def _fill_columns(data: np.ndarray, chunks: Sequence[TransitionChunk], columns: tuple[int, ...]) -> np.ndarray:
    """
    Write every chunk into ``data``'s column blocks.

    :return: Boolean array, true at the last transition of each episode
    """
    bounds = np.cumsum((0, *columns))
    episode_ends = np.empty(len(data), dtype=bool)
    row = 0
    for chunk in chunks:
        end = row + len(chunk.rewards)
        fields = (chunk.observations, chunk.next_observations, chunk.actions, chunk.rewards, chunk.terminations)
        for block, values in enumerate(fields):
            data[row:end, bounds[block] : bounds[block + 1]] = values.reshape(end - row, -1)
        episode_ends[row:end] = chunk.terminations | chunk.truncations
        episode_ends[end - 1] = True
        row = end
    return episode_ends


def _compute_statistics(data: np.ndarray, episode_ends: np.ndarray, columns: tuple[int, ...]) -> DatasetStatistics:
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


def _make_transforms(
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
    for name, value in (("reward_scale", reward_scale), ("reward_bias", reward_bias)):
        if not np.isfinite(value):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
    if normalize_observations and not obs_epsilon > 0:
        raise ValueError(
            f"obs_epsilon must be positive (it keeps a constant observation from dividing by 0), got {obs_epsilon!r}"
        )
    if not normalize_observations:
        return DatasetTransforms(reward_scale=float(reward_scale), reward_bias=float(reward_bias))
    return DatasetTransforms(stats.obs_mean, stats.obs_std + np.float32(obs_epsilon), float(reward_scale), float(reward_bias))


def _scale_actions(actions: np.ndarray, action_space: spaces.Box, dataset_name: str) -> None:
    """
    Rescale ``actions`` in place from the (bounded) action space to [-1, 1], SB3's ``scale_action``, after checking
    that they lie in it (within float32 rounding): a policy trained on them could never reproduce the others.
    """
    low, high = action_space.low, action_space.high
    tolerance = 1e-5 * np.maximum(1.0, np.where(np.isfinite(high - low), high - low, 1.0))
    outside = (actions < low - tolerance) | (actions > high + tolerance)
    if outside.any():
        row, column = np.argwhere(outside)[0]
        raise ValueError(
            f"Dataset {dataset_name}: {int(outside.sum())} actions lie outside the action space [{low[column]:g}, "
            f"{high[column]:g}], the first at row {row}, column {column}: {actions[row, column]:g}"
        )
    bounded = np.all(np.isfinite(low)) and np.all(np.isfinite(high))
    if bounded and not (np.all(low == -1.0) and np.all(high == 1.0)):
        actions[:] = 2.0 * (actions - low) / (high - low) - 1.0


def _apply_transforms(data: np.ndarray, transforms: DatasetTransforms, obs_dim: int) -> None:
    """Transform ``data`` in place (once, at load time)."""
    if transforms.obs_mean is not None:
        for block in (slice(0, obs_dim), slice(obs_dim, 2 * obs_dim)):
            data[:, block] = transforms.normalize_obs(data[:, block])
    if transforms.reward_scale != 1.0 or transforms.reward_bias != 0.0:
        data[:, -2] = data[:, -2] * transforms.reward_scale + transforms.reward_bias
