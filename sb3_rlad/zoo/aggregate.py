"""
Aggregate finished runs into the paper's kind of table and figure.

From each run's ``evaluations.npz``: the mean normalized score of every evaluation (the learning
curve), ``last`` (the final evaluation) and ``best`` (the best evaluation); then mean +- std across
seeds (``np.std``, ddof=0, as CORL), per dataset and averaged over datasets (each seed's average over
the datasets, then mean +- std of those averages).
"""

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

AVERAGE = "average"
METRICS = ("last", "best")


def learning_curve(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """
    :param folder: A finished run folder
    :return: Gradient steps of the evaluations and their mean normalized scores
    """
    with np.load(folder / "evaluations.npz") as evaluations:
        return evaluations["timesteps"], evaluations["normalized_scores"].mean(axis=1)


def run_table(runs: Sequence[tuple[str, str, int, Path]]) -> pd.DataFrame:
    """
    :param runs: ``(algo, dataset, seed, folder)`` of the finished runs
    :return: One row per run: algo, dataset, seed, folder, last, best, n_evaluations
    """
    rows = []
    for algo, dataset, seed, folder in runs:
        _, scores = learning_curve(folder)
        rows.append({"algo": algo, "dataset": dataset, "seed": seed, "folder": str(folder), "last": scores[-1],
                     "best": scores.max(), "n_evaluations": len(scores)})  # fmt: skip
    return pd.DataFrame(rows, columns=["algo", "dataset", "seed", "folder", *METRICS, "n_evaluations"])


def summary_table(runs: pd.DataFrame) -> pd.DataFrame:
    """
    :param runs: Output of :func:`run_table`
    :return: Mean and std over seeds of ``last`` and ``best``, per algo and dataset plus the ``average``
        row per algo; columns algo, dataset, metric, mean, std, n_seeds
    """
    per_seed_average = runs.groupby(["algo", "seed"], as_index=False)[list(METRICS)].mean().assign(dataset=AVERAGE)
    rows = []
    for frame in (runs, per_seed_average):
        for (algo, dataset), group in frame.groupby(["algo", "dataset"], sort=False):
            for metric in METRICS:
                values = group[metric].to_numpy()
                rows.append({"algo": algo, "dataset": dataset, "metric": metric, "mean": values.mean(),
                             "std": values.std(), "n_seeds": len(values)})  # fmt: skip
    return pd.DataFrame(rows)


def markdown_table(summary: pd.DataFrame) -> str:
    """
    :param summary: Output of :func:`summary_table`
    :return: A markdown table: one row per dataset (and the average), a ``last`` and a ``best`` column per algo
    """
    cells = summary.assign(
        cell=[f"{mean:.1f} ± {std:.1f}" for mean, std in zip(summary["mean"], summary["std"], strict=True)],
        column=summary["algo"] + " " + summary["metric"],
    )
    table = cells.pivot(index="dataset", columns="column", values="cell")
    datasets = list(dict.fromkeys(summary["dataset"]))
    columns = list(dict.fromkeys(cells["column"]))
    table = table.loc[datasets, columns]
    lines = ["| dataset | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    lines += [f"| {dataset} | " + " | ".join(str(cell) for cell in row) + " |" for dataset, row in table.iterrows()]
    return "\n".join(lines) + "\n"


def plot_learning_curves(runs: pd.DataFrame, path: Path) -> None:
    """
    One panel per dataset, one line per algorithm: the mean normalized score across seeds with a +- std band.

    :param runs: Output of :func:`run_table`
    :param path: The PNG file to write
    """
    datasets = list(dict.fromkeys(runs["dataset"]))
    n_columns = min(3, len(datasets))
    n_rows = -(-len(datasets) // n_columns)
    figure = Figure(figsize=(5 * n_columns, 3.5 * n_rows))
    axes = figure.subplots(n_rows, n_columns, squeeze=False)
    for axis, dataset in zip(axes.flat, datasets, strict=False):
        for algo, group in runs[runs["dataset"] == dataset].groupby("algo", sort=False):
            curves = [learning_curve(Path(folder)) for folder in group["folder"]]
            length = min(len(scores) for _, scores in curves)
            steps = curves[0][0][:length]
            scores = np.stack([scores[:length] for _, scores in curves])
            mean, std = scores.mean(axis=0), scores.std(axis=0)
            axis.plot(steps, mean, label=f"{algo} ({len(curves)} seeds)")
            axis.fill_between(steps, mean - std, mean + std, alpha=0.2)
        axis.set_title(dataset, fontsize=10)
        axis.set_xlabel("gradient steps")
        axis.set_ylabel("normalized score")
        axis.legend(fontsize=8)
    for axis in list(axes.flat)[len(datasets) :]:
        axis.set_visible(False)
    figure.tight_layout()
    tmp_path = path.with_name(f".tmp-{path.name}")
    figure.savefig(tmp_path, format="png", dpi=100)
    tmp_path.replace(path)
