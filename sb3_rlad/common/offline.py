"""Training SB3 off-policy algorithms from an offline dataset, without environment interaction."""

from collections.abc import Sequence
from typing import Any, TypeAlias, TypeVar

import minari
import torch as th
from stable_baselines3 import SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, RolloutReturn, TrainFreq
from stable_baselines3.common.utils import get_device, update_learning_rate
from stable_baselines3.common.vec_env import VecEnv

from sb3_rlad.common.env_util import make_env
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer

DatasetLike: TypeAlias = str | minari.MinariDataset | OfflineReplayBuffer | Sequence[str | minari.MinariDataset]
SelfOfflineAlgorithm = TypeVar("SelfOfflineAlgorithm", bound="OfflineAlgorithm")

# Interaction settings that have no meaning when there is no interaction.
ONLINE_ONLY_KWARGS = ("learning_starts", "train_freq", "gradient_steps", "buffer_size", "replay_buffer_class")


def as_offline_buffer(dataset: DatasetLike, device: Any = "auto") -> OfflineReplayBuffer:
    """
    :param dataset: An ``OfflineReplayBuffer``, or Minari id(s) / dataset(s) to load into one
    :param device: Device of a buffer that has to be loaded
    :return: The buffer
    """
    if isinstance(dataset, OfflineReplayBuffer):
        return dataset
    return OfflineReplayBuffer.from_minari(dataset, device=device)


