from typing import Any, ClassVar, TypeVar

import torch as th
from sb3_contrib import CrossQ
from sb3_contrib.crossq.policies import MlpPolicy
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from sb3_rlad.common.batch_renorm import make_branch_free, set_renorm_training
from sb3_rlad.common.distributions import actor_log_prob
from sb3_rlad.common.entropy import current_ent_coef, ent_coef_step
from sb3_rlad.common.fast_step import FunctionalAdam, descend, functional
from sb3_rlad.common.losses import weighted_ensemble_mse
from sb3_rlad.common.offline import OfflineAlgorithm
from sb3_rlad.common.soft_actor_critic import SoftActorCriticOptimizers
from sb3_rlad.common.target_update import TargetUpdater
from sb3_rlad.common.update_terms import UpdateTerms, actor_loss, target_terms, with_statistics

SelfOfflineCrossQ = TypeVar("SelfOfflineCrossQ", bound="OfflineCrossQ")


class OfflineCrossQ(OfflineAlgorithm, CrossQ):
    """
    CrossQ (https://openreview.net/forum?id=PczQtTsTIX) trained purely offline: sb3-contrib's CrossQ update on
    batches of the dataset, parameter for parameter (with ``fused_optimizers=False``, bit for bit). CrossQ has no
    target network: (s, a) and (s', a') with a' ~ pi(s') go through the BatchRenorm critics in one joint forward
    pass; the actor and the entropy coefficient are updated every ``policy_delay`` steps. ``compile_update`` runs
    the same update compiled (two graphs: with and without the delayed updates); the policy's Gaussian noise is
    drawn before it, once, for both.

    :param policy: The policy model to use (MlpPolicy)
    :param env: The environment (or its id); default: the dataset's own env (spaces and evaluation only)
    :param dataset: An ``OfflineReplayBuffer`` or Minari dataset id(s)
    :param kwargs: CrossQ's arguments (learning_rate, batch_size, gamma, ent_coef, target_entropy, policy_delay,
        policy_kwargs, seed, device, verbose, tensorboard_log, ...) and ``OfflineAlgorithm``'s (max_abs_q,
        divergence_check_interval, fused_optimizers, compile_update)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}

    compilable = True

    def _setup_model(self) -> None:
        super()._setup_model()
        # sb3-contrib's BatchRenorm branches on its step count in Python, which one compiled graph cannot hold
        self._actor_renorms = make_branch_free(self.actor)
        self._critic_renorms = make_branch_free(self.critic)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_actor_renorms", "_critic_renorms"]

    def _make_target_updaters(self) -> list[TargetUpdater]:
        return []  # CrossQ has no target network

    def _update_adams(self) -> SoftActorCriticOptimizers:
        return SoftActorCriticOptimizers(
            FunctionalAdam(self.actor.optimizer), FunctionalAdam(self.critic.optimizer), functional(self.ent_coef_optimizer)
        )

    def _gradient_step(self, data: ReplayBufferSamples) -> None:
        # CrossQ counts the update first: the delayed updates happen when the count is a multiple of policy_delay.
        self._n_updates += 1
        update_actor = self._n_updates % self.policy_delay == 0
        if self.use_sde:
            self.actor.reset_noise()
        # The random numbers of the update, in sb3-contrib's order: at s', then (delayed updates) at s
        next_noise = th.empty_like(data.actions).normal_()
        actor_noise = th.empty_like(data.actions).normal_() if update_actor else None
        update = self._update if self._compiled_update is None else self._compiled_update
        losses, q_values = update(data, next_noise, actor_noise, self.update_terms, update_actor, self._step_optimizers())
        self.record_update(losses, q_values)

    def _update(
        self,
        data: ReplayBufferSamples,
        next_noise: th.Tensor,
        actor_noise: th.Tensor | None,
        terms: UpdateTerms | None,
        update_actor: bool,
        optimizers: SoftActorCriticOptimizers,
    ) -> tuple[dict[str, th.Tensor], th.Tensor]:
        """
        The critic update of one batch and, every ``policy_delay`` updates, the entropy coefficient's and the
        actor's (sb3-contrib's ``CrossQ.train()``).

        :param data: The batch
        :param next_noise: The standard normal draws of a' ~ pi(s'), drawn before the update
        :param actor_noise: The same of a~ ~ pi(s) (delayed updates only)
        :param terms: The terms a layer above adds (weights, penalties), or None: the algorithm's own update
        :param update_actor: Whether this update includes the delayed updates
        :param optimizers: What the update steps its optimizers with
        :return: The detached losses and the critic's Q-values of the batch, shape (n_critics, batch, 1)
        """
        # The coefficient of the whole update, before a delayed step changes it
        ent_coef = current_ent_coef(self)
        with th.no_grad():
            set_renorm_training(self._actor_renorms, False)
            next_actions, next_log_prob = actor_log_prob(self.actor, data.next_observations, next_noise)
            weights, target_penalty = target_terms(terms, data.next_observations, next_actions)

        # One joint pass of (s, a) and (s', a'): the BatchRenorm statistics are those of the mixture.
        set_renorm_training(self._critic_renorms, True)
        all_q_values = th.cat(
            self.critic(
                th.cat([data.observations, data.next_observations], dim=0), th.cat([data.actions, next_actions], dim=0)
            ),
            dim=1,
        )
        set_renorm_training(self._critic_renorms, False)
        current_q_values, next_q_values = th.split(all_q_values, data.observations.shape[0], dim=0)
        # (batch, n_critics) -> (n_critics, batch, 1)
        current_q_values = current_q_values.T[..., None]
        with th.no_grad():
            next_q_values, _ = th.min(next_q_values.detach(), dim=1, keepdim=True)
            next_q_values = next_q_values - ent_coef * next_log_prob
            if target_penalty is not None:
                next_q_values = next_q_values - target_penalty
            target_q_values = data.rewards + (1 - data.dones) * self.gamma * next_q_values

        critic_loss = 0.5 * weighted_ensemble_mse(current_q_values, target_q_values, weights)
        descend(critic_loss, optimizers.critic)
        losses = {"critic_loss": critic_loss.detach(), "ent_coef": ent_coef.mean()}
        if not update_actor:
            return with_statistics(losses, terms), current_q_values.detach()

        set_renorm_training(self._actor_renorms, True)
        actions_pi, log_prob = actor_log_prob(self.actor, data.observations, actor_noise)
        set_renorm_training(self._actor_renorms, False)
        losses.update(ent_coef_step(self, log_prob, optimizers.ent_coef))
        set_renorm_training(self._critic_renorms, False)
        min_qf_pi, _ = th.min(th.cat(self.critic(data.observations, actions_pi), dim=1), dim=1, keepdim=True)
        loss = actor_loss(terms, ent_coef * log_prob - min_qf_pi, min_qf_pi, data.observations, actions_pi, weights)
        descend(loss, optimizers.actor)
        losses["actor_loss"] = loss.detach()
        return with_statistics(losses, terms), current_q_values.detach()

    def learn(
        self: SelfOfflineCrossQ,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "CrossQ",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfOfflineCrossQ:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
