"""
Q-value analysis of trained models (paper sections 5.1, 5.2 and A.3): Q_difference on D and D_ood, t-SNE, Pendulum,
how a critic ranks its policy's actions against the data's, and fitted Q evaluation of the policies of finished runs.
The names are imported when first used, so that the command line answers ``--help`` without importing torch.
"""

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sb3_rlad.analysis.figures import pendulum_q_table, plot_pendulum_q, plot_tsne, plot_weight_q_difference, tsne_table
    from sb3_rlad.analysis.fqe_ranking import (
        RankingSummary,
        RunPolicy,
        evaluated_score,
        fqe_table,
        ranking_markdown,
        ranking_summary,
        run_folders,
        run_policies,
    )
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

# The module of each public name
_MODULES = {
    "sb3_rlad.analysis.figures": (
        "pendulum_q_table",
        "plot_pendulum_q",
        "plot_tsne",
        "plot_weight_q_difference",
        "tsne_table",
    ),
    "sb3_rlad.analysis.fqe_ranking": (
        "RankingSummary",
        "RunPolicy",
        "evaluated_score",
        "fqe_table",
        "ranking_markdown",
        "ranking_summary",
        "run_folders",
        "run_policies",
    ),
    "sb3_rlad.analysis.ood": ("MCDropoutAutoencoder", "OODExtractor", "OODResult", "extract_ood", "random_policy_pairs"),
    "sb3_rlad.analysis.qvalues": (
        "QFunction",
        "StateActionSet",
        "algorithm_class",
        "dataset_pairs",
        "load_model",
        "load_qstar",
        "q_difference_table",
        "steps_to_termination",
        "summary_markdown",
        "summary_table",
        "train_qstar",
    ),
    "sb3_rlad.analysis.ranking": ("action_ranking_table",),
}
_EXPORTS = {name: module for module, names in _MODULES.items() for name in names}

__all__ = [
    "MCDropoutAutoencoder",
    "OODExtractor",
    "OODResult",
    "QFunction",
    "RankingSummary",
    "RunPolicy",
    "StateActionSet",
    "action_ranking_table",
    "algorithm_class",
    "dataset_pairs",
    "evaluated_score",
    "extract_ood",
    "fqe_table",
    "load_model",
    "load_qstar",
    "pendulum_q_table",
    "plot_pendulum_q",
    "plot_tsne",
    "plot_weight_q_difference",
    "q_difference_table",
    "random_policy_pairs",
    "ranking_markdown",
    "ranking_summary",
    "run_folders",
    "run_policies",
    "steps_to_termination",
    "summary_markdown",
    "summary_table",
    "train_qstar",
    "tsne_table",
]


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'sb3_rlad.analysis' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value
    return value
