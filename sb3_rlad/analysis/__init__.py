"""Q-value analysis of trained models (paper sections 5.1, 5.2 and A.3): Q_difference on D and D_ood, t-SNE, Pendulum,
and how a critic ranks its policy's actions against the data's."""

from sb3_rlad.analysis.figures import pendulum_q_table, plot_pendulum_q, plot_tsne, plot_weight_q_difference, tsne_table
from sb3_rlad.analysis.ood import MCDropoutAutoencoder, OODExtractor, OODResult, extract_ood, random_policy_pairs
from sb3_rlad.analysis.qvalues import (
    QFunction,
    StateActionSet,
    algorithm_class,
    dataset_pairs,
    load_model,
    load_qstar,
    q_difference_table,
    steps_to_termination,
    summary_markdown,
    summary_table,
    train_qstar,
)
from sb3_rlad.analysis.ranking import action_ranking_table

__all__ = [
    "MCDropoutAutoencoder",
    "OODExtractor",
    "OODResult",
    "QFunction",
    "StateActionSet",
    "action_ranking_table",
    "algorithm_class",
    "dataset_pairs",
    "extract_ood",
    "load_model",
    "load_qstar",
    "pendulum_q_table",
    "plot_pendulum_q",
    "plot_tsne",
    "plot_weight_q_difference",
    "q_difference_table",
    "random_policy_pairs",
    "steps_to_termination",
    "summary_markdown",
    "summary_table",
    "train_qstar",
    "tsne_table",
]
