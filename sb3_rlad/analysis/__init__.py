"""Q-value analysis of trained models (paper sections 5.1, 5.2 and A.3): Q_difference on D and D_ood, t-SNE, Pendulum."""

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
    summary_markdown,
    summary_table,
    train_qstar,
)

__all__ = [
    "MCDropoutAutoencoder",
    "OODExtractor",
    "OODResult",
    "QFunction",
    "StateActionSet",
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
    "summary_markdown",
    "summary_table",
    "train_qstar",
    "tsne_table",
]
