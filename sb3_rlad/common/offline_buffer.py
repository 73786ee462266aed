"""A replay buffer that holds a whole offline dataset as torch tensors."""

import copy
import dataclasses
import functools
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal, NamedTuple

import gymnasium as gym
import minari
import numpy as np
import torch as th
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecEnv, VecNormalize
from typing_extensions import Self, Unpack

from sb3_rlad.common.dataset_loading import (
    DataSource,
    TransitionChunk,
    as_flags,
    check_chunk,
    check_compatible,
    check_spaces,
    d4rl_source,
    describe_box,
    fill_columns,
    load_minari,
    minari_source,
    same_box,
    sb3_transitions,
)
from sb3_rlad.common.dataset_transforms import (
    DatasetStatistics,
    DatasetTransforms,
    TransformOptions,
    apply_transforms,
    compute_statistics,
    make_transforms,
    scale_actions,
)
from sb3_rlad.common.env_util import make_env
from sb3_rlad.common.reference_scores import ReferenceScores
from sb3_rlad.common.validation import is_share

__all__ = [
    "DatasetStatistics",
    "DatasetTransforms",
    "OfflineReplayBuffer",
    "SamplesWithNextActions",
    "TransformOptions",
    "TransitionChunk",
]


class SamplesWithNextActions(NamedTuple):
    """SB3's batch fields, and the dataset's action at each next observation (what ReBRAC's target penalty needs)."""

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    next_actions: th.Tensor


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
    :param trust_env_spec: Let :meth:`make_env` build the env exactly as the dataset's stored spec says, whatever
        code it names; by default only the registered env of the spec's id is built (see
        :func:`sb3_rlad.common.env_util.registered_spec`)
    :param transforms: Optional transforms, see :class:`TransformOptions`
    """

    # The dataset's observation space (flattened when the source space is a Dict)
    observation_space: spaces.Box
    action_space: spaces.Box

    def __init__(
        self,
        sources: Sequence[DataSource],
        device: th.device | str = "auto",
        *,
        trust_env_spec: bool = False,
        **transforms: Unpack[TransformOptions],
    ):
        first = check_compatible(sources)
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
        self.trust_env_spec = trust_env_spec
        self.reference_scores = next((s.reference_scores for s in sources if s.reference_scores is not None), None)

        obs_dim, action_dim = int(np.prod(self.obs_shape)), self.action_dim
        self._columns = (obs_dim, obs_dim, action_dim, 1, 1)
        data = np.empty((n_transitions, sum(self._columns)), dtype=np.float32)
        episode_ends = fill_columns(data, chunks, self._columns)
        self.stats = compute_statistics(data, episode_ends, self._columns)
        self.transforms = make_transforms(self.stats, **transforms)
        apply_transforms(data, self.transforms, obs_dim)
        actions = data[:, 2 * obs_dim : 2 * obs_dim + action_dim]
        scale_actions(actions, self.action_space, self.dataset_name, scaled=first.scaled_actions)
        self._data = th.from_numpy(data).to(self.device)

    # Constructors

    @classmethod
    def from_minari(
        cls,
        datasets: "str | minari.MinariDataset | Sequence[str | minari.MinariDataset]",
        device: th.device | str = "auto",
        *,
        download: bool = False,
        trust_env_spec: bool = False,
        **transforms: Unpack[TransformOptions],
    ) -> Self:
        """
        Load one or several (concatenated) Minari datasets.

        :param datasets: Dataset id(s) (``"mujoco/hopper/medium-v0"``, ``"D4RL/pen/human-v2"``, a local id)
            or ``minari.MinariDataset`` object(s)
        :param device: PyTorch device of the tensors
        :param download: Download an id that is not in the local Minari root (never when ``HF_HUB_OFFLINE`` is set)
        :param trust_env_spec: Build the env as the datasets' stored spec says, whatever code it names (only for
            files you trust; by default only the registered env of the spec's id is built)
        :param transforms: Optional transforms, see :class:`TransformOptions`
        :return: The buffer
        """
        items = [datasets] if isinstance(datasets, str | minari.MinariDataset) else list(datasets)
        loaded = [load_minari(item, download) if isinstance(item, str) else item for item in items]
        return cls([minari_source(dataset) for dataset in loaded], device, trust_env_spec=trust_env_spec, **transforms)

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
        return cls([d4rl_source(Path(path), env_id, reference_scores) for path in items], device, **transforms)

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
        action_units: Literal["env", "scaled"] = "env",
        **transforms: Unpack[TransformOptions],
    ) -> Self:
        """
        Build a buffer from per-transition arrays; episodes end where ``terminations | truncations``.

        :param observations: Shape (n, obs_dim)
        :param actions: Shape (n, action_dim), in the units of ``action_space`` (what the env takes), unless
            ``action_units="scaled"``
        :param rewards: Shape (n,)
        :param next_observations: Shape (n, obs_dim)
        :param terminations: Shape (n,), true where the episode reached a terminal state
        :param truncations: Shape (n,), true where the episode was cut by a time limit
        :param observation_space: Observation space of the data
        :param action_space: Action space of the data
        :param env_id: Gymnasium env of the data, if any
        :param reference_scores: Reference returns for normalized scores, if any
        :param device: PyTorch device of the tensors
        :param action_units: ``"env"`` (the action space's units; rescaled to [-1, 1] here) or ``"scaled"`` (in
            [-1, 1] already, as SB3's replay buffers hold them: kept as they are)
        :param transforms: Optional transforms, see :class:`TransformOptions`
        :return: The buffer
        """
        if action_units not in ("env", "scaled"):
            raise ValueError(f"action_units must be 'env' or 'scaled', got {action_units!r}")
        chunk = TransitionChunk(
            np.asarray(observations),
            np.asarray(next_observations),
            np.asarray(actions),
            np.asarray(rewards),
            as_flags(terminations, "arrays", "terminations"),
            as_flags(truncations, "arrays", "truncations"),
            "arrays",
        )
        obs_space, act_space = check_spaces("arrays", observation_space, action_space)
        check_chunk(chunk, obs_space, act_space)
        source = DataSource("arrays", [chunk], obs_space, act_space, env_id, reference_scores, action_units == "scaled")
        return cls([source], device, **transforms)

    @classmethod
    def from_sb3(
        cls,
        buffer: ReplayBuffer,
        env_id: str | None = None,
        reference_scores: ReferenceScores | None = None,
        device: th.device | str = "auto",
        **transforms: Unpack[TransformOptions],
    ) -> Self:
        """
        The transitions of an SB3 replay buffer (``model.replay_buffer``, or one that ``load_replay_buffer()``
        restored), oldest first, each env's in turn. Its actions are SB3's, in [-1, 1] already, and stay as they
        are; with ``handle_timeout_termination`` its timeouts become truncations (they keep bootstrapping), without
        it every done is a termination, as SB3 trained on it.

        :param buffer: An SB3 ``ReplayBuffer`` with a Box observation space
        :param env_id: Gymnasium env of the data, if any (the model's env otherwise)
        :param reference_scores: Reference returns for normalized scores, if any
        :param device: PyTorch device of the tensors
        :param transforms: Optional transforms, see :class:`TransformOptions`
        :return: The buffer
        """
        observations, next_observations, actions, rewards, terminations, truncations = sb3_transitions(buffer)
        return cls.from_arrays(
            observations=observations,
            actions=actions,
            rewards=rewards,
            next_observations=next_observations,
            terminations=terminations,
            truncations=truncations,
            observation_space=buffer.observation_space,  # type: ignore[arg-type]
            action_space=buffer.action_space,  # type: ignore[arg-type]
            env_id=env_id,
            reference_scores=reference_scores,
            device=device,
            action_units="scaled",
            **transforms,
        )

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

    def standardized(self, obs_epsilon: float = 1e-3) -> "OfflineReplayBuffer":
        """
        The same dataset with standardized observations, as ``normalize_observations=True`` at loading gives it.

        :param obs_epsilon: Added to the std before dividing
        :return: A new buffer (this one when its observations are standardized already)
        """
        if self.transforms.obs_mean is not None:
            return self
        standardizing = make_transforms(self.stats, normalize_observations=True, obs_epsilon=obs_epsilon)
        data = self._data.cpu().numpy().copy()
        apply_transforms(data, DatasetTransforms(standardizing.obs_mean, standardizing.obs_std), self._columns[0])
        buffer = copy.copy(self)
        buffer._data = th.from_numpy(data).to(self.device)
        buffer.transforms = dataclasses.replace(
            self.transforms, obs_mean=standardizing.obs_mean, obs_std=standardizing.obs_std
        )
        return buffer

    def best_episodes(self, fraction: float) -> th.Tensor:
        """
        The transitions of the episodes with the highest returns (of the dataset's own rewards, before any
        transform), such as the expert half of a medium-expert mixture.

        :param fraction: Share of the episodes to keep, in (0, 1]: the ``round(fraction * n_episodes)`` best, at
            least one (ties: the earlier episode)
        :return: Their row indices, in dataset order, shape (n,), on ``device``
        """
        if not is_share(fraction, zero_allowed=False):
            raise ValueError(f"The share of the best episodes must be in (0, 1], got {fraction!r}")
        returns = self.stats.episode_returns
        best = np.zeros(len(returns), dtype=bool)
        best[np.argsort(-returns, kind="stable")[: max(1, round(fraction * len(returns)))]] = True
        return th.as_tensor(np.flatnonzero(np.repeat(best, self.stats.episode_lengths)), device=self.device)

    @property
    def row_width(self) -> int:
        """:return: Number of float32 columns of a stored transition (``[obs | next_obs | actions | reward | done]``)"""
        return sum(self._columns)

    def _split(self, rows: th.Tensor) -> tuple[th.Tensor, ...]:
        return th.split(rows, list(self._columns), dim=1)

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> ReplayBufferSamples:
        """
        Sample transitions uniformly with replacement.

        :param batch_size: Number of transitions
        :param env: Must be None: normalization is one of the buffer's own transforms
        :return: The batch, float32 tensors on the buffer's device; rewards and dones of shape (batch_size, 1)
        """
        if env is not None:
            raise ValueError("OfflineReplayBuffer does not use VecNormalize: pass normalize_observations=True when loading")
        return self.as_samples(self.sample_rows(batch_size))

    def sample_rows(self, batch_size: int) -> th.Tensor:
        """:return: ``batch_size`` stored rows drawn uniformly with replacement, shape (batch_size, row_width)"""
        return self._data[th.randint(self.buffer_size, (batch_size,), device=self.device)]

    def sample_with_next_actions(self, batch_size: int) -> "SamplesWithNextActions":
        """
        Sample as :meth:`sample` does (the same random draws), with the dataset's action at each next state.

        :param batch_size: Number of transitions
        :return: The batch and its ``next_actions`` (:attr:`next_actions`)
        """
        indices = th.randint(self.buffer_size, (batch_size,), device=self.device)
        obs, next_obs, actions, rewards, dones = self._split(self._data[indices])
        return SamplesWithNextActions(obs, actions, next_obs, dones, rewards, self.next_actions[indices])

    @functools.cached_property
    def next_actions(self) -> th.Tensor:
        """
        :return: The dataset's action at each transition's next state: the next row's within an episode, the row's
            own at an episode's last step (a terminal one is never bootstrapped from), shape (n, action_dim)
        """
        ends = np.cumsum(self.stats.episode_lengths) - 1
        following = np.arange(1, self.buffer_size + 1)
        following[ends] = ends
        return self.actions[th.as_tensor(following, device=self.device)]

    def as_samples(self, rows: th.Tensor) -> ReplayBufferSamples:
        """:return: Rows of the buffer's layout as SB3's batch"""
        obs, next_obs, actions, rewards, dones = self._split(rows)
        return ReplayBufferSamples(obs, actions, next_obs, dones, rewards)

    def _get_samples(self, batch_inds: np.ndarray | th.Tensor, env: VecNormalize | None = None) -> ReplayBufferSamples:
        if env is not None:
            raise ValueError("OfflineReplayBuffer does not use VecNormalize: pass normalize_observations=True when loading")
        return self.as_samples(self._data[th.as_tensor(batch_inds, device=self.device)])

    def add(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError(
            "OfflineReplayBuffer is read-only: it holds a fixed dataset and must not receive environment transitions"
        )

    # Dataset information

    @property
    def env_id(self) -> str | None:
        """:return: Id of the Gymnasium env the data comes from, if known"""
        return self.env_spec.id if isinstance(self.env_spec, EnvSpec) else self.env_spec

    def env_for(self, env: gym.Env | VecEnv | str | None) -> gym.Env | VecEnv:
        """
        :param env: The env a model of this dataset is given: None or the dataset's env id for the dataset's own
            (:meth:`make_env`), another id for that env, or an env
        :return: The env
        """
        if env is None or env == self.env_id:
            return self.make_env()
        return make_env(env) if isinstance(env, str) else env

    def make_env(self, **kwargs: Any) -> gym.Env:
        """
        Make the dataset's env: its own observations (flattened where the data's are) and actions, which a model
        trained on the dataset takes as they are (its ``predict()`` applies the dataset's transforms).

        :param kwargs: Passed to ``gym.make``
        :return: The environment
        """
        if self.env_spec is None:
            raise ValueError(
                f"Dataset {self.dataset_name} names no environment: pass the model an env= (an environment or its id)"
            )
        env = make_env(self.env_spec, trust_spec=self.trust_env_spec, **kwargs)
        if not isinstance(env.observation_space, spaces.Box) or env.observation_space.shape != self.obs_shape:
            env = gym.wrappers.FlattenObservation(env)
        return env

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
        if not isinstance(action_space, spaces.Box) or not same_box(action_space, self.action_space):
            raise ValueError(
                f"Dataset {self.dataset_name} has actions {describe_box(self.action_space)} but env {env_name} "
                f"has actions {describe_box(action_space) if isinstance(action_space, spaces.Box) else action_space}"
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


def _env_name(env: gym.Env | VecEnv) -> str:
    spec = env.get_attr("spec", indices=0)[0] if isinstance(env, VecEnv) else env.unwrapped.spec
    return spec.id if spec is not None else type(env).__name__
