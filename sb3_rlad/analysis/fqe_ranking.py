"""
Fitted Q evaluation of the saved policies of finished runs (their final models or their checkpoints), each against
the normalized score its run's evaluation measured at the same gradient step: does FQE rank them as the
environment does, and is the policy it picks as good as the best one?
"""

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.evaluate import model_path, run_folder
from sb3_rlad.ope import FQE
from sb3_rlad.zoo.aggregate import learning_curve
from sb3_rlad.zoo.experiment import load_algorithm
from sb3_rlad.zoo.runs import checkpoints, list_runs, run_slug

EVALUATIONS_FILE = "evaluations.npz"
# FQE's pick is as good as the best policy when its evaluated score is at most this many points below the best one
WITHIN_POINTS = 5.0
TABLE_COLUMNS = ["algo", "run", "step", "fqe_value", "fqe_score", "score"]


class RunPolicy(NamedTuple):
    """
    A saved policy of a finished run.

    :param algo: The ``--algo`` name of the run
    :param folder: The run folder
    :param path: The model zip: the final model or a checkpoint
    """

    algo: str
    folder: Path
    path: Path


@dataclass(frozen=True)
class RankingSummary:
    """
    How FQE's values rank the policies that have an evaluated score.

    :param n_policies: Policies in the table
    :param n_evaluated: Those with an evaluated score at their step
    :param spearman: Spearman's rank correlation of the FQE value and the evaluated score (NaN for fewer than two
        policies, or for a constant column)
    :param pick: Table row of the evaluated policy with the largest FQE value (None: no policy is evaluated)
    :param best: Table row of the policy with the best evaluated score (None: no policy is evaluated)
    :param regret: Best evaluated score minus the evaluated score of FQE's pick (NaN: no policy is evaluated)
    """

    n_policies: int
    n_evaluated: int
    spearman: float
    pick: int | None
    best: int | None
    regret: float

    @property
    def pick_within(self) -> bool:
        """:return: Whether FQE's pick is within :data:`WITHIN_POINTS` of the best evaluated policy"""
        return self.regret <= WITHIN_POINTS


def run_folders(log_folder: Path, algos: Sequence[str], env_key: str, exp_id: int = 0) -> list[tuple[str, Path]]:
    """
    :param log_folder: The ``-f`` folder of the runs
    :param algos: Algorithm names
    :param env_key: The dataset id the runs were trained on
    :param exp_id: Run id of each algorithm's run (0: all their finished runs)
    :return: ``(algo, folder)`` of the runs, each algorithm's by run id
    :raise FileNotFoundError: When an algorithm has no finished run on the dataset (or none of id ``exp_id``)
    """
    if exp_id:
        return [(algo, run_folder(log_folder, algo, env_key, exp_id)) for algo in algos]
    runs = []
    for algo in algos:
        folders = list_runs(log_folder / algo, run_slug(env_key))
        if not folders:
            raise FileNotFoundError(f"No finished run of {algo} on {env_key} in {log_folder / algo}")
        runs += [(algo, folder) for folder in folders]
    return runs


def run_policies(runs: Sequence[tuple[str, Path]], env_key: str, use_checkpoints: bool = False) -> list[RunPolicy]:
    """
    :param runs: ``(algo, folder)`` of finished runs (:func:`run_folders`)
    :param env_key: Their dataset id, which names their final models
    :param use_checkpoints: Each run's checkpoints (``rl_model_<step>_steps.zip``) instead of its final model
    :return: The policies, run by run, the checkpoints by step
    :raise FileNotFoundError: For a run without its final model, or without a checkpoint when they are asked for
    """
    policies = []
    for algo, folder in runs:
        if not use_checkpoints:
            policies.append(RunPolicy(algo, folder, model_path(folder, env_key)))
            continue
        saved = checkpoints(folder)
        if not saved:
            raise FileNotFoundError(f"The run folder {folder} has no checkpoint rl_model_<step>_steps.zip (see --save-freq)")
        policies += [RunPolicy(algo, folder, path) for path in saved.values()]
    return policies


def evaluated_score(folder: Path, step: int) -> float:
    """
    :param folder: A run folder
    :param step: A gradient step
    :return: The mean normalized score of the run's evaluation at that step (``evaluations.npz``), NaN when there
        is none
    """
    if not (folder / EVALUATIONS_FILE).is_file():
        return math.nan
    timesteps, scores = learning_curve(folder)
    matching = scores[timesteps == step]
    return float(matching[-1]) if len(matching) else math.nan


