"""Behaviour cloning on the offline loop: a deterministic (MSE) or a Gaussian (maximum-likelihood) policy."""

from typing import Any, ClassVar, NamedTuple, TypeVar

import torch as th
from gymnasium import spaces
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import ReplayBufferSamples, Schedule

from sb3_rlad.bc.policies import ActorPolicy, DeterministicActor, DeterministicPolicy, GaussianActor, GaussianPolicy
from sb3_rlad.common.fast_step import FunctionalAdam, StepOptimizer, descend
from sb3_rlad.common.losses import weighted_mean
from sb3_rlad.common.offline import DatasetLike, OfflineAlgorithm
from sb3_rlad.common.target_update import TargetUpdater

SelfBC = TypeVar("SelfBC", bound="BC")
SelfGaussianBC = TypeVar("SelfGaussianBC", bound="GaussianBC")


class BCOptimizers(NamedTuple):
    """
    What a behaviour-cloning update steps its optimizer with (see :func:`~sb3_rlad.common.fast_step.descend`).

    :param actor: The actor's
    """

    actor: StepOptimizer


class _OffPolicyHost(OffPolicyAlgorithm):
    """
    SB3's off-policy base class as the host of the offline mixin: a continuous-action algorithm without gSDE,
    with ``_init_setup_model``. Its arguments end the list the zoo config reads (there is no ``**kwargs``).

    :param policy: The policy model to use
    :param env: The environment
    :param learning_rate: Learning rate (a constant or a schedule of the remaining progress)
    :param batch_size: Minibatch size of each gradient step
    :param policy_kwargs: Arguments of the policy
    :param tensorboard_log: TensorBoard log folder (None: no logging)
    :param verbose: Verbosity level
    :param device: PyTorch device
    :param seed: Seed of the random generators
    :param learning_starts: The offline loop's value (0)
    :param train_freq: The offline loop's value (1)
    :param gradient_steps: The offline loop's value (0: it runs the gradient step itself)
    :param buffer_size: The offline loop's value (the dataset is the buffer)
    :param _init_setup_model: Whether to build the networks at construction
    """

    def __init__(
        self,
        policy: str | type[BasePolicy],
        env: Any,
        learning_rate: float | Schedule,
        batch_size: int,
        *,
        policy_kwargs: dict[str, Any] | None = None,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        device: th.device | str = "auto",
        seed: int | None = None,
        learning_starts: int,
        train_freq: int,
        gradient_steps: int,
        buffer_size: int,
        _init_setup_model: bool = True,
    ):
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            policy_kwargs=policy_kwargs,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=(spaces.Box,),
        )
        if _init_setup_model:
            self._setup_model()


