"""Fine-tuning online: SB3's off-policy loop on an env, with batches from the dataset and the online transitions."""

import inspect
from abc import abstractmethod
from typing import Any, ClassVar, TypeVar

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise, NormalActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, RolloutReturn, TrainFreq
from stable_baselines3.common.utils import check_for_correct_spaces
from stable_baselines3.common.vec_env import VecEnv, unwrap_vec_normalize

from sb3_rlad.common.mixed_buffer import MixedReplayBuffer
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.common.validation import is_whole_number

SelfOnlineFineTuning = TypeVar("SelfOnlineFineTuning", bound="OnlineFineTuning")


class OnlineFineTuning(OffPolicyAlgorithm):
    """
    Mixin of the offline algorithms (:class:`~sb3_rlad.common.offline.OfflineAlgorithm`): :meth:`finetune` continues
    a model trained offline with SB3's own off-policy loop on an env, each batch drawn from the dataset and the
    agent's transitions (:class:`~sb3_rlad.common.mixed_buffer.MixedReplayBuffer`).
    """

    # Why the algorithm cannot continue online with finetune(), or None if it can
    finetune_blocker: ClassVar[str | None] = None
    # Standard deviation of the Gaussian exploration noise finetune() adds to a deterministic policy (0: none)
    exploration_noise_std: ClassVar[float] = 0.0
    # The num_timesteps at which fine-tuning began (None: the model has only trained offline)
    finetune_start: int | None

    @property
    @abstractmethod
    def dataset(self) -> OfflineReplayBuffer:
        """:return: The offline dataset the model trains on"""

    @abstractmethod
    def _compile_for(self, n_updates: int) -> None:
        """Choose the eager or the compiled update for a call of ``n_updates`` updates."""

    @abstractmethod
    def check_divergence(self) -> None:
        """Raise an error if training diverged."""

    def finetune(
        self: SelfOnlineFineTuning,
        total_timesteps: int,
        env: GymEnv | str | None = None,
        callback: MaybeCallback = None,
        *,
        offline_fraction: float = 0.5,
        buffer_size: int = 1_000_000,
        learning_starts: int = 0,
        train_freq: int = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        log_interval: int = 4,
        tb_log_name: str = "finetune",
        progress_bar: bool = False,
    ) -> SelfOnlineFineTuning:
        """
        Continue training online: SB3's off-policy loop on ``env``, each batch drawn from the dataset and the
        agent's own transitions (:class:`~sb3_rlad.common.mixed_buffer.MixedReplayBuffer`).

        ``total_timesteps`` counts environment steps, as SB3 does online; ``num_timesteps`` goes on from the offline
        phase's count (``finetune_start`` records where fine-tuning began), so callbacks, the logger and
        :class:`~sb3_rlad.common.callbacks.OfflineEvalCallback` continue their curves. The algorithm's update is the
        same as offline (its loss, and the terms passed into it). A second call continues the fine-tuning (its
        buffer settings are those of the first call); after :meth:`load`, :meth:`load_replay_buffer` restores the
        online transitions.

        :param total_timesteps: Environment steps to take (a multiple of ``train_freq * n_envs``)
        :param env: Environment to collect in; default: the model's (the dataset's env, with its transforms)
        :param callback: Callback(s) called at every environment step
        :param offline_fraction: Share of each batch drawn from the dataset (0.5: symmetric sampling; 0: online only)
        :param buffer_size: Capacity of the online part of the replay buffer
        :param learning_starts: Environment steps collected with the pretrained policy before the first update
        :param train_freq: Environment steps between two training phases
        :param gradient_steps: Gradient steps of each training phase
        :param action_noise: Exploration noise; default: the model's, else for a deterministic policy (TD3 family)
            Gaussian noise of std :attr:`exploration_noise_std` (0.1, TD3's), else none
        :param log_interval: Episodes between two dumps of the logger, as in SB3
        :param tb_log_name: Name of the run for TensorBoard logging
        :param progress_bar: Display a progress bar using tqdm and rich
        :return: The fine-tuned model
        """
        self.check_finetune_arguments(
            total_timesteps,
            self._collecting_envs(env),
            offline_fraction=offline_fraction,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
        )
        if env is not None:
            self._set_collection_env(self.dataset.env_for(env))
        if not isinstance(self.replay_buffer, MixedReplayBuffer):
            self.replay_buffer = MixedReplayBuffer(self.dataset, buffer_size, offline_fraction, self.n_envs)
        if self.finetune_start is None:
            self.finetune_start = self.num_timesteps
            self.learning_starts = self.num_timesteps + learning_starts
        self.train_freq, self.gradient_steps = (train_freq, "step"), gradient_steps
        self._convert_train_freq()
        if action_noise is not None:
            self.action_noise = action_noise
        elif self.action_noise is None and self.exploration_noise_std > 0:
            n_actions = get_action_dim(self.action_space)
            self.action_noise = NormalActionNoise(np.zeros(n_actions), np.full(n_actions, self.exploration_noise_std))
        self._compile_for(total_timesteps // (train_freq * self.n_envs) * gradient_steps)
        OffPolicyAlgorithm.learn(self, total_timesteps, callback, log_interval, tb_log_name, False, progress_bar)
        self.check_divergence()
        return self

    def _set_collection_env(self, env: GymEnv) -> None:
        """SB3's ``set_env()``, but any number of envs: the offline phase's one env says nothing of how many collect."""
        vec_env = self._wrap_env(env, self.verbose)
        check_for_correct_spaces(vec_env, self.observation_space, self.action_space)
        self._vec_normalize_env = unwrap_vec_normalize(vec_env)
        self.n_envs, self.env, self._last_obs = vec_env.num_envs, vec_env, None

    def _collecting_envs(self, env: GymEnv | str | None) -> int:
        """:return: How many envs :meth:`finetune` collects in with ``env`` (a dataset id or a gym env: one)"""
        if env is None:
            return self.n_envs
        return env.num_envs if isinstance(env, VecEnv) else 1

    @classmethod
    def check_finetune_arguments(cls, total_timesteps: int, n_envs: int = 1, **kwargs: Any) -> None:
        """
        Refuse what :meth:`finetune` would refuse, without a model: a run's fine-tuning settings are checked before
        its offline phase.

        :param total_timesteps: Environment steps of fine-tuning
        :param n_envs: Number of envs that will collect
        :param kwargs: Keyword arguments of :meth:`finetune`; the others take its defaults
        :raise NotImplementedError: When the algorithm cannot be fine-tuned
        :raise TypeError: When an argument is not one of :meth:`finetune`'s
        :raise ValueError: When a value is out of its range
        """
        if cls.finetune_blocker is not None:
            raise NotImplementedError(f"{cls.__name__} cannot be fine-tuned online: {cls.finetune_blocker}")
        signature = inspect.signature(OnlineFineTuning.finetune)
        settings = signature.bind(None, total_timesteps, **kwargs)
        settings.apply_defaults()
        given = settings.arguments
        for name, minimum in (("total_timesteps", 1), ("train_freq", 1), ("gradient_steps", 0), ("learning_starts", 0)):
            if not is_whole_number(given[name], minimum):
                raise ValueError(f"finetune(): {name} must be a whole number >= {minimum}, got {given[name]!r}")
        if total_timesteps % (given["train_freq"] * n_envs):
            raise ValueError(
                f"finetune(): total_timesteps ({total_timesteps}) must be a multiple of train_freq * n_envs "
                f"({given['train_freq']} * {n_envs}), so that exactly that many environment steps are taken"
            )
        MixedReplayBuffer.check_arguments(given["buffer_size"], given["offline_fraction"], n_envs)

    @property
    def online_timesteps(self) -> int:
        """:return: Environment steps taken by :meth:`finetune` so far"""
        return 0 if self.finetune_start is None else self.num_timesteps - self.finetune_start

    def save_replay_buffer(self, path: Any) -> None:
        """
        Save the online transitions of fine-tuning (the dataset is not copied: :meth:`load_replay_buffer` takes it
        from the model), as a weights-only torch file.

        :param path: The file
        """
        if not isinstance(self.replay_buffer, MixedReplayBuffer):
            raise ValueError(f"This {type(self).__name__} holds no online transitions: it has not been fine-tuned")
        self.replay_buffer.save(path)

    def load_replay_buffer(self, path: Any, truncate_last_traj: bool = True) -> None:
        """
        Restore the online transitions saved by :meth:`save_replay_buffer`, beside the model's dataset.

        :param path: The file
        :param truncate_last_traj: Unused (SB3's argument for its optimized buffers)
        """
        self.replay_buffer = MixedReplayBuffer.load(path, self.dataset, self.n_envs)

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: Any,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        """
        SB3's collection of ``train_freq`` env steps, always with the policy (``learning_starts`` only delays the
        updates, see :meth:`finetune`).
        """
        return super().collect_rollouts(env, callback, train_freq, replay_buffer, action_noise, 0, log_interval)
