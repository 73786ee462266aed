"""Training SB3 off-policy algorithms from an offline dataset, without environment interaction."""

import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar, Literal, TypeAlias, TypeVar

import minari
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, ReplayBufferSamples
from stable_baselines3.common.utils import get_device, update_learning_rate

from sb3_rlad.common.entropy import check_ent_coef
from sb3_rlad.common.fast_step import CompiledStep, unsupported_reason
from sb3_rlad.common.files import atomic_path
from sb3_rlad.common.finetuning import OnlineFineTuning
from sb3_rlad.common.mixed_buffer import MixedReplayBuffer
from sb3_rlad.common.offline_buffer import DatasetTransforms, OfflineReplayBuffer
from sb3_rlad.common.safe_load import (
    LITERALS_KEY,
    ModelFileError,
    check_model_zip,
    check_saved_algorithm,
    literal_objects,
    safe_custom_objects,
)
from sb3_rlad.common.target_update import TargetUpdater
from sb3_rlad.common.update_monitor import UpdateMonitor
from sb3_rlad.common.update_terms import UpdateTerms
from sb3_rlad.common.validation import check_sizes, is_finite_number, is_share

DatasetLike: TypeAlias = str | minari.MinariDataset | OfflineReplayBuffer | ReplayBuffer | Sequence[str | minari.MinariDataset]
CompileSetting: TypeAlias = bool | Literal["auto"]
SelfOfflineAlgorithm = TypeVar("SelfOfflineAlgorithm", bound="OfflineAlgorithm")

# Interaction settings that have no meaning when there is no interaction.
ONLINE_ONLY_KWARGS = ("learning_starts", "train_freq", "gradient_steps", "buffer_size", "replay_buffer_class")
# compile_update="auto" compiles the update for a learn() call of at least this many gradient steps: compiling one
# graph took 15-47 s without a cache on one CPU thread and saves about 4 ms a step (SAC, batch 256, 256x256)
COMPILE_MIN_STEPS = 20_000


def as_offline_buffer(dataset: DatasetLike, device: Any = "auto") -> OfflineReplayBuffer:
    """
    :param dataset: An ``OfflineReplayBuffer``, an SB3 ``ReplayBuffer`` (:meth:`OfflineReplayBuffer.from_sb3`), or
        Minari id(s) / dataset(s) to load into one
    :param device: Device of a buffer that has to be loaded
    :return: The buffer
    """
    if isinstance(dataset, OfflineReplayBuffer):
        return dataset
    if isinstance(dataset, ReplayBuffer):
        return OfflineReplayBuffer.from_sb3(dataset, device=device)
    return OfflineReplayBuffer.from_minari(dataset, device=device)


