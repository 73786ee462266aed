"""
The terms that a layer above an algorithm passes into its update: per-sample weights of the Bellman errors and a
penalty of the bootstrapped values at the pairs the target bootstraps from, and the actor loss built from the
algorithm's per-sample objective. An update given no terms (None) is the algorithm's own.
"""

from typing import Protocol

import torch as th

from sb3_rlad.common.losses import weighted_mean


class UpdateTerms(Protocol):
    """What an update asks of the terms passed into it, once per batch, in this order."""

    #: The 0-d statistics of the last batch by their logger key, which the update returns with its losses
    statistics: dict[str, th.Tensor]

    def bootstrap(self, next_observations: th.Tensor, next_actions: th.Tensor) -> tuple[th.Tensor | None, th.Tensor | None]:
        """
        :param next_observations: s' of the batch
        :param next_actions: a', the actions the target bootstraps from
        :return: Detached per-sample weights of the Bellman errors and penalties subtracted from the bootstrapped
            values, each of shape (batch, 1) or None for a term that is off
        """
        ...

    def actor_loss(
        self,
        objective: th.Tensor,
        q_values: th.Tensor,
        observations: th.Tensor,
        actions_pi: th.Tensor,
        weights: th.Tensor | None,
    ) -> th.Tensor:
        """
        :param objective: The algorithm's per-sample actor loss, shape (batch, 1)
        :param q_values: The Q-values in it, shape (batch, 1)
        :param observations: s of the batch
        :param actions_pi: The policy's actions the objective evaluates (reparametrized)
        :param weights: The weights :meth:`bootstrap` gave this batch
        :return: The actor loss
        """
        ...


def target_terms(
    terms: UpdateTerms | None, next_observations: th.Tensor, next_actions: th.Tensor
) -> tuple[th.Tensor | None, th.Tensor | None]:
    """:return: ``terms.bootstrap(...)``; without terms no weights and no penalty"""
    return (None, None) if terms is None else terms.bootstrap(next_observations, next_actions)


def actor_loss(
    terms: UpdateTerms | None,
    objective: th.Tensor,
    q_values: th.Tensor,
    observations: th.Tensor,
    actions_pi: th.Tensor,
    weights: th.Tensor | None,
) -> th.Tensor:
    """:return: ``terms.actor_loss(...)``; without terms the algorithm's own, ``mean_b objective_b``"""
    if terms is None:
        return weighted_mean(objective, None)
    return terms.actor_loss(objective, q_values, observations, actions_pi, weights)


def with_statistics(losses: dict[str, th.Tensor], terms: UpdateTerms | None) -> dict[str, th.Tensor]:
    """:return: The update's losses, and the statistics of its terms if it has some"""
    return losses if terms is None else {**losses, **terms.statistics}
