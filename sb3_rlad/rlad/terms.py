"""The RLAD terms of one update: the detector's score as loss weights, a target penalty and an actor penalty."""

from typing import Any

import torch as th

from sb3_rlad.common.losses import weighted_mean
from sb3_rlad.rlad.weights import weight_statistics

# Lower bound on the batch mean |Q| that divides the actor objective under an actor penalty
MIN_Q_SCALE = 1e-3


class RLADTerms:
    """
    The :class:`~sb3_rlad.common.update_terms.UpdateTerms` of an RLAD model, which it passes into its host's update:
    they read the model's detector and settings at each batch, so that a refit detector or a decayed penalty acts
    from the next update on.

    :param model: The RLAD model (a :class:`~sb3_rlad.rlad.RLADMixin`, which holds these terms)
    """

    def __init__(self, model: Any):
        self.model = model
        self.statistics: dict[str, th.Tensor] = {}

    def bootstrap(self, next_observations: th.Tensor, next_actions: th.Tensor) -> tuple[th.Tensor | None, th.Tensor | None]:
        """
        Score the pairs the target bootstraps from once, for the loss weights and the target penalty.

        :param next_observations: s' of the batch
        :param next_actions: a', the actions the target bootstraps from
        :return: Detached weights w(s', a') and target penalties ``beta clip(z(s', a'), 0, c)``, each of shape
            (batch, 1), or None for a term that is off
        """
        model = self.model
        self.statistics = {}
        if not (model.weights_losses or model.target_penalty > 0):
            return None, None
        assert model.detector is not None, "train() needs a fitted detector: call learn() or fit_detector() first"
        scores = model.detector.score(next_observations, next_actions)
        weights = penalty = None
        statistics = {"score_mean": scores.mean()}
        if model.weights_losses:
            weights = model._weighting(scores)
            statistics.update(weight_statistics(weights))
            weights = weights.unsqueeze(1)
        if model.target_penalty > 0:
            strength = model.target_penalty * model.penalty_scale
            penalty = strength * model.standardized_scores(scores).clamp(0.0, model.target_penalty_clip)
            if model._row_penalty_scales is not None:
                penalty = penalty * model._row_penalty_scales
            statistics["penalty_target"] = penalty.mean()
            penalty = penalty.unsqueeze(1)
        self.statistics = {f"rlad/{name}": value for name, value in statistics.items()}
        return weights, penalty

    def actor_weights(
        self, bootstrap_weights: th.Tensor | None, observations: th.Tensor, actions_pi: th.Tensor
    ) -> th.Tensor | None:
        """
        :param bootstrap_weights: The critic's weights w(s', a') of this batch
        :param observations: s of the batch
        :param actions_pi: a~ ~ pi(s), the actions the actor loss evaluates
        :return: Detached actor-loss weights of shape (batch, 1) per ``actor_weighting``, or None
        """
        model = self.model
        if not model.weights_losses or model.actor_weighting == "none":
            return None
        if model.actor_weighting == "next":
            return bootstrap_weights
        return model.sample_weights(observations, actions_pi.detach()).unsqueeze(1)

    def actor_loss(
        self,
        objective: th.Tensor,
        q_values: th.Tensor,
        observations: th.Tensor,
        actions_pi: th.Tensor,
        weights: th.Tensor | None,
    ) -> th.Tensor:
        """
        The actor loss from the host's per-sample objective: ``mean_b[w_b objective_b]``, and with an actor penalty
        ``mean_b[w_b objective_b] / mean_b |Q_b| + lambda mean_b z(s_b, a~_b)``; when fine-tuning scales the penalties
        down on the batch's online rows (``finetune(online_penalty_scale=c)``), the penalty's mean is weighted by each
        row's share (1 on the dataset's rows, c on the online ones), so that lambda keeps its meaning per fully
        penalized row.

        :param objective: The host's per-sample actor loss (e.g. SAC's ``alpha log pi(a~|s) - min_j Q_j(s, a~)``),
            shape (batch, 1)
        :param q_values: The Q-values in it, shape (batch, 1): their detached batch mean ``|Q|`` scales the objective
        :param observations: s of the batch
        :param actions_pi: a~ ~ pi(s), reparametrized: the penalty's gradient flows into them
        :param weights: The critic's weights w(s', a') of this batch, or None
        :return: The actor loss
        """
        model = self.model
        loss = weighted_mean(objective, self.actor_weights(weights, observations, actions_pi))
        if model.actor_penalty == 0:
            return loss
        assert model.detector is not None, "train() needs a fitted detector: call learn() or fit_detector() first"
        q_scale = q_values.detach().abs().mean().clamp_min(MIN_Q_SCALE)
        rows = model._penalized_rows
        if rows == 0:
            return loss / q_scale
        z = model.standardized_scores(model.detector.differentiable_score(observations[:rows], actions_pi[:rows]))
        terms = z if model.actor_penalty_floor is None else z.clamp_min(model.actor_penalty_floor)
        scales = None if rows is not None else model._row_penalty_scales
        penalty = terms.mean() if scales is None else (scales * terms).sum() / scales.sum()
        self.statistics = {**self.statistics, "rlad/penalty_actor_z": z.detach().mean(), "rlad/actor_q_scale": q_scale}
        return loss / q_scale + model.actor_penalty * model.penalty_scale * penalty