class OfflineAlgorithm(OnlineFineTuning):
    """
    Mixin that trains an SB3 off-policy algorithm purely from an :class:`OfflineReplayBuffer`.

    Put it first in the bases: ``class OfflineTD3(OfflineAlgorithm, TD3)``. ``learn(total_timesteps)``
    then does ``total_timesteps`` gradient steps; ``num_timesteps`` counts gradient steps, and the
    callbacks (evaluation, checkpoints, progress bar, early stopping) and the logger see one step
    per gradient step. The environment only provides the spaces and serves for evaluation: it is
    never stepped during ``learn()``. ``log_interval`` is in gradient steps.

    What every offline algorithm shares lives here: the loop of gradient steps in :meth:`learn` (an algorithm
    implements :meth:`_gradient_step` and logs it with :meth:`record_update`), the statistics and the divergence
    guard (:class:`~sb3_rlad.common.update_monitor.UpdateMonitor`), the soft target updates, the fused optimizers
    and the compiled update; fine-tuning online is :class:`~sb3_rlad.common.finetuning.OnlineFineTuning`'s. A layer
    above passes its terms into the update (``update_terms``, :class:`~sb3_rlad.common.update_terms.UpdateTerms`);
    here there are none, and the update is the algorithm's own.

    :param policy: The policy model to use (MlpPolicy, ...)
    :param env: The environment (or its id) of the dataset; default: the dataset's own env
    :param dataset: The data: an ``OfflineReplayBuffer`` or Minari id(s). Only a model being loaded may lack one.
    :param max_abs_q: Training stops with a :class:`DivergenceError` when a Q-value exceeds this in magnitude
    :param divergence_check_interval: Gradient steps between two divergence checks (each is one host sync);
        the error names the first bad step, and ``save()`` always checks first
    :param fused_optimizers: Run the optimizers' updates as PyTorch's fused kernels (Adam: the same update,
        2.5x faster on CPU, equal to the loop implementation within float rounding); False keeps SB3's
        default implementation, bit for bit
    :param compile_update: Run the algorithm's update function compiled with ``torch.compile`` (for the
        algorithms with ``compilable = True``): the same function as the eager step, equal to it within float
        rounding; ``"auto"`` (default) compiles for a ``learn()`` call of at least :data:`COMPILE_MIN_STEPS`
        gradient steps, where the compile time pays for itself, and steps eagerly otherwise (or when the
        optimizers are not plain Adam, or with gSDE). The first compiled step compiles (about a minute on a
        CPU, seconds once inductor's cache holds the graph: ``TORCHINDUCTOR_CACHE_DIR``, by default
        ``/tmp/torchinductor_<user>``); on a GPU the graph runs as CUDA graphs (``mode="reduce-overhead"``)
    :param kwargs: The host algorithm's other arguments (interaction settings such as ``learning_starts``
        or ``train_freq`` are refused: there is no interaction)
    """

    # Whether _update(data, noise, terms, update flags..., optimizers) can run compiled (compile_update)
    compilable: ClassVar[bool] = False

    # Set by the host algorithm's _setup_model() (SAC, TD3, TQC, CrossQ)
    critic: Any
    critic_target: Any
    batch_norm_stats: list[th.Tensor]
    batch_norm_stats_target: list[th.Tensor]

    def __init__(
        self,
        policy: Any,
        env: GymEnv | str | None = None,
        *,
        dataset: DatasetLike | None = None,
        max_abs_q: float = 1e6,
        divergence_check_interval: int = 100,
        fused_optimizers: bool = True,
        compile_update: CompileSetting = "auto",
        **kwargs: Any,
    ):
        _check_host_arguments(kwargs)
        if compile_update not in (True, False, "auto"):
            raise ValueError(f"compile_update must be True, False or 'auto', got {compile_update!r}")
        if compile_update is True and not self.compilable:
            raise ValueError(f"{type(self).__name__} has no compiled update: compile_update must be False or 'auto'")
        self.compile_update = compile_update
        self.finetune_start = None
        self.update_terms: UpdateTerms | None = None
        self.max_abs_q = max_abs_q
        self.divergence_check_interval = divergence_check_interval
        self.fused_optimizers = fused_optimizers
        init_setup_model = kwargs.pop("_init_setup_model", True)
        online_only = [key for key in ONLINE_ONLY_KWARGS if key in kwargs]
        if online_only:
            raise ValueError(f"{type(self).__name__} trains offline: {', '.join(online_only)} cannot be set")
        buffer = None if dataset is None else as_offline_buffer(dataset, kwargs.get("device", "auto"))
        if buffer is not None:
            env = buffer.env_for(env)
        elif init_setup_model:
            raise ValueError(f"{type(self).__name__} needs dataset= (an OfflineReplayBuffer or a Minari dataset id)")
        # Set up below, once the dataset is the replay buffer: SB3's _setup_model() only builds one when there is none.
        kwargs["_init_setup_model"] = False
        super().__init__(
            policy,
            env,  # type: ignore[arg-type]
            # learn() runs its own loop of gradient steps; finetune() sets SB3's interaction settings
            learning_starts=0,
            train_freq=1,
            gradient_steps=0,
            buffer_size=1,
            **kwargs,
        )
        if buffer is not None:
            self.set_dataset(buffer)
        if init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        self._target_updaters = self._make_target_updaters()
        if self.fused_optimizers:
            self._fuse_optimizers()
        self._reset_update_statistics()
        self._functional_adams = self._update_adams()
        self._adam_tensors: Any = None
        self._compiled_update: Any = None
        if self.compile_update is True:
            self._use_compiled_update(True)

    # The compiled update

    def _compile_blocker(self) -> str | None:
        """:return: Why the update cannot run compiled, or None if it can"""
        if not self.compilable:
            return f"{type(self).__name__} has no compiled update"
        if getattr(self, "use_sde", False):
            return "compile_update=True does not support gSDE (use_sde=True)"
        reasons = [reason for reason in map(unsupported_reason, self._optimizers()) if reason is not None]
        return f"the optimizers must be plain Adam, but {reasons[0]}" if reasons else None

    def _use_compiled_update(self, compiled: bool) -> None:
        """Switch between the eager and the compiled update (compiling it the first time)."""
        if not compiled:
            self._compiled_update = None
            return
        blocker = self._compile_blocker()
        if blocker is not None:
            raise ValueError(blocker)
        if self._compiled_update is None:
            self._compiled_update = CompiledStep(self._update, self.device)

    def _compile_for(self, n_updates: int) -> None:
        """With ``compile_update="auto"``: compile the update for a call of at least :data:`COMPILE_MIN_STEPS` updates."""
        if self.compile_update == "auto":
            self._use_compiled_update(n_updates >= COMPILE_MIN_STEPS and self._compile_blocker() is None)

    def _update(self, *args: Any) -> tuple[dict[str, th.Tensor], th.Tensor | None]:
        """The algorithm's whole update of one batch, as a function of tensors (compilable algorithms)."""
        raise NotImplementedError

    def _update_adams(self) -> Any:
        """
        :return: The optimizers :meth:`_update` steps, by name: a NamedTuple of their
            :class:`~sb3_rlad.common.fast_step.FunctionalAdam` (:func:`~sb3_rlad.common.fast_step.functional`; None
            for one that is off), built once with the model
        """
        return ()

    def _step_optimizers(self) -> Any:
        """
        :return: What :meth:`_update` steps its optimizers with, the NamedTuple of :meth:`_update_adams`: their
            :class:`FunctionalAdam` in the eager step, their :class:`AdamTensors` in the compiled one (taken once per
            ``train()`` call, with the learning rates of its schedule)
        """
        if self._compiled_update is None:
            return self._functional_adams
        if self._adam_tensors is None:
            adams = self._functional_adams
            self._adam_tensors = adams._make(None if adam is None else adam.tensors() for adam in adams)
        return self._adam_tensors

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
        buffer = self.replay_buffer.dataset if isinstance(self.replay_buffer, MixedReplayBuffer) else self.replay_buffer
        if not isinstance(buffer, OfflineReplayBuffer):
            raise ValueError(f"This {type(self).__name__} has no dataset: pass dataset= to load() or call set_dataset()")
        return buffer

    @property
    def observation_transforms(self) -> DatasetTransforms:
        """:return: The dataset's transforms, which :meth:`predict` applies to the environment's observations"""
        return DatasetTransforms.from_dict(getattr(self, "dataset_transforms", None) or {})

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        SB3's ``predict()`` on the environment's own observations: the dataset's observation standardization, part
        of the saved model, is applied first, so the loaded model acts on ``gym.make(env_id)`` as it does on the
        dataset's env. The action is in the environment's units.

        :param observation: The environment's observation(s)
        :param state: The last hidden states (recurrent policies)
        :param episode_start: The episode starts (recurrent policies)
        :param deterministic: Return the deterministic action
        :return: The action(s) and the next hidden state
        """
        if isinstance(observation, np.ndarray | list):
            observation = self.observation_transforms.normalize_obs(np.asarray(observation))
        return self.policy.predict(observation, state, episode_start, deterministic)

    # The training loop

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate(self._optimizers())
        self._adam_tensors = None  # taken again, with this call's learning rates, at the first compiled step
        for _ in range(gradient_steps):
            self._gradient_step(self._sample_batch(batch_size))

    def _sample_batch(self, batch_size: int) -> ReplayBufferSamples:
        """:return: One batch of the replay buffer: the dataset's, with the online transitions when fine-tuning"""
        buffer = self.replay_buffer if isinstance(self.replay_buffer, MixedReplayBuffer) else self.dataset
        return buffer.sample(batch_size)

    def _gradient_step(self, data: ReplayBufferSamples) -> None:
        """One update of the algorithm on a batch, logged with :meth:`record_update`."""
        raise NotImplementedError

    def _optimizers(self) -> list[th.optim.Optimizer]:
        """:return: The optimizers whose learning rate follows the schedule: actor, critic, entropy coefficient"""
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        ent_coef_optimizer = getattr(self, "ent_coef_optimizer", None)
        return optimizers if ent_coef_optimizer is None else [*optimizers, ent_coef_optimizer]

    def _fuse_optimizers(self) -> None:
        """Switch the optimizers that have a fused implementation to it, before their first step."""
        for optimizer in self._optimizers():
            if "fused" in optimizer.defaults:
                for group in optimizer.param_groups:
                    group["fused"], group["foreach"] = True, False

    def _make_target_updaters(self) -> list[TargetUpdater]:
        """:return: The soft updates of the target networks (by default the critic's, as in the SAC family)"""
        return [TargetUpdater(self.critic, self.critic_target, self.batch_norm_stats, self.batch_norm_stats_target)]

    def update_targets(self) -> None:
        """Soft-update every target network with ``tau``."""
        for updater in self._target_updaters:
            updater.update(self.tau)

    # Logging and the divergence guard, without a host sync per update

    def _reset_update_statistics(self) -> None:
        self._monitor = UpdateMonitor(self.device, self.max_abs_q, type(self).__name__)

    def record_update(self, losses: dict[str, th.Tensor], q_values: th.Tensor | None) -> None:
        """
        Accumulate one update's statistics (logged at the next ``dump_logs()``) and watch for divergence
        (:class:`~sb3_rlad.common.update_monitor.UpdateMonitor`, no host sync). Called once per gradient step, after
        ``_n_updates`` counts it. A loss that only some updates have (a delayed actor update) is averaged over those.

        :param losses: 0-d loss tensors by name (``critic_loss``, ``actor_loss``, ...), logged as ``train/<name>``, and
            the statistics of the update's terms by their full logger key
        :param q_values: The critic's Q-values of the batch's (s, a), logged as ``train/abs_q_max`` (the batch's
            largest ``|Q|``, which must stay below ``max_abs_q``) and ``train/mean_q``; None for an algorithm
            without a critic (BC)
        """
        self._monitor.record(self._n_updates, losses, q_values)
        if self._n_updates % self.divergence_check_interval == 0:
            self.check_divergence()

    def update_statistics(self) -> dict[str, float]:
        """:return: The mean of each statistic over the updates recorded since the last ``dump_logs()`` (one host sync)"""
        return self._monitor.means()

    def check_divergence(self) -> None:
        """Raise a :class:`~sb3_rlad.common.update_monitor.DivergenceError` naming the update and the quantity if
        training diverged."""
        self._monitor.check()

    def dump_logs(self) -> None:
        """
        Write the logs: the update's statistics, and SB3's keys, where offline the speed is
        ``time/gradient_steps_per_second`` (SB3's ``time/fps`` counts environment steps, which the offline phase has
        none of; fine-tuning logs it as SB3 does).
        """
        for name, mean in self.update_statistics().items():
            self.logger.record(name if "/" in name else f"train/{name}", mean)
        self._monitor.clear()
        if isinstance(self.replay_buffer, MixedReplayBuffer):
            super().dump_logs()
            return
        time_elapsed = max((time.time_ns() - self.start_time) / 1e9, sys.float_info.epsilon)
        steps_per_second = (self.num_timesteps - self._num_timesteps_at_start) / time_elapsed
        self.logger.record("time/gradient_steps_per_second", round(steps_per_second, 1))
        self.logger.record("time/time_elapsed", int(time_elapsed), exclude="tensorboard")
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(step=self.num_timesteps)

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "_target_updaters",
            "_compiled_update",
            "_functional_adams",
            "_adam_tensors",
            "_monitor",
            "update_terms",
        ]

    def save(self, path: Any, exclude: Any = None, include: Any = None) -> None:
        """
        Save the SB3 zip, after checking that training has not diverged. A file path is written atomically (an
        interrupted save leaves the file that was there); as in SB3, a name without an ending gets ``.zip``.

        :param path: Path of the zip, or a file object
        :param exclude: Names of parameters to leave out, as in SB3
        :param include: Names of parameters to add, as in SB3
        """
        self.check_divergence()
        setattr(self, LITERALS_KEY, literal_objects(self))
        if not isinstance(path, str | os.PathLike):
            super().save(path, exclude, include)
            return
        path = Path(path)
        with atomic_path(path if path.suffix else Path(f"{path}.zip")) as partial:
            super().save(partial, exclude, include)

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
        # SB3 users write learn(1e5): a float of whole value is taken, as SB3 takes it
        if not (is_finite_number(total_timesteps) and total_timesteps >= 0 and float(total_timesteps).is_integer()):
            raise ValueError(
                f"learn(): total_timesteps must be a whole number of gradient steps >= 0, got {total_timesteps!r}"
            )
        total_timesteps = int(total_timesteps)
        if isinstance(self.replay_buffer, MixedReplayBuffer):
            raise ValueError(
                f"This {type(self).__name__} is being fine-tuned: continue with finetune(), or call set_dataset() to "
                "train offline again (its online transitions are then dropped)"
            )
        self._compile_for(total_timesteps)
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        callback.on_training_start(locals(), globals())
        while self.num_timesteps < total_timesteps:
            self.train(gradient_steps=1, batch_size=self.batch_size)
            self.num_timesteps += 1
            callback.update_locals(locals())
            continue_training = callback.on_step()
            self._update_current_progress_remaining(self.num_timesteps, total_timesteps)
            if log_interval is not None and self.num_timesteps % log_interval == 0:
                self.dump_logs()
            if not continue_training:
                break
        callback.on_training_end()
        self.check_divergence()
        return self

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfOfflineAlgorithm],
        path: Any,
        env: GymEnv | None = None,
        device: Any = "auto",
        *,
        dataset: DatasetLike | None = None,
        trusted: bool = False,
        custom_objects: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> SelfOfflineAlgorithm:
        """
        Load a model saved with ``save()``; SB3's ``load()`` plus the dataset to continue training on.

        By default nothing in the zip is unpickled: the objects SB3 pickles (spaces, policy class, schedule) are
        rebuilt from the literal description ``save()`` writes beside them (:mod:`sb3_rlad.common.safe_load`),
        and a zip holding any other pickled object is refused with an :class:`UnsafeModelFileError`. Trusted or
        not, a zip beyond the size limits, without an entry SB3 needs or with weights that do not load
        weights-only or do not fit the policy is refused with a :class:`ModelFileError`
        (:func:`~sb3_rlad.common.safe_load.check_model_zip`).

        :param path: The zip file
        :param env: Environment to evaluate (and check spaces) with; default: the dataset's env, if a dataset is given
        :param device: Device of the model
        :param dataset: Dataset to continue training on (optional for prediction and evaluation)
        :param trusted: Let SB3 unpickle the zip's objects, which runs any code they hold (only for files you
            trust, or zips from SB3 itself or older sb3-rlad versions)
        :param custom_objects: Objects that replace the zip's, as in SB3
        :param kwargs: Passed to SB3's ``load()``
        :return: The model
        """
        buffer = None if dataset is None else as_offline_buffer(dataset, device)
        if buffer is not None:
            env = buffer.env_for(env)
        check_model_zip(path)
        check_saved_algorithm(cls, path)
        if not trusted:
            custom_objects = {**safe_custom_objects(cls, path), **(custom_objects or {})}
            _accept_env_observation_space(custom_objects, env)
        try:
            model = super().load(path, env=env, device=device, custom_objects=custom_objects, **kwargs)
        # What SB3 raises on weights that do not fit the model: a KeyError after its own ValueError naming the missing
        # ones, a RuntimeError listing the tensors of another shape (on several lines, joined here)
        except (KeyError, RuntimeError) as error:
            cause = error.__context__ if isinstance(error, KeyError) and error.__context__ is not None else error
            raise ModelFileError(f"{path} cannot be loaded by {cls.__name__}: {' '.join(str(cause).split())}") from error
        if buffer is not None:
            model.set_dataset(buffer)
        return model


