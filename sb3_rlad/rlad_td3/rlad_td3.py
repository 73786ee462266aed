from typing import Any, ClassVar, TypeVar

import torch as th
from stable_baselines3 import TD3
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.td3.policies import CnnPolicy, MlpPolicy, MultiInputPolicy

from sb3_rlad.common.rlad import RLADAlgorithm, frozen, weighted_ensemble_mse
from sb3_rlad.common.target_update import TargetUpdater

SelfRLADTD3 = TypeVar("SelfRLADTD3", bound="RLADTD3")


class RLADTD3(RLADAlgorithm, TD3):
    """
    Twin Delayed DDPG (TD3) trained offline with anomaly-detection weights (RLAD).

    Paper: "Mitigating overestimation in offline reinforcement learning with anomaly detection" (RLAD);
    TD3: https://arxiv.org/abs/1802.09477. Every gradient step takes the smoothed target action
    a' = clip(pi_target(s') + clip(noise), -1, 1) of TD3's target, scores (s', a') with the detector and
    weights the critic loss ``sum_j mean_b[w_b (Q_j(s_b, a_b) - y_b)^2]``; every ``policy_delay`` steps
    the actor loss ``-mean_b[w_b Q_1(s_b, pi(s_b))]`` is weighted too (``actor_weighting="current"``
    scores (s, pi(s)) instead), and the target networks are updated exactly as in SB3's TD3. With
    ``weight_fn="none"`` it is SB3's TD3 trained offline, parameter for parameter.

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
    :param actor_weighting: Actor-loss weights: ``"next"`` (the critic's), ``"current"`` (w(s, pi(s))) or ``"none"``
    :param max_abs_q: Bound on |Q| beyond which training stops with a ``DivergenceError``
    :param divergence_check_interval: Gradient steps between two divergence checks
    :param kwargs: TD3's arguments (learning_rate, batch_size, tau, gamma, policy_delay, target_policy_noise,
        target_noise_clip, policy_kwargs, seed, device, verbose, tensorboard_log, ...)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }

    def _make_target_updaters(self) -> list[TargetUpdater]:
        return [
            TargetUpdater(self.critic, self.critic_target, self.critic_batch_norm_stats, self.critic_batch_norm_stats_target),
            TargetUpdater(self.actor, self.actor_target, self.actor_batch_norm_stats, self.actor_batch_norm_stats_target),
        ]

    def _gradient_step(self, data: ReplayBufferSamples) -> None:
        # TD3 counts the update first: the delayed updates happen when the count is a multiple of policy_delay.
        self._n_updates += 1
        with th.no_grad():
            # Target policy smoothing: the action the target bootstraps from, and the one the detector scores
            noise = data.actions.clone().data.normal_(0, self.target_policy_noise)
            noise = noise.clamp(-self.target_noise_clip, self.target_noise_clip)
            next_actions = (self.actor_target(data.next_observations) + noise).clamp(-1, 1)
            weights, target_penalty = self.bootstrap_terms(data.next_observations, next_actions)
            next_q_values, _ = th.min(
                th.cat(self.critic_target(data.next_observations, next_actions), dim=1), dim=1, keepdim=True
            )
            if target_penalty is not None:
                next_q_values = next_q_values - target_penalty
            target_q_values = data.rewards + (1 - data.dones) * self.gamma * next_q_values

        current_q_values = self.critic(data.observations, data.actions)
        critic_loss = weighted_ensemble_mse(current_q_values, target_q_values, weights)
        self.critic.optimizer.zero_grad()
        critic_loss.backward()
        self.critic.optimizer.step()

        losses = {"critic_loss": critic_loss}
        if self._n_updates % self.policy_delay == 0:
            losses["actor_loss"] = self._actor_step(data, weights)
            self.update_targets()
        self.record_update(losses, th.cat(current_q_values, dim=1))

    def _actor_step(self, data: ReplayBufferSamples, weights: th.Tensor | None) -> th.Tensor:
        """
        The delayed actor update on ``-mean_b[w_b Q_1(s_b, pi(s_b))]`` of the batch (with the actor penalty if
        any: SPOT's ``-mean_b Q_1 / mean_b |Q_1| + lambda mean_b z``); return its loss.
        """
        observations = data.observations
        actions_pi = self.actor(observations)
        with frozen(self.critic):
            q1_pi = self.critic.q1_forward(observations, actions_pi)
            actor_loss = self.actor_objective(-q1_pi, q1_pi, observations, actions_pi, weights)
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
        self.actor.optimizer.step()
        return actor_loss

    def learn(
        self: SelfRLADTD3,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "RLADTD3",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfRLADTD3:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
