"""Implicit Q-Learning (Kostrikov et al. 2021) on the offline loop."""

import math
from typing import Any, ClassVar, Literal, NamedTuple, TypeVar

import torch as th
from stable_baselines3.common.policies import BasePolicy, ContinuousCritic
from stable_baselines3.common.type_aliases import ReplayBufferSamples, Schedule

from sb3_rlad.bc.bc import GaussianBC
from sb3_rlad.common.fast_step import FunctionalAdam, StepOptimizer, descend
from sb3_rlad.common.losses import weighted_ensemble_mse
from sb3_rlad.common.offline import DatasetLike
from sb3_rlad.common.target_update import TargetUpdater
from sb3_rlad.iql.policies import IQLPolicy, ValueNetwork

SelfIQL = TypeVar("SelfIQL", bound="IQL")


class IQLOptimizers(NamedTuple):
    """
    What an IQL update steps its optimizers with (see :func:`~sb3_rlad.common.fast_step.descend`), in the order of
    its steps.

    :param value: The value network's
    :param actor: The actor's
    :param critic: The critic's
    """

    value: StepOptimizer
    actor: StepOptimizer
    critic: StepOptimizer


ActorLRSchedule = Literal["cosine", "constant"]


def expectile_loss(diff: th.Tensor, expectile: float) -> th.Tensor:
    """
    Asymmetric squared loss of expectile regression, ``mean |expectile - 1(diff < 0)| diff^2``; minimized
    over V with ``diff = Q - V``, V is the ``expectile``-expectile of Q (0.5: the mean, towards 1: the maximum).

    :param diff: Residuals ``target - prediction``
    :param expectile: The expectile, in (0, 1)
    :return: The loss
    """
    weight = th.where(diff < 0, 1 - expectile, expectile)
    return (weight * diff**2).mean()


def cosine_decay(progress_remaining: float) -> float:
    """
    :param progress_remaining: 1 at the start of training, 0 at the end (SB3's convention)
    :return: The factor ``(1 + cos(pi * progress)) / 2`` of the cosine learning-rate decay: 1, then down to 0
    """
    return 0.5 * (1 + math.cos(math.pi * (1 - progress_remaining)))


