"""The replay buffer of fine-tuning: the offline dataset and the agent's own transitions, side by side."""

import os
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize

from sb3_rlad.common.files import atomic_path
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.common.validation import is_share

FILE_FORMAT = "sb3_rlad.online_transitions"
# The entries of a saved file and their types, checked before any is used
STATE_TYPES: dict[str, type] = {
    "dataset_name": str,
    "transitions": th.Tensor,
    "buffer_size": int,
    "pos": int,
    "full": bool,
    "offline_fraction": float,
}


class MixedReplayBuffer(ReplayBuffer):
    """
    An :class:`OfflineReplayBuffer` and a ring buffer of online transitions, sampled in a fixed proportion.

    The online part has the dataset's layout (one float32 tensor on the dataset's device, columns
    ``[obs | next_obs | actions | reward | done]``), so that a batch is two ``index_select`` and a ``cat`` on the
    device, without host round trips. It follows SB3's ``ReplayBuffer`` semantics: actions arrive rescaled to
    [-1, 1], a transition that ends an episode by a time limit (``TimeLimit.truncated``) keeps bootstrapping, and
    the oldest transitions are overwritten once ``buffer_size`` is reached. Rewards get the dataset's reward
    transform and its observations' standardization, as the dataset's own rows did.

    :param dataset: The offline data
    :param buffer_size: Capacity of the online part, in transitions
    :param offline_fraction: Share of every batch drawn from the dataset (0.5: RLPD's and Cal-QL's symmetric
        sampling; 0: online only; 1: offline only); the whole batch is offline while the online part is empty
    :param n_envs: Number of parallel environments adding transitions
    """

    def __init__(self, dataset: OfflineReplayBuffer, buffer_size: int, offline_fraction: float = 0.5, n_envs: int = 1):
        self.check_arguments(buffer_size, offline_fraction, n_envs)
        super(ReplayBuffer, self).__init__(
            buffer_size, dataset.observation_space, dataset.action_space, dataset.device, n_envs=n_envs
        )
        self.dataset = dataset
        self.offline_fraction = float(offline_fraction)
        self.handle_timeout_termination = True
        self.optimize_memory_usage = False
        self._online = th.zeros((buffer_size, dataset.row_width), dtype=th.float32, device=self.device)

    @staticmethod
    def check_arguments(buffer_size: int, offline_fraction: float, n_envs: int) -> None:
        """:raise ValueError: When the constructor's arguments make no buffer"""
        if not (isinstance(buffer_size, int) and buffer_size >= n_envs):
            raise ValueError(f"buffer_size must be a whole number >= n_envs ({n_envs}), got {buffer_size!r}")
        if not is_share(offline_fraction):
            raise ValueError(f"offline_fraction must be a number in [0, 1], got {offline_fraction!r}")

    @property
    def online_size(self) -> int:
        """:return: Number of online transitions held"""
        return self.buffer_size if self.full else self.pos

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Add one transition per env, as SB3's ``ReplayBuffer.add`` (``action`` rescaled to [-1, 1])."""
        n_envs = len(infos)
        timeouts = np.array([info.get("TimeLimit.truncated", False) for info in infos])
        terminations = np.asarray(done, dtype=bool).reshape(n_envs) & ~timeouts
        transforms = self.dataset.transforms
        rewards = np.asarray(reward, dtype=np.float64).reshape(n_envs) * transforms.reward_scale + transforms.reward_bias
        rows = np.concatenate(
            [
                transforms.normalize_obs(np.asarray(obs).reshape(n_envs, -1)),
                transforms.normalize_obs(np.asarray(next_obs).reshape(n_envs, -1)),
                np.asarray(action).reshape(n_envs, -1),
                rewards[:, None],
                terminations[:, None],
            ],
            axis=1,
            dtype=np.float32,
        )
        end = self.pos + n_envs
        positions = th.arange(self.pos, end, device=self.device) % self.buffer_size  # wraps around
        self._online[positions] = th.from_numpy(rows).to(self.device)
        self.full = self.full or end >= self.buffer_size
        self.pos = end % self.buffer_size

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> ReplayBufferSamples:
        """
        :param batch_size: Number of transitions: ``round(offline_fraction * batch_size)`` from the dataset, the
            rest from the online transitions (uniformly, with replacement)
        :param env: Must be None (observations are normalized by the dataset's transforms)
        :return: The batch
        """
        if env is not None:
            raise ValueError("MixedReplayBuffer does not use VecNormalize: the dataset's transforms normalize")
        n_offline = self.offline_rows(batch_size)
        offline = self.dataset.sample_rows(n_offline)
        n_online = batch_size - n_offline
        if n_online == 0:
            return self.dataset.as_samples(offline)
        online = self._online[th.randint(self.online_size, (n_online,), device=self.device)]
        return self.dataset.as_samples(th.cat([offline, online]))

    def offline_rows(self, batch_size: int) -> int:
        """
        :param batch_size: Number of transitions of a batch
        :return: How many of them :meth:`sample` draws from the dataset (the batch's first rows): all of them
            while no online transition is held
        """
        return batch_size if self.online_size == 0 else round(self.offline_fraction * batch_size)

    def observation_action_pairs(self) -> tuple[th.Tensor, th.Tensor]:
        """:return: The observations and actions of the dataset and of the online transitions held, in that order"""
        online = self.dataset.as_samples(self._online[: self.online_size])
        return th.cat([self.dataset.observations, online.observations]), th.cat([self.dataset.actions, online.actions])

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> ReplayBufferSamples:
        raise NotImplementedError("MixedReplayBuffer samples with sample()")

    def save(self, path: str | os.PathLike) -> None:
        """
        Save the online transitions (not the dataset: it is referenced by name) as a weights-only torch file.

        :param path: The file
        """
        state = {
            "format": FILE_FORMAT,
            "dataset_name": self.dataset.dataset_name,
            # A copy: a slice would save the whole preallocated buffer (torch.save writes a view's storage)
            "transitions": self._online[: self.online_size].to("cpu", copy=True),
            "buffer_size": self.buffer_size,
            "pos": self.pos,
            "full": self.full,
            "offline_fraction": self.offline_fraction,
        }
        with atomic_path(path) as partial:
            th.save(state, partial)

    @classmethod
    def load(cls, path: str | os.PathLike, dataset: OfflineReplayBuffer, n_envs: int = 1) -> "MixedReplayBuffer":
        """
        :param path: A file written by :meth:`save`
        :param dataset: The dataset it was collected beside (checked by name and layout)
        :param n_envs: Number of parallel environments adding transitions
        :return: The buffer, with its saved capacity and the saved transitions at their positions
        """
        try:
            state = th.load(path, map_location="cpu", weights_only=True)
        except Exception as error:
            raise ValueError(f"{path} is not an online-transitions file: {error}") from error
        if not (isinstance(state, dict) and state.get("format") == FILE_FORMAT):
            raise ValueError(f"{path} is not an online-transitions file (no {FILE_FORMAT!r} format entry)")
        for key, kind in STATE_TYPES.items():
            if not isinstance(state.get(key), kind):
                raise ValueError(f"{path}: its {key!r} entry is {type(state.get(key)).__name__}, not {kind.__name__}")
        if state["dataset_name"] != dataset.dataset_name:
            raise ValueError(f"{path} was collected beside {state['dataset_name']}, not {dataset.dataset_name}")
        transitions, buffer_size = state["transitions"], state["buffer_size"]
        if not 0 <= state["pos"] < buffer_size:
            raise ValueError(f"{path}: position {state['pos']} lies outside its buffer of {buffer_size} rows")
        if transitions.ndim != 2 or transitions.shape[1] != dataset.row_width or len(transitions) > buffer_size:
            raise ValueError(
                f"{path}: transitions of shape {tuple(transitions.shape)} do not fit a buffer of {buffer_size} rows "
                f"of width {dataset.row_width}"
            )
        if not th.isfinite(transitions).all():
            raise ValueError(f"{path}: the transitions hold NaN or inf")
        buffer = cls(dataset, buffer_size, state["offline_fraction"], n_envs)
        buffer._online[: len(transitions)] = transitions.to(buffer.device)
        buffer.full = state["full"] and len(transitions) == buffer_size
        buffer.pos = state["pos"]
        return buffer