class OfflineAlgorithm(OffPolicyAlgorithm):
    """
    Mixin that trains an SB3 off-policy algorithm purely from an :class:`OfflineReplayBuffer`.

    Put it first in the bases: ``class OfflineTD3(OfflineAlgorithm, TD3)``. ``learn(total_timesteps)``
    then does ``total_timesteps`` gradient steps; ``num_timesteps`` counts gradient steps, and the
    callbacks (evaluation, checkpoints, progress bar, early stopping) and the logger see one step
    per gradient step. The environment only provides the spaces and serves for evaluation: it is
    never stepped during ``learn()``. ``log_interval`` is in gradient steps.

    :param policy: The policy model to use (MlpPolicy, ...)
    :param env: The environment (or its id) of the dataset; default: the dataset's own env
    :param dataset: The data: an ``OfflineReplayBuffer`` or Minari id(s). Only a model being loaded may lack one.
    :param kwargs: The host algorithm's other arguments (interaction settings such as ``learning_starts``
        or ``train_freq`` are refused: there is no interaction)
    """

    def __init__(self, policy: Any, env: GymEnv | str | None = None, *, dataset: DatasetLike | None = None, **kwargs: Any):
        init_setup_model = kwargs.pop("_init_setup_model", True)
        online_only = [key for key in ONLINE_ONLY_KWARGS if key in kwargs]
        if online_only:
            raise ValueError(f"{type(self).__name__} trains offline: {', '.join(online_only)} cannot be set")
        buffer = None if dataset is None else as_offline_buffer(dataset, kwargs.get("device", "auto"))
        if buffer is not None:
            env = _dataset_env(buffer, env)
        elif init_setup_model:
            raise ValueError(f"{type(self).__name__} needs dataset= (an OfflineReplayBuffer or a Minari dataset id)")
        # Set up below, once the dataset is the replay buffer: SB3's _setup_model() only builds one when there is none.
        kwargs["_init_setup_model"] = False
        super().__init__(
            policy,
            env,  # type: ignore[arg-type]
            learning_starts=0,
            train_freq=1,
            # The gradient step happens in collect_rollouts(), before the callbacks see it.
            gradient_steps=0,
            buffer_size=1,
            **kwargs,
        )
        if buffer is not None:
            self.set_dataset(buffer)
        if init_setup_model:
            self._setup_model()

    def set_dataset(self, dataset: DatasetLike) -> None:
        """
        Use ``dataset`` as the model's replay buffer, for instance after :meth:`load`.

        :param dataset: An ``OfflineReplayBuffer`` on the model's device, or Minari id(s)
        """
        buffer = as_offline_buffer(dataset, self.device)
        if buffer.device != get_device(self.device):
            raise ValueError(f"Dataset {buffer.dataset_name} is on {buffer.device} but the model is on {self.device}")
        if self.env is not None:
            buffer.check_env(self.env)
        self.replay_buffer = buffer
        self.dataset_name = buffer.dataset_name
        self.dataset_transforms = buffer.transforms.to_dict()

    @property
    def dataset(self) -> OfflineReplayBuffer:
        """:return: The offline dataset the model trains on"""
        if not isinstance(self.replay_buffer, OfflineReplayBuffer):
            raise ValueError(f"This {type(self).__name__} has no dataset: pass dataset= to load() or call set_dataset()")
        return self.replay_buffer

    def _own_learning_rates(self) -> dict[th.optim.Optimizer, float]:
        """
        :return: The optimizers that follow a learning rate of their own instead of ``learning_rate``, with the
            current value of each (called at every update; none by default)
        """
        return {}

    def _update_learning_rate(self, optimizers: list[th.optim.Optimizer] | th.optim.Optimizer) -> None:
        """SB3's update from ``learning_rate`` (and its log entry), except for the optimizers with their own rate."""
        own_rates = self._own_learning_rates()
        optimizers = optimizers if isinstance(optimizers, list) else [optimizers]
        super()._update_learning_rate([optimizer for optimizer in optimizers if optimizer not in own_rates])
        for optimizer, learning_rate in own_rates.items():
            update_learning_rate(optimizer, learning_rate)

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
        Offline stand-in for collecting experience: one gradient step on the dataset, then the callbacks.

        :return: One "step" done, no episode, and whether the callbacks let training continue
        """
        callback.on_rollout_start()
        self.train(gradient_steps=1, batch_size=self.batch_size)
        self.num_timesteps += 1
        callback.update_locals(locals())
        continue_training = callback.on_step()
        self._update_current_progress_remaining(self.num_timesteps, self._total_timesteps)
        self._on_step()
        if log_interval is not None and self.num_timesteps % log_interval == 0:
            self.dump_logs()
        callback.on_rollout_end()
        return RolloutReturn(1, 0, continue_training)

    def learn(
        self: SelfOfflineAlgorithm,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1000,
        tb_log_name: str = "run",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfOfflineAlgorithm:
        """
        Train for ``total_timesteps`` gradient steps on the dataset.

        :param total_timesteps: Number of gradient steps
        :param callback: Callback(s) called after every gradient step
        :param log_interval: Gradient steps between two dumps of the logger
        :param tb_log_name: Name of the run for TensorBoard logging
        :param reset_num_timesteps: Whether to reset the step counter (False continues a run)
        :param progress_bar: Display a progress bar using tqdm and rich
        :return: The trained model
        """
        self.dataset  # noqa: B018 -- fails early with a clear message when there is no dataset
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfOfflineAlgorithm],
        path: Any,
        env: GymEnv | None = None,
        device: Any = "auto",
        *,
        dataset: DatasetLike | None = None,
        **kwargs: Any,
    ) -> SelfOfflineAlgorithm:
        """
        Load a model saved with ``save()``; SB3's ``load()`` plus the dataset to continue training on.

        :param path: The zip file
        :param env: Environment to evaluate (and check spaces) with; default: the dataset's env, if a dataset is given
        :param device: Device of the model
        :param dataset: Dataset to continue training on (optional for prediction and evaluation)
        :param kwargs: Passed to SB3's ``load()``
        :return: The model
        """
        buffer = None if dataset is None else as_offline_buffer(dataset, device)
        if buffer is not None:
            env = _dataset_env(buffer, env)
        model = super().load(path, env=env, device=device, **kwargs)
        if buffer is not None:
            model.set_dataset(buffer)
        return model


def _dataset_env(buffer: OfflineReplayBuffer, env: GymEnv | str | None) -> GymEnv:
    """The env to build a model with: the dataset's own by default, with the dataset's transforms."""
    if env is None:
        return buffer.make_env()
    if isinstance(env, str):
        return buffer.make_env() if env == buffer.env_id else buffer.transforms.wrap_env(make_env(env))
    return env


class OfflineSAC(OfflineAlgorithm, SAC):
    """
    SB3's SAC trained purely offline. Arguments as :class:`SAC`, plus ``dataset``.

    The offline loop calls SB3's ``train()`` one gradient step at a time, and SB3 counts
    ``target_update_interval`` within a call, so targets are updated every step whatever its value;
    ``RLADSAC(..., weight_fn="none")`` is the same algorithm with a global count (and faster).
    """


class OfflineTD3(OfflineAlgorithm, TD3):
    """SB3's TD3 trained purely offline. Arguments as :class:`TD3`, plus ``dataset``."""
