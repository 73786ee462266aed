from typing import Any, ClassVar, TypeVar

import torch as th
from sb3_contrib import TQC
from sb3_contrib.tqc.policies import CnnPolicy, MlpPolicy, MultiInputPolicy
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from sb3_rlad.common.losses import weighted_mean
from sb3_rlad.common.soft_actor_critic import SoftActorCritic
from sb3_rlad.common.update_terms import UpdateTerms, actor_loss

SelfOfflineTQC = TypeVar("SelfOfflineTQC", bound="OfflineTQC")


def quantile_huber_losses(current_quantiles: th.Tensor, target_quantiles: th.Tensor) -> th.Tensor:
    """
    sb3-contrib's ``quantile_huber_loss`` as TQC calls it (unit quantile midpoints, ``sum_over_quantiles=False``),
    before its final mean: one loss per (sample, critic, quantile, target quantile), so each sample can be weighted.

    :param current_quantiles: Shape (batch, n_critics, n_quantiles)
    :param target_quantiles: Shape (batch, 1, n_target_quantiles)
    :return: Shape (batch, n_critics, n_quantiles, n_target_quantiles); its mean is sb3-contrib's loss, bit for bit
    """
    n_quantiles = current_quantiles.shape[-1]
    cum_prob = (th.arange(n_quantiles, device=current_quantiles.device, dtype=th.float) + 0.5) / n_quantiles
    cum_prob = cum_prob.view(1, 1, -1, 1)
    pairwise_delta = target_quantiles.unsqueeze(-2) - current_quantiles.unsqueeze(-1)
    abs_pairwise_delta = th.abs(pairwise_delta)
    huber_loss = th.where(abs_pairwise_delta > 1, abs_pairwise_delta - 0.5, pairwise_delta**2 * 0.5)
    return th.abs(cum_prob - (pairwise_delta.detach() < 0).float()) * huber_loss


class OfflineTQC(SoftActorCritic, TQC):
    """
    Truncated Quantile Critics (https://arxiv.org/abs/2005.04269) trained purely offline: sb3-contrib's TQC update
    on batches of the dataset, parameter for parameter (with ``fused_optimizers=False``, bit for bit). The update
    is :class:`~sb3_rlad.common.soft_actor_critic.SoftActorCritic`'s with TQC's hooks: the truncated quantile
    target, the quantile Huber loss and the actor's mean quantile; ``compile_update`` compiles it.

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, ...)
    :param env: The environment (or its id); default: the dataset's own env (spaces and evaluation only)
    :param dataset: An ``OfflineReplayBuffer`` or Minari dataset id(s)
    :param kwargs: TQC's arguments (learning_rate, batch_size, tau, gamma, ent_coef, target_update_interval,
        target_entropy, top_quantiles_to_drop_per_net, policy_kwargs, seed, device, verbose, tensorboard_log, ...)
        and ``OfflineAlgorithm``'s (max_abs_q, divergence_check_interval, fused_optimizers, compile_update)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }

    def _target_q_values(
        self,
        data: ReplayBufferSamples,
        next_actions: th.Tensor,
        next_log_prob: th.Tensor,
        ent_coef: th.Tensor,
        target_penalty: th.Tensor | None,
    ) -> th.Tensor:
        """
        :return: The truncated quantile targets ``r + gamma (1 - d) (z_(j)(s', a') - alpha log pi(a'|s') - penalty)``
            of the smallest ``quantiles_total - top_quantiles_to_drop_per_net * n_critics`` target quantiles, shape
            (batch, 1, n_target_quantiles): they broadcast against every critic's quantiles
        """
        next_quantiles = self.critic_target(data.next_observations, next_actions)
        n_target_quantiles = self.critic.quantiles_total - self.top_quantiles_to_drop_per_net * self.critic.n_critics
        next_quantiles, _ = th.sort(next_quantiles.reshape(next_quantiles.shape[0], -1))
        target_quantiles = next_quantiles[:, :n_target_quantiles] - ent_coef * next_log_prob
        if target_penalty is not None:
            target_quantiles = target_quantiles - target_penalty
        target_quantiles = data.rewards + (1 - data.dones) * self.gamma * target_quantiles
        return target_quantiles.unsqueeze(dim=1)

    def _critic_loss(
        self,
        data: ReplayBufferSamples,
        current_q_values: th.Tensor,
        target_q_values: th.Tensor,
        weights: th.Tensor | None,
        noise: tuple[th.Tensor, ...] | None,
    ) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        """:return: Each sample's quantile Huber loss, averaged with the per-sample weights if any; no extra logs"""
        return weighted_mean(quantile_huber_losses(current_q_values, target_q_values), weights), {}

    def _actor_loss(
        self,
        data: ReplayBufferSamples,
        actions_pi: th.Tensor,
        log_prob: th.Tensor,
        ent_coef: th.Tensor,
        terms: UpdateTerms | None,
        weights: th.Tensor | None,
    ) -> th.Tensor:
        """:return: The actor loss on ``alpha log pi(a~_b|s_b) - mean_{n,k} theta_{n,k}(s_b, a~_b)``"""
        qf_pi = self.critic(data.observations, actions_pi).mean(dim=2).mean(dim=1, keepdim=True)
        return actor_loss(terms, ent_coef * log_prob - qf_pi, qf_pi, data.observations, actions_pi, weights)

    def _q_statistics(self, current_q_values: th.Tensor) -> th.Tensor:
        """:return: Every critic's quantiles, shape (batch, n_critics, n_quantiles)"""
        return current_q_values

    def learn(
        self: SelfOfflineTQC,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "TQC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfOfflineTQC:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
