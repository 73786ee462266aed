from typing import Any, ClassVar, NamedTuple, TypeVar

import torch as th
from stable_baselines3 import TD3
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.td3.policies import CnnPolicy, MlpPolicy, MultiInputPolicy

from sb3_rlad.common.fast_step import FunctionalAdam, StepOptimizer, descend
from sb3_rlad.common.losses import weighted_ensemble_mse
from sb3_rlad.common.offline import OfflineAlgorithm
from sb3_rlad.common.policies import LayerNormTD3Policy
from sb3_rlad.common.target_update import TargetUpdater
from sb3_rlad.common.update_terms import UpdateTerms, actor_loss, target_terms, with_statistics

SelfOfflineTD3 = TypeVar("SelfOfflineTD3", bound="OfflineTD3")


class TD3Optimizers(NamedTuple):
    """
    What a TD3 update steps its optimizers with (see :func:`~sb3_rlad.common.fast_step.descend`).

    :param actor: The actor's
    :param critic: The critic's
    """

    actor: StepOptimizer
    critic: StepOptimizer


class OfflineTD3(OfflineAlgorithm, TD3):
    """
    Twin Delayed DDPG (https://arxiv.org/abs/1802.09477) trained purely offline: SB3's TD3 update on batches of
    the dataset, parameter for parameter (with ``fused_optimizers=False``, bit for bit).

    The update is written once, in :meth:`_update`, with the bootstrap value and the actor loss as hooks
    (:meth:`_next_value`, which ReBRAC changes, and :meth:`_actor_loss`, which TD3+BC and ReBRAC change);
    ``compile_update`` runs that same function compiled (two graphs: with and without the delayed actor update); the
    target policy noise is drawn before it, once, for both.

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, ..., LayerNormMlpPolicy: LayerNorm in the critics)
    :param env: The environment (or its id); default: the dataset's own env (spaces and evaluation only)
    :param dataset: An ``OfflineReplayBuffer`` or Minari dataset id(s)
    :param kwargs: TD3's arguments (learning_rate, batch_size, tau, gamma, policy_delay, target_policy_noise,
        target_noise_clip, policy_kwargs, seed, device, verbose, tensorboard_log, ...) and ``OfflineAlgorithm``'s
        (max_abs_q, divergence_check_interval, fused_optimizers, compile_update)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
        "LayerNormMlpPolicy": LayerNormTD3Policy,
    }

    compilable = True
    exploration_noise_std = 0.1

    def _update_adams(self) -> TD3Optimizers:
        return TD3Optimizers(FunctionalAdam(self.actor.optimizer), FunctionalAdam(self.critic.optimizer))

    def _make_target_updaters(self) -> list[TargetUpdater]:
        return [
            TargetUpdater(self.critic, self.critic_target, self.critic_batch_norm_stats, self.critic_batch_norm_stats_target),
            TargetUpdater(self.actor, self.actor_target, self.actor_batch_norm_stats, self.actor_batch_norm_stats_target),
        ]

    def _gradient_step(self, data: ReplayBufferSamples) -> None:
        # TD3 counts the update first: the delayed updates happen when the count is a multiple of policy_delay.
        self._n_updates += 1
        update_actor = self._n_updates % self.policy_delay == 0
        noise = data.actions.clone().normal_(0, self.target_policy_noise)
        update = self._update if self._compiled_update is None else self._compiled_update
        losses, q_values = update(data, noise, self.update_terms, update_actor, self._step_optimizers())
        if update_actor:
            self.update_targets()
        self.record_update(losses, q_values)

    def _update(
        self,
        data: ReplayBufferSamples,
        noise: th.Tensor,
        terms: UpdateTerms | None,
        update_actor: bool,
        optimizers: TD3Optimizers,
    ) -> tuple[dict[str, th.Tensor], th.Tensor]:
        """
        The critic update of one batch and, every ``policy_delay`` updates, the actor's (SB3's ``TD3.train()``).

        :param data: The batch
        :param noise: The target policy noise N(0, target_policy_noise) before clipping, drawn before the update
        :param terms: The terms a layer above adds (weights, penalties), or None: the algorithm's own update
        :param update_actor: Whether this update includes the delayed actor update
        :param optimizers: What the update steps its optimizers with
        :return: The detached losses and the critic's Q-values of the batch, shape (batch, n_critics)
        """
        with th.no_grad():
            # Target policy smoothing: the action the target bootstraps from
            noise = noise.clamp(-self.target_noise_clip, self.target_noise_clip)
            next_actions = (self.actor_target(data.next_observations) + noise).clamp(-1, 1)
            weights, target_penalty = target_terms(terms, data.next_observations, next_actions)
            next_q_values = self._next_value(data, next_actions)
            if target_penalty is not None:
                next_q_values = next_q_values - target_penalty
            target_q_values = data.rewards + (1 - data.dones) * self.gamma * next_q_values

        current_q_values = self.critic(data.observations, data.actions)
        critic_loss = weighted_ensemble_mse(current_q_values, target_q_values, weights)
        descend(critic_loss, optimizers.critic)
        losses = {"critic_loss": critic_loss.detach()}
        if update_actor:
            loss = self._actor_loss(data, terms, weights)
            descend(loss, optimizers.actor)
            losses["actor_loss"] = loss.detach()
        return with_statistics(losses, terms), th.cat(current_q_values, dim=1).detach()

    def _next_value(self, data: ReplayBufferSamples, next_actions: th.Tensor) -> th.Tensor:
        """
        :param data: The batch
        :param next_actions: The smoothed target actions a'
        :return: The value the target bootstraps from, ``min_j Q'_j(s', a')``, shape (batch, 1)
        """
        next_q_values, _ = th.min(th.cat(self.critic_target(data.next_observations, next_actions), dim=1), dim=1, keepdim=True)
        return next_q_values

    def _actor_loss(self, data: ReplayBufferSamples, terms: UpdateTerms | None, weights: th.Tensor | None) -> th.Tensor:
        """
        :param data: The batch
        :param terms: The update's terms, or None
        :param weights: The per-sample weights of the critic loss, or None
        :return: The actor loss on ``-Q_1(s_b, pi(s_b))`` (with the terms', :func:`~sb3_rlad.common.update_terms.actor_loss`)
        """
        actions_pi = self.actor(data.observations)
        q1_pi = self.critic.q1_forward(data.observations, actions_pi)
        return actor_loss(terms, -q1_pi, q1_pi, data.observations, actions_pi, weights)

    def learn(
        self: SelfOfflineTD3,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "TD3",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfOfflineTD3:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
