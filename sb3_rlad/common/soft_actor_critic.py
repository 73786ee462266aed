"""The soft actor-critic update (SAC, TQC) on the offline loop, written once for the eager and the compiled step."""

from typing import Any, NamedTuple

import torch as th
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from sb3_rlad.common.distributions import actor_log_prob
from sb3_rlad.common.entropy import current_ent_coef, ent_coef_step
from sb3_rlad.common.fast_step import FunctionalAdam, StepOptimizer, descend, functional
from sb3_rlad.common.losses import weighted_ensemble_mse
from sb3_rlad.common.offline import OfflineAlgorithm
from sb3_rlad.common.update_terms import UpdateTerms, actor_loss, target_terms, with_statistics


class SoftActorCriticOptimizers(NamedTuple):
    """
    What a soft actor-critic update steps its optimizers with (see :func:`~sb3_rlad.common.fast_step.descend`).

    :param actor: The actor's
    :param critic: The critic's
    :param ent_coef: The entropy coefficient's; None when the coefficient is fixed
    """

    actor: StepOptimizer
    critic: StepOptimizer
    ent_coef: StepOptimizer | None


class UpdateNoise(NamedTuple):
    """
    The random numbers of one soft actor-critic update, drawn before it: a compiled update takes them from outside
    its graph, in the eager step's order, so that both use the same numbers.

    :param actions: The standard normal draws of the policy's actions at s, shape (batch, action_dim)
    :param next_actions: The same at s'
    :param critic: The draws of a host's own critic loss (CQL's sampled actions), in the order it uses them
    """

    actions: th.Tensor
    next_actions: th.Tensor
    critic: tuple[th.Tensor, ...] = ()


