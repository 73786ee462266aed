from typing import Any, ClassVar, TypeVar

import torch as th
from sb3_contrib import TQC
from sb3_contrib.tqc.policies import CnnPolicy, MlpPolicy, MultiInputPolicy
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from sb3_rlad.common.distributions import actor_log_prob
from sb3_rlad.common.entropy import update_ent_coef
from sb3_rlad.common.losses import frozen, weighted_mean
from sb3_rlad.rlad import RLADMixin

SelfRLADTQC = TypeVar("SelfRLADTQC", bound="RLADTQC")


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


class RLADTQC(RLADMixin, TQC):
    """
    Truncated Quantile Critics (TQC) trained offline with anomaly-detection weights (RLAD).

    Paper: "Mitigating overestimation in offline reinforcement learning with anomaly detection" (RLAD);
    TQC: https://arxiv.org/abs/2005.04269. Every gradient step draws a' ~ pi(s') for the truncated
    quantile target, scores (s', a') with the detector and weights each sample's quantile Huber loss:
    ``mean_b[w_b mean_{n,k,j} rho(z_j(s', a') - theta_{n,k}(s_b, a_b))]``; the actor loss
    ``mean_b[w_b (alpha log pi(a~_b|s_b) - mean_{n,k} theta_{n,k}(s_b, a~_b))]`` is weighted too. The
    entropy coefficient and the target network are updated exactly as in sb3-contrib's TQC. With
    ``weight_fn="none"`` it is sb3-contrib's TQC trained offline, parameter for parameter.

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, ...)
    :param env: The environment (or its id); default: the dataset's own env (spaces and evaluation only)
    :param dataset: An ``OfflineReplayBuffer`` or Minari dataset id(s)
    :param detector: A detector name (fitted on the dataset at the start of ``learn()``), a fitted
        detector or the path of its ``.pt`` file
    :param detector_kwargs: Hyperparameters of a detector given by name
    :param detector_fit_kwargs: ``fit()`` arguments of a detector given by name
    :param weight_fn: ``"inverse"``, ``"sigmoid"``, ``"exp"``, ``"none"`` or a callable; None: the
        detector's paper choice (1/x for Deep SVDD, sigmoid(-x) for DAGMM)
    :param w_max: Upper bound on the weights (None: unbounded)
    :param calibration: Score calibration: ``"auto"`` (the detector's), ``"ratio"``, ``"zscore"``, ``"none"``
    :param actor_weighting: Actor-loss weights: ``"next"`` (the critic's), ``"current"`` (w(s, a~)) or ``"none"``
    :param max_abs_q: Bound on ``|quantile|`` beyond which training stops with a ``DivergenceError``
    :param divergence_check_interval: Gradient steps between two divergence checks
    :param kwargs: TQC's arguments (learning_rate, batch_size, tau, gamma, ent_coef, target_update_interval,
        target_entropy, top_quantiles_to_drop_per_net, policy_kwargs, seed, device, verbose, tensorboard_log, ...)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }

    def _gradient_step(self, data: ReplayBufferSamples) -> None:
        if self.use_sde:
            self.actor.reset_noise()
        actions_pi, log_prob = actor_log_prob(self.actor, data.observations)
        ent_coef, losses = update_ent_coef(self, log_prob)

        with th.no_grad():
            next_actions, next_log_prob = actor_log_prob(self.actor, data.next_observations)
            # Sort the quantiles of all critics and drop the top ones to control overestimation.
            next_quantiles = self.critic_target(data.next_observations, next_actions)
            n_target_quantiles = self.critic.quantiles_total - self.top_quantiles_to_drop_per_net * self.critic.n_critics
            next_quantiles, _ = th.sort(next_quantiles.reshape(next_quantiles.shape[0], -1))
            target_quantiles = next_quantiles[:, :n_target_quantiles] - ent_coef * next_log_prob
            weights, target_penalty = self.bootstrap_terms(data.next_observations, next_actions)
            if target_penalty is not None:
                target_quantiles = target_quantiles - target_penalty
            target_quantiles = data.rewards + (1 - data.dones) * self.gamma * target_quantiles
            # (batch, 1, n_target_quantiles): broadcasts against every critic's quantiles
            target_quantiles.unsqueeze_(dim=1)

        current_quantiles = self.critic(data.observations, data.actions)
        critic_loss = weighted_mean(quantile_huber_losses(current_quantiles, target_quantiles), weights)
        self.critic.optimizer.zero_grad()
        critic_loss.backward()
        self.critic.optimizer.step()

        with frozen(self.critic):
            qf_pi = self.critic(data.observations, actions_pi).mean(dim=2).mean(dim=1, keepdim=True)
            actor_loss = self.actor_objective(ent_coef * log_prob - qf_pi, qf_pi, data.observations, actions_pi, weights)
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
        self.actor.optimizer.step()

        if self._n_updates % self.target_update_interval == 0:
            self.update_targets()
        self._n_updates += 1
        losses.update(critic_loss=critic_loss, actor_loss=actor_loss, ent_coef=ent_coef.mean())
        self.record_update(losses, current_quantiles)

    def learn(
        self: SelfRLADTQC,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "RLADTQC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfRLADTQC:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
