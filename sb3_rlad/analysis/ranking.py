"""
Does a critic know which action is better? Its policy's greedy action against the dataset's, next to ``Q*``.

On the dataset's states the actor climbs the advantage its critic gives its own greedy action over the
logged one, ``A(s) = Q(s, pi(s)) - Q(s, a)``. The same difference under the ``Q*`` proxy, ``A*(s)``, says
whether that move is an improvement. A critic whose ``A`` agrees with ``A*`` in sign and rank steers the
actor; one whose rank correlation with ``A*`` is near zero moves the actor away from the data's actions in
directions that are noise.
"""

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from sb3_rlad.analysis.qvalues import QFunction, StateActionSet, scale_actions

RANKING_COLUMNS = [
    "n",
    "mean_action_gap",
    "mean_advantage",
    "mean_advantage_star",
    "frac_preferred",
    "frac_preferred_star",
    "frac_same_sign",
    "rank_correlation",
]


def action_ranking_table(
    q_functions: Mapping[str, QFunction], q_star: QFunction, sets: Sequence[StateActionSet]
) -> pd.DataFrame:
    """
    Per model and set: how the model's critic and the ``Q*`` proxy rank the model's greedy action against the
    dataset's action.

    :param q_functions: The models by label (actor-critic models: their policies give the greedy actions)
    :param q_star: The ``Q*`` proxy
    :param sets: Dataset pairs (all of D, the steps before terminations, ...)
    :return: Indexed by (model, set), in order of appearance: ``n``; ``mean_action_gap``, the mean
        ``|pi(s) - a|`` in actions rescaled to [-1, 1]; the means of ``A`` and ``A*``; the fractions of states
        where each prefers the greedy action (``> 0``), where the two have the same sign, and the Spearman rank
        correlation of ``A`` and ``A*``
    """
    rows = []
    for pairs in sets:
        q_star_data = q_star(pairs.observations, pairs.actions)
        for label, q_function in q_functions.items():
            greedy = q_function.policy_actions(pairs.observations)
            advantage = q_function(pairs.observations, greedy) - q_function(pairs.observations, pairs.actions)
            advantage_star = q_star(pairs.observations, greedy) - q_star_data
            action_space = q_function.model.action_space
            gap = np.abs(scale_actions(greedy, action_space) - scale_actions(pairs.actions, action_space))  # type: ignore[arg-type]
            rows.append(
                {
                    "model": label,
                    "set": pairs.name,
                    "n": len(pairs),
                    "mean_action_gap": gap.mean(),
                    "mean_advantage": advantage.mean(),
                    "mean_advantage_star": advantage_star.mean(),
                    "frac_preferred": (advantage > 0).mean(),
                    "frac_preferred_star": (advantage_star > 0).mean(),
                    "frac_same_sign": (np.sign(advantage) == np.sign(advantage_star)).mean(),
                    "rank_correlation": pd.Series(advantage).rank().corr(pd.Series(advantage_star).rank()),
                }
            )
    return pd.DataFrame(rows).set_index(["model", "set"])[RANKING_COLUMNS]