class SoftActorCritic(OfflineAlgorithm):
    """
    Mixin of the soft actor-critic hosts trained offline (SAC, TQC): the one update of the family, in
    :meth:`_update` (SB3's ``SAC.train()`` order: the entropy coefficient, the critic, then the actor), with the
    hooks a host or a subclass changes: the target (:meth:`_target_q_values`), the critic loss
    (:meth:`_critic_loss`), the actor loss (:meth:`_actor_loss`) and the Q-values it reports
    (:meth:`_q_statistics`). ``compile_update`` runs that same function compiled: the three updates as one graph
    (``torch.autograd.grad`` and Adam written with ``_foreach`` ops on the optimizers' own state), about 1.5-2x
    faster on CPU. The update's random numbers are drawn before it, once, for both (:meth:`_draw_noise`, in SB3's
    order). Overridden hooks must be traceable (no optimizer steps or Python state inside them).
    ``target_update_interval`` counts gradient steps over the whole run.

    Put it first in the bases: ``class OfflineSAC(SoftActorCritic, SAC)``.
    """

    compilable = True

    # Set by the host's _setup_model()
    actor: Any
    ent_coef_optimizer: th.optim.Adam | None
    log_ent_coef: th.Tensor | None
    ent_coef_tensor: th.Tensor
    target_entropy: Any
    target_update_interval: int
    gamma: float

    def _update_adams(self) -> SoftActorCriticOptimizers:
        return SoftActorCriticOptimizers(
            FunctionalAdam(self.actor.optimizer), FunctionalAdam(self.critic.optimizer), functional(self.ent_coef_optimizer)
        )

    def _gradient_step(self, data: ReplayBufferSamples) -> None:
        losses, q_values = self._run_update(data)
        if self._n_updates % self.target_update_interval == 0:
            self.update_targets()
        self._n_updates += 1
        self.record_update(losses, q_values)

    def _run_update(self, data: ReplayBufferSamples) -> tuple[dict[str, th.Tensor], th.Tensor]:
        """:return: :meth:`_update` of the batch, eager or compiled, with the random numbers drawn before it"""
        if self.use_sde:
            self.actor.reset_noise()
        update = self._update if self._compiled_update is None else self._compiled_update
        return update(data, self._draw_noise(data), self.update_terms, self._step_optimizers())

    def _draw_noise(self, data: ReplayBufferSamples) -> UpdateNoise:
        """:return: The random numbers of :meth:`_update`, in the order SB3's update draws them (a gSDE actor, which
        holds its own noise, leaves the policy's unused)"""
        return UpdateNoise(th.empty_like(data.actions).normal_(), th.empty_like(data.actions).normal_())

    def _update(
        self,
        data: ReplayBufferSamples,
        noise: UpdateNoise,
        terms: UpdateTerms | None,
        optimizers: SoftActorCriticOptimizers,
    ) -> tuple[dict[str, th.Tensor], th.Tensor]:
        """
        The entropy-coefficient, critic and actor updates of one batch (SB3's ``SAC.train()`` order).

        :param data: The batch
        :param noise: The update's random numbers (:meth:`_draw_noise`)
        :param terms: The terms a layer above adds (weights, penalties), or None: the algorithm's own update
        :param optimizers: What the update steps its optimizers with
        :return: The detached losses and the critic's Q-values of the batch, shape (batch, n_critics)
        """
        actions_pi, log_prob = actor_log_prob(self.actor, data.observations, noise.actions)
        ent_coef = current_ent_coef(self)
        losses = ent_coef_step(self, log_prob, optimizers.ent_coef)

        with th.no_grad():
            next_actions, next_log_prob = actor_log_prob(self.actor, data.next_observations, noise.next_actions)
            weights, target_penalty = target_terms(terms, data.next_observations, next_actions)
            target_q_values = self._target_q_values(data, next_actions, next_log_prob, ent_coef, target_penalty)

        current_q_values = self.critic(data.observations, data.actions)
        critic_loss, critic_logs = self._critic_loss(data, current_q_values, target_q_values, weights, noise.critic)
        descend(critic_loss, optimizers.critic)
        loss = self._actor_loss(data, actions_pi, log_prob, ent_coef, terms, weights)
        descend(loss, optimizers.actor)
        losses.update(critic_loss=critic_loss.detach(), actor_loss=loss.detach(), ent_coef=ent_coef.mean())
        losses.update({name: value.detach() for name, value in critic_logs.items()})
        return with_statistics(losses, terms), self._q_statistics(current_q_values).detach()

    def _q_statistics(self, current_q_values: Any) -> th.Tensor:
        """
        :param current_q_values: The critic's output at the batch's (s, a)
        :return: The Q-values the logs and the divergence guard watch: every critic's, shape (batch, n_critics)
        """
        return th.cat(current_q_values, dim=1)

    def _target_q_values(
        self,
        data: ReplayBufferSamples,
        next_actions: th.Tensor,
        next_log_prob: th.Tensor,
        ent_coef: th.Tensor,
        target_penalty: th.Tensor | None,
    ) -> th.Tensor:
        """
        :param data: The batch
        :param next_actions: a' ~ pi(s'), shape (batch, action_dim)
        :param next_log_prob: ``log pi(a'|s')``, shape (batch, 1)
        :param ent_coef: The entropy coefficient of this update
        :param target_penalty: A penalty of the bootstrapped values of shape (batch, 1), or None
        :return: The soft Bellman target ``r + gamma (1 - d) (min_j Qtarget_j(s', a') - alpha log pi(a'|s') - penalty)``
        """
        next_q_values, _ = th.min(th.cat(self.critic_target(data.next_observations, next_actions), dim=1), dim=1, keepdim=True)
        next_q_values = next_q_values - ent_coef * next_log_prob
        if target_penalty is not None:
            next_q_values = next_q_values - target_penalty
        return data.rewards + (1 - data.dones) * self.gamma * next_q_values

    def _critic_loss(
        self,
        data: ReplayBufferSamples,
        current_q_values: Any,
        target_q_values: th.Tensor,
        weights: th.Tensor | None,
        noise: tuple[th.Tensor, ...],
    ) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        """
        :param data: The batch
        :param current_q_values: The critic's output at the batch's (s, a): SAC's, every critic's Q(s, a), each of
            shape (batch, 1)
        :param target_q_values: The Bellman targets, shape (batch, 1)
        :param weights: Per-sample weights of the squared errors, or None
        :param noise: The random numbers of a host's own critic loss (``UpdateNoise.critic``; SAC's has none)
        :return: The critic loss ``1/2 sum_j mean_b[w_b (Q_j(s_b, a_b) - y_b)^2]`` and extra statistics to log (none)
        """
        critic_loss = 0.5 * weighted_ensemble_mse(current_q_values, target_q_values, weights)
        return critic_loss, {}

    def _actor_loss(
        self,
        data: ReplayBufferSamples,
        actions_pi: th.Tensor,
        log_prob: th.Tensor,
        ent_coef: th.Tensor,
        terms: UpdateTerms | None,
        weights: th.Tensor | None,
    ) -> th.Tensor:
        """
        :param data: The batch
        :param actions_pi: a~ ~ pi(s), reparametrized, shape (batch, action_dim)
        :param log_prob: log pi(a~|s), shape (batch, 1)
        :param ent_coef: The entropy coefficient of this update
        :param terms: The update's terms, or None
        :param weights: The per-sample weights of the critic loss, or None
        :return: The actor loss on ``alpha log pi(a~_b|s_b) - min_j Q_j(s_b, a~_b)`` (with the terms',
            :func:`~sb3_rlad.common.update_terms.actor_loss`)
        """
        min_qf_pi, _ = th.min(th.cat(self.critic(data.observations, actions_pi), dim=1), dim=1, keepdim=True)
        return actor_loss(terms, ent_coef * log_prob - min_qf_pi, min_qf_pi, data.observations, actions_pi, weights)