def fqe_table(
    policies: Sequence[RunPolicy],
    dataset: OfflineReplayBuffer,
    n_steps: int,
    *,
    device: str = "cpu",
    trusted: bool = False,
    seed: int = 0,
    verbose: int = 1,
    **fqe_kwargs: Any,
) -> pd.DataFrame:
    """
    Fit one :class:`~sb3_rlad.ope.FQE` per policy, all on ``dataset`` with the same settings and seed.

    :param policies: The policies (:func:`run_policies`)
    :param dataset: The transitions FQE fits on, of the policies' environment (its reference scores give the
        ``fqe_score`` column)
    :param n_steps: FQE gradient steps per policy
    :param device: Torch device of the models
    :param trusted: Let SB3 unpickle the model zips (only for files you trust)
    :param seed: FQE's seed, the same for every policy
    :param verbose: 1: a line per policy on stdout; 0: none
    :param fqe_kwargs: Other arguments of :class:`~sb3_rlad.ope.FQE` (``gamma``, ``learning_rate``, ...)
    :return: One row per policy: ``algo``, ``run`` (the run folder's name), ``step`` (the model's gradient steps),
        ``fqe_value`` (:meth:`~sb3_rlad.ope.FQE.estimate_return`), ``fqe_score``
        (:meth:`~sb3_rlad.ope.FQE.estimate_normalized_score`, NaN without reference scores) and ``score`` (the
        evaluated normalized score at that step, :func:`evaluated_score`)
    """
    rows = []
    for policy in policies:
        model = load_algorithm(policy.algo, policy.path, device=device, verbose=0, trusted=trusted)
        fqe = FQE(model, dataset, seed=seed, **fqe_kwargs).fit(n_steps)
        value = fqe.estimate_return()
        fqe_score = math.nan if dataset.reference_scores is None else fqe.estimate_normalized_score()
        score = evaluated_score(policy.folder, model.num_timesteps)
        rows.append([policy.algo, policy.folder.name, model.num_timesteps, value, fqe_score, score])
        if verbose >= 1:
            print(
                f"{policy.algo} {policy.folder.name} step {model.num_timesteps}: FQE value {value:.2f}, "
                f"FQE score {fqe_score:.1f}, evaluated score {score:.1f}",
                flush=True,
            )
    return pd.DataFrame(rows, columns=TABLE_COLUMNS)


def ranking_summary(table: pd.DataFrame) -> RankingSummary:
    """
    :param table: A table of :func:`fqe_table` (or rows of it, such as one run's checkpoints)
    :return: How its FQE values rank its evaluated policies
    """
    evaluated = table.dropna(subset=["score"])
    if evaluated.empty:
        return RankingSummary(len(table), 0, math.nan, None, None, math.nan)
    # DataFrame.corr ranks with pandas itself: Series.corr's Spearman needs scipy
    spearman = float(evaluated[["fqe_value", "score"]].corr(method="spearman").iloc[0, 1])
    pick, best = evaluated["fqe_value"].idxmax(), evaluated["score"].idxmax()
    regret = float(evaluated.at[best, "score"] - evaluated.at[pick, "score"])
    return RankingSummary(len(table), len(evaluated), spearman, int(pick), int(best), regret)


def ranking_markdown(table: pd.DataFrame, summary: RankingSummary) -> str:
    """
    :param table: A table of :func:`fqe_table`
    :param summary: Its :func:`ranking_summary`
    :return: The table in markdown, then the rank correlation and FQE's pick
    """
    header = ["algo", "run", "step", "FQE value", "FQE score", "evaluated score"]
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for row in table.itertuples(index=False):
        cells = [row.algo, row.run, f"{row.step}", f"{row.fqe_value:.2f}", _score(row.fqe_score), _score(row.score)]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", *summary_lines(table, summary)]
    return "\n".join(lines) + "\n"


def summary_lines(table: pd.DataFrame, summary: RankingSummary) -> list[str]:
    """:return: The rank correlation and FQE's pick, in sentences"""
    if summary.pick is None or summary.best is None:
        return [f"None of the {summary.n_policies} policies has an evaluation at its step: nothing to rank against."]
    rho = "undefined" if math.isnan(summary.spearman) else f"{summary.spearman:.3f}"
    return [
        f"Spearman's rank correlation of the FQE value and the evaluated score over the {summary.n_evaluated} "
        f"evaluated {'policy' if summary.n_evaluated == 1 else 'policies'}: {rho}.",
        "",
        f"FQE's pick: {_policy(table, summary.pick)}; the best evaluated policy: {_policy(table, summary.best)}; "
        f"within {WITHIN_POINTS:g} points of the best: {'yes' if summary.pick_within else 'no'} "
        f"({summary.regret:.1f} points below it).",
    ]


def _policy(table: pd.DataFrame, row: int) -> str:
    policy = table.loc[row]
    return f"{policy['algo']} {policy['run']} at step {policy['step']} (evaluated score {policy['score']:.1f})"


def _score(value: float) -> str:
    return "" if np.isnan(value) else f"{value:.1f}"
