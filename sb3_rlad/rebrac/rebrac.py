"""ReBRAC (Tarasov et al. 2023): TD3+BC with a LayerNorm critic, deeper networks, large batches and a critic penalty."""

from typing import Any, ClassVar, TypeVar, cast

import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import ReplayBufferSamples, Schedule

from sb3_rlad.common.offline import DatasetLike
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer, SamplesWithNextActions
from sb3_rlad.common.update_terms import UpdateTerms
from sb3_rlad.common.validation import is_finite_number
from sb3_rlad.rebrac.policies import ReBRACPolicy
from sb3_rlad.td3 import OfflineTD3

SelfReBRAC = TypeVar("SelfReBRAC", bound="ReBRAC")


class ReBRAC(OfflineTD3):
    """
    ReBRAC: "Revisiting the Minimalist Approach to Offline Reinforcement Learning" (Tarasov et al. 2023,
    https://arxiv.org/abs/2305.09836), TD3+BC with behaviour-cloning penalties on both the actor and the critic.

    TD3 trained offline (:class:`~sb3_rlad.td3.OfflineTD3`: twin critics, target policy smoothing, delayed actor and
    target updates), with

    - the actor loss ``mean_b[actor_beta ||pi(s_b) - a_b||^2 - lambda min_j Q_j(s_b, pi(s_b))]``,
      ``lambda = 1 / mean_b |min_j Q_j(s_b, pi(s_b))|`` (detached; 1 with ``normalize_q=False``);
    - the critic target ``y = r + gamma (1 - d) (min_j Q'_j(s', a') - critic_beta ||a' - a'_data||^2)``, a' the
      smoothed target action and a'_data the dataset's next action (the buffer's
      :attr:`~sb3_rlad.OfflineReplayBuffer.next_actions`);
    - LayerNorm in the critics' hidden layers (:class:`~sb3_rlad.rebrac.policies.ReBRACPolicy`).

    Both squared distances sum the action dimensions, as CORL's and d3rlpy's implementations do. Observations are
    standardized with the dataset's mean and std: a dataset given as Minari id(s) is loaded with
    ``normalize_observations=True`` (d3rlpy's ReBRAC reproduction uses its ``StandardObservationScaler``).

    Defaults: CORL's ReBRAC (``algorithms/offline/rebrac.py`` and the paper's hyperparameters): Adam learning rate
    1e-3 for actor and critic, batch 1024, three hidden layers of 256 for actor and critic, LayerNorm in the critic
    only, gamma 0.99, tau 0.005, policy_delay 2, target noise 0.2 clipped at 0.5, ``normalize_q=True``. The betas
    are set per dataset in the paper (``zoo_configs/rebrac.yml`` holds its D4RL MuJoCo values); the defaults are
    the median of those values, 0.01 and 0.01.

    :param policy: The policy model to use (``MlpPolicy``: :class:`~sb3_rlad.rebrac.policies.ReBRACPolicy`)
    :param env: The environment (or its id); default: the dataset's own env (spaces and evaluation only)
    :param dataset: An ``OfflineReplayBuffer`` (standardized observations: see above) or Minari dataset id(s)
    :param actor_beta: beta_1 >= 0 of the actor's behaviour-cloning penalty
    :param critic_beta: beta_2 >= 0 of the penalty inside the critic target
    :param normalize_q: Divide the actor's Q term by its batch mean ``|Q|``
    :param kwargs: TD3's other arguments (seed, device, verbose, tensorboard_log, ...) and ``OfflineAlgorithm``'s
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": ReBRACPolicy}
    finetune_blocker = "its critic penalty needs the dataset's next action of every transition"

    def __init__(
        self,
        policy: Any,
        env: Any = None,
        *,
        dataset: DatasetLike | None = None,
        actor_beta: float = 0.01,
        critic_beta: float = 0.01,
        normalize_q: bool = True,
        learning_rate: float | Schedule = 1e-3,
        batch_size: int = 1024,
        tau: float = 0.005,
        gamma: float = 0.99,
        policy_delay: int = 2,
        target_policy_noise: float = 0.2,
        target_noise_clip: float = 0.5,
        policy_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ):
        for name, value in (("actor_beta", actor_beta), ("critic_beta", critic_beta)):
            if not (is_finite_number(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0 (0 turns the penalty off), got {value!r}")
        if dataset is not None and not isinstance(dataset, OfflineReplayBuffer):
            dataset = OfflineReplayBuffer.from_minari(dataset, kwargs.get("device", "auto"), normalize_observations=True)
        self.actor_beta = float(actor_beta)
        self.critic_beta = float(critic_beta)
        self.normalize_q = normalize_q
        super().__init__(
            policy,
            env,
            dataset=dataset,
            learning_rate=learning_rate,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            policy_delay=policy_delay,
            target_policy_noise=target_policy_noise,
            target_noise_clip=target_noise_clip,
            policy_kwargs={"net_arch": [256, 256, 256]} if policy_kwargs is None else policy_kwargs,
            **kwargs,
        )

    def _sample_batch(self, batch_size: int) -> ReplayBufferSamples:
        return cast(ReplayBufferSamples, self.dataset.sample_with_next_actions(batch_size))

    def _next_value(self, data: ReplayBufferSamples, next_actions: th.Tensor) -> th.Tensor:
        """:return: TD3's ``min_j Q'_j(s', a')`` less ``critic_beta ||a' - a'_data||^2``, shape (batch, 1)"""
        value = super()._next_value(data, next_actions)
        if self.critic_beta == 0:
            return value
        data_next_actions = cast(SamplesWithNextActions, data).next_actions
        return value - self.critic_beta * (next_actions - data_next_actions).square().sum(dim=1, keepdim=True)

    def _actor_loss(self, data: ReplayBufferSamples, terms: UpdateTerms | None, weights: th.Tensor | None) -> th.Tensor:
        """:return: ReBRAC's actor loss on the batch (``terms`` is None: ReBRAC has none)"""
        actions_pi = self.actor(data.observations)
        q_pi = th.min(th.cat(self.critic(data.observations, actions_pi), dim=1), dim=1).values
        loss = -q_pi / q_pi.abs().mean().detach() if self.normalize_q else -q_pi
        if self.actor_beta > 0:
            loss = loss + self.actor_beta * (actions_pi - data.actions).square().sum(dim=1)
        return loss.mean()

    def learn(
        self: SelfReBRAC,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "ReBRAC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfReBRAC:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