class IQL(GaussianBC):
    """
    Implicit Q-Learning: "Offline Reinforcement Learning with Implicit Q-Learning" (Kostrikov, Nair &
    Levine 2021, https://arxiv.org/abs/2110.06169).

    Each gradient step, in the order of the authors' code (github.com/ikostrikov/implicit_q_learning):

    1. V(s) by expectile regression on the target critics, ``expectile_loss(min_j Q'_j(s, a) - V(s), expectile)``;
    2. the policy by advantage-weighted regression on the dataset's actions with the updated V,
       ``mean_b[min(exp(beta (min_j Q'_j(s_b, a_b) - V(s_b))), max_weight) * -log pi(a_b|s_b)]``
       (:class:`GaussianBC`'s loss weighted: ``beta=0`` is Gaussian behaviour cloning);
    3. the critics on ``sum_j mean_b (Q_j(s_b, a_b) - r_b - gamma (1 - d_b) V(s'_b))^2`` with the updated V;
    4. the Polyak update of the target critics with ``tau``.

    No action outside the dataset is ever evaluated. The policy (:class:`~sb3_rlad.iql.policies.IQLPolicy`)
    is a Gaussian with the tanh mean as its deterministic action and a learned state-independent log std
    in [-5, 2], as in the authors' code. The actor's learning rate decays along a cosine from ``learning_rate``
    to 0 over the ``learn()`` call (the authors' ``opt_decay_schedule="cosine"``); V's and Q's stay constant.

    Reward scaling (the paper's D4RL MuJoCo setting: rewards times 1000 / (max - min episode return)) is a
    dataset transform: load the dataset with ``OfflineReplayBuffer.from_minari(id, reward_scale="return_range")``
    (``dataset_kwargs`` of ``zoo_configs/iql.yml``). Observations are left raw, as in the authors' code
    (``normalize_observations=True`` standardizes them, as CORL does).

    Defaults are the paper's for MuJoCo: expectile 0.7, beta (inverse temperature) 3.0, weights clipped at 100,
    Adam learning rate 3e-4 for every network, batch 256, 256x256 MLPs, gamma 0.99, tau 0.005.

    :param policy: The policy model to use (MlpPolicy, ...)
    :param env: The environment (or its id); default: the dataset's own env (spaces and evaluation only)
    :param dataset: An ``OfflineReplayBuffer`` (reward scaling: see above) or Minari dataset id(s)
    :param learning_rate: Adam learning rate of every network (a constant or a schedule of the remaining progress;
        the actor's is multiplied by the cosine decay)
    :param batch_size: Minibatch size of each gradient step
    :param tau: Soft update coefficient of the target critics
    :param gamma: Discount factor
    :param expectile: The expectile of V's regression, in (0, 1) (0.5: V is the mean of Q, towards 1: its maximum)
    :param beta: Inverse temperature of the advantage weights (0: behaviour cloning)
    :param max_weight: Upper bound of the advantage weights
    :param actor_lr_schedule: ``"cosine"`` (the actor's learning rate decays to 0 over training) or ``"constant"``
    :param policy_kwargs: Arguments of the policy (``net_arch`` default ``[256, 256]``, log std settings, n_critics)
    :param kwargs: The offline algorithm's other arguments (seed, device, verbose, tensorboard_log,
        max_abs_q, ...)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": IQLPolicy}
    # IQL's online fine-tuning continues with its own losses, as in its paper
    finetune_blocker = None
    policy: IQLPolicy
    critic: ContinuousCritic
    critic_target: ContinuousCritic
    value: ValueNetwork

    def __init__(
        self,
        policy: str | type[IQLPolicy],
        env: Any = None,
        *,
        dataset: DatasetLike | None = None,
        learning_rate: float | Schedule = 3e-4,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        expectile: float = 0.7,
        beta: float = 3.0,
        max_weight: float = 100.0,
        actor_lr_schedule: ActorLRSchedule = "cosine",
        policy_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ):
        if not 0 < expectile < 1:
            raise ValueError(f"expectile must be in (0, 1), got {expectile}")
        if beta < 0 or max_weight <= 0:
            raise ValueError(f"beta must be >= 0 and max_weight > 0, got beta={beta}, max_weight={max_weight}")
        if actor_lr_schedule not in ("cosine", "constant"):
            raise ValueError(f"actor_lr_schedule must be 'cosine' or 'constant', got {actor_lr_schedule!r}")
        self.expectile = expectile
        self.beta = beta
        self.max_weight = max_weight
        self.actor_lr_schedule = actor_lr_schedule
        super().__init__(
            policy,
            env,
            dataset=dataset,
            learning_rate=learning_rate,
            batch_size=batch_size,
            policy_kwargs=policy_kwargs,
            **kwargs,
        )
        # After the host: it leaves them at SB3's defaults (behaviour cloning has no critic to discount or track)
        self.tau = tau
        self.gamma = gamma

    def _create_aliases(self) -> None:
        super()._create_aliases()
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target
        self.value = self.policy.value

    def _update(  # type: ignore[override]
        self,
        data: ReplayBufferSamples,
        optimizers: IQLOptimizers,
    ) -> tuple[dict[str, th.Tensor], th.Tensor]:
        """
        The value, actor and critic updates of one batch, in the order of the authors' code.

        :param data: The batch
        :param optimizers: What the update steps its optimizers with
        :return: The detached losses and the critic's Q-values of the batch, shape (batch, n_critics)
        """
        observations, actions = data.observations, data.actions
        with th.no_grad():
            q_values, _ = th.min(th.cat(self.critic_target(observations, actions), dim=1), dim=1, keepdim=True)

        value_loss = expectile_loss(q_values - self.value(observations), self.expectile)
        descend(value_loss, optimizers.value)

        with th.no_grad():
            values, next_values = self.value(th.cat([observations, data.next_observations])).chunk(2)
            advantage_weights = th.exp(self.beta * (q_values - values)).clamp(max=self.max_weight)
            target_q_values = data.rewards + (1 - data.dones) * self.gamma * next_values
        actor_loss = self._cloning_loss(data, advantage_weights)
        descend(actor_loss, optimizers.actor)

        current_q_values = self.critic(observations, actions)
        critic_loss = weighted_ensemble_mse(current_q_values, target_q_values, None)
        descend(critic_loss, optimizers.critic)
        losses = {"value_loss": value_loss, "actor_loss": actor_loss, "critic_loss": critic_loss}
        return {name: loss.detach() for name, loss in losses.items()}, th.cat(current_q_values, dim=1).detach()

    def _update_adams(self) -> IQLOptimizers:  # type: ignore[override]
        return IQLOptimizers(
            FunctionalAdam(self.policy.value.optimizer),
            FunctionalAdam(self.policy.actor.optimizer),
            FunctionalAdam(self.policy.critic.optimizer),
        )

    def _own_learning_rates(self) -> dict[th.optim.Optimizer, float]:
        """With the cosine schedule, the actor's learning rate is ``learning_rate`` times the cosine decay."""
        if self.actor_lr_schedule != "cosine":
            return {}
        progress_remaining = self._current_progress_remaining
        actor_lr = self.lr_schedule(progress_remaining) * cosine_decay(progress_remaining)
        self.logger.record("train/actor_learning_rate", actor_lr)
        return {self.actor.optimizer: actor_lr}

    # Called while the model is set up, before the aliases exist
    def _optimizers(self) -> list[th.optim.Optimizer]:
        return [self.policy.actor.optimizer, self.policy.critic.optimizer, self.policy.value.optimizer]

    def _make_target_updaters(self) -> list[TargetUpdater]:
        return [TargetUpdater(self.policy.critic, self.policy.critic_target)]

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "critic", "critic_target", "value"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "actor.optimizer", "critic.optimizer", "value.optimizer"], []

    def learn(
        self: SelfIQL,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "IQL",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfIQL:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