class BC(OfflineAlgorithm, _OffPolicyHost):
    """
    Behaviour cloning, the deterministic (MSE) variant: an actor-only policy with TD3's tanh-MLP actor,
    regressed on the dataset's actions, ``mean_b mean_j (pi(s_b)_j - a_bj)^2``, one Adam step per gradient step.
    No critic is built. ``predict()``, save/load, callbacks, logging and evaluation are those of every
    offline algorithm here. :class:`GaussianBC` is the maximum-likelihood variant.

    Defaults follow the BC baseline of TD3+BC (Fujimoto & Gu 2021, https://arxiv.org/abs/2106.06860) and
    CORL (Tarasov et al. 2022): Adam learning rate 3e-4, batch 256, 256x256 MLP. This is TD3+BC with alpha=0.

    :param policy: The policy model to use (MlpPolicy, ...)
    :param env: The environment (or its id); default: the dataset's own env (spaces and evaluation only)
    :param dataset: An ``OfflineReplayBuffer`` or Minari dataset id(s)
    :param learning_rate: Adam learning rate (a constant or a schedule of the remaining progress)
    :param batch_size: Minibatch size of each gradient step
    :param policy_kwargs: Arguments of the policy (``net_arch`` default ``[256, 256]``, ...)
    :param kwargs: The offline algorithm's other arguments (seed, device, verbose, tensorboard_log, ...)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": DeterministicPolicy}
    compilable = True
    finetune_blocker: ClassVar[str | None] = (
        "behaviour cloning has no reward or critic to improve with online data (fine-tune IQL or TD3BC)"
    )
    policy: ActorPolicy
    actor: DeterministicActor | GaussianActor

    def __init__(
        self,
        policy: str | type[ActorPolicy],
        env: Any = None,
        *,
        dataset: DatasetLike | None = None,
        learning_rate: float | Schedule = 3e-4,
        batch_size: int = 256,
        policy_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ):
        super().__init__(
            policy,
            env,
            dataset=dataset,
            learning_rate=learning_rate,
            batch_size=batch_size,
            policy_kwargs=policy_kwargs,
            **kwargs,
        )

    def _setup_model(self) -> None:
        super()._setup_model()
        self._create_aliases()

    def _create_aliases(self) -> None:
        self.actor = self.policy.actor

    def _gradient_step(self, data: ReplayBufferSamples) -> None:
        self._n_updates += 1
        update = self._update if self._compiled_update is None else self._compiled_update
        losses, q_values = update(data, self._step_optimizers())
        self.update_targets()
        self.record_update(losses, q_values)

    def _update(self, data: ReplayBufferSamples, optimizers: BCOptimizers) -> tuple[dict[str, th.Tensor], None]:
        """
        One actor update on the cloning loss ``mean_b l(s_b, a_b)``.

        :param data: The batch
        :param optimizers: What the update steps the actor's optimizer with
        :return: The detached loss, and no Q-values (behaviour cloning has no critic)
        """
        actor_loss = self._cloning_loss(data, None)
        descend(actor_loss, optimizers.actor)
        return {"actor_loss": actor_loss.detach()}, None

    def _cloning_loss(self, data: ReplayBufferSamples, weights: th.Tensor | None) -> th.Tensor:
        """
        :param data: The batch
        :param weights: Detached per-sample weights, shape (batch, 1), or None (plain behaviour cloning)
        :return: ``mean_b[w_b l(s_b, a_b)]``, ``l`` the actor's per-sample ``cloning_loss`` (squared error or
            negative log-likelihood)
        """
        return weighted_mean(self.actor.cloning_loss(data.observations, data.actions), weights)

    def _update_adams(self) -> BCOptimizers:
        return BCOptimizers(FunctionalAdam(self.policy.actor.optimizer))

    # Called while the model is set up, before the aliases exist
    def _optimizers(self) -> list[th.optim.Optimizer]:
        return [self.policy.actor.optimizer]

    def _make_target_updaters(self) -> list[TargetUpdater]:
        return []

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "actor"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "actor.optimizer"], []

    def learn(
        self: SelfBC,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "BC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfBC:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)


class GaussianBC(BC):
    """
    Behaviour cloning, the Gaussian variant: the policy ``N(tanh(mu(s)), diag(std^2))`` of IQL (a learned
    state-independent log std, see :class:`~sb3_rlad.bc.policies.GaussianActor`) fitted by maximum likelihood,
    ``mean_b -log pi(a_b|s_b)``. ``predict(deterministic=True)`` gives the mean ``tanh(mu(s))``. It is
    IQL's policy extraction with every advantage weight 1.

    Defaults as :class:`BC` (Adam 3e-4, batch 256, 256x256 MLP, constant learning rate) and IQL's policy
    (log std initialised at 0 and clamped to [-5, 2]: ``policy_kwargs`` ``log_std_init``, ``log_std_min``,
    ``log_std_max``).

    :param policy: The policy model to use (MlpPolicy, ...)
    :param env: The environment (or its id); default: the dataset's own env (spaces and evaluation only)
    :param dataset: An ``OfflineReplayBuffer`` or Minari dataset id(s)
    :param learning_rate: Adam learning rate (a constant or a schedule of the remaining progress)
    :param batch_size: Minibatch size of each gradient step
    :param policy_kwargs: Arguments of the policy (``net_arch`` default ``[256, 256]``, log std settings)
    :param kwargs: The offline algorithm's other arguments (seed, device, verbose, tensorboard_log, ...)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": GaussianPolicy}
    policy: GaussianPolicy
    actor: GaussianActor

    def learn(
        self: SelfGaussianBC,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "GaussianBC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfGaussianBC:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