def _accept_env_observation_space(objects: dict[str, Any], env: GymEnv | None) -> None:
    """
    Let a zip whose observation space is the standardized one (sb3-rlad before its models standardized
    observations themselves) load with the environment's own space of the same shape.
    """
    saved = objects.get("observation_space")
    env_space = None if env is None else env.observation_space
    if isinstance(saved, spaces.Box) and isinstance(env_space, spaces.Box) and saved.shape == env_space.shape:
        objects["observation_space"] = env_space


def _check_host_arguments(kwargs: dict[str, Any]) -> None:
    """Refuse host arguments that SB3 takes but that cannot train: each named with the value given."""
    if kwargs.get("batch_size") is not None:
        check_sizes(batch_size=kwargs["batch_size"])
    net_arch = (kwargs.get("policy_kwargs") or {}).get("net_arch")
    for network, widths in (net_arch if isinstance(net_arch, dict) else {None: net_arch}).items():
        if widths is not None:
            check_sizes(**{"policy_kwargs net_arch" + ("" if network is None else f"[{network!r}]"): widths})
    for name in ("gamma", "tau"):
        if name in kwargs and not is_share(kwargs[name]):
            raise ValueError(f"{name} must be a number in [0, 1], got {kwargs[name]!r}")
    if "ent_coef" in kwargs:
        check_ent_coef(kwargs["ent_coef"])
