"""
Aggregate finished runs into the paper's kind of table and figure.

From each run's ``evaluations.npz``: the mean normalized score of every evaluation (the learning
curve), ``last`` (the final evaluation) and ``best`` (the best evaluation); then mean +- std across
seeds (``np.std``, ddof=0, as CORL), per dataset and averaged over datasets (each seed's average over
the datasets, then mean +- std of those averages). From each run's ``progress.csv``, the training
diagnostics that say whether a score stands on a sound critic: the last logged mean Q and entropy
coefficient, and their curves; and what the run cost: its wall-clock training time.
"""

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from sb3_rlad.common.callbacks import read_evaluations
from sb3_rlad.common.files import atomic_path

AVERAGE = "average"
METRICS = ("last", "best")
# Training diagnostics read from progress.csv: the column, and its name in the tables
DIAGNOSTICS = {"train/mean_q": "final_mean_q", "train/ent_coef": "final_ent_coef"}
ELAPSED = "time/time_elapsed"


def learning_curve(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """
    :param folder: A finished run folder
    :return: Gradient steps of the evaluations and their mean normalized scores
    """
    evaluations = read_evaluations(folder / "evaluations.npz")
    return evaluations["timesteps"], evaluations["normalized_scores"].mean(axis=1)


def read_progress(folder: Path) -> pd.DataFrame:
    """
    :param folder: A run folder
    :return: Its ``progress.csv`` (empty without one)
    """
    path = folder / "progress.csv"
    if not path.is_file() or path.stat().st_size == 0:
        return pd.DataFrame()
    return pd.read_csv(path)


def training_curves(progress: pd.DataFrame) -> pd.DataFrame:
    """
    :param progress: A run's ``progress.csv`` (:func:`read_progress`)
    :return: The logged training diagnostics (:data:`DIAGNOSTICS`) by gradient step, one row per logger dump
        (empty for a run without a ``progress.csv``)
    """
    columns = [column for column in DIAGNOSTICS if column in progress]
    curves = progress.dropna(subset=columns, how="all") if columns else progress.iloc[:0]
    return curves.reindex(columns=["time/total_timesteps", *DIAGNOSTICS]).rename(columns={"time/total_timesteps": "step"})


def training_minutes(progress: pd.DataFrame) -> float:
    """
    :param progress: A run's ``progress.csv`` (:func:`read_progress`)
    :return: The wall-clock minutes its ``learn()`` calls took, evaluations included, summed over the segments of a
        resumed run (SB3's ``time/time_elapsed`` restarts at every call); NaN where none was logged
    """
    elapsed = progress[ELAPSED].dropna().to_numpy() if ELAPSED in progress else np.empty(0)
    if len(elapsed) == 0:
        return np.nan
    segment_ends = np.append(elapsed[1:] < elapsed[:-1], True)
    return float(elapsed[segment_ends].sum()) / 60


def run_table(runs: Sequence[tuple[str, str, int, Path]]) -> pd.DataFrame:
    """
    :param runs: ``(algo, dataset, seed, folder)`` of the finished runs
    :return: One row per run: algo, dataset, seed, folder, last, best, n_evaluations, the last logged value of
        each training diagnostic (NaN where the algorithm logs none, e.g. the entropy coefficient of TD3) and
        ``train_minutes`` (:func:`training_minutes`)
    """
    rows = []
    for algo, dataset, seed, folder in runs:
        _, scores = learning_curve(folder)
        progress = read_progress(folder)
        curves = training_curves(progress)
        final = {name: curves[column].dropna().iloc[-1] if curves[column].notna().any() else np.nan
                 for column, name in DIAGNOSTICS.items()}  # fmt: skip
        rows.append({"algo": algo, "dataset": dataset, "seed": seed, "folder": str(folder), "last": scores[-1],
                     "best": scores.max(), "n_evaluations": len(scores), **final,
                     "train_minutes": training_minutes(progress)})  # fmt: skip
    columns = ["algo", "dataset", "seed", "folder", *METRICS, "n_evaluations", *DIAGNOSTICS.values(), "train_minutes"]
    return pd.DataFrame(rows, columns=columns)


def summary_table(runs: pd.DataFrame) -> pd.DataFrame:
    """
    :param runs: Output of :func:`run_table`
    :return: Mean and std over seeds of ``last`` and ``best``, per algo and dataset plus the ``average``
        row per algo, over the seeds that ran every dataset of ``runs`` (none for an algo that did not: an average
        over fewer datasets is not comparable); columns algo, dataset, metric, mean, std, n_seeds
    """
    every_dataset = runs.groupby(["algo", "seed"])["dataset"].transform("nunique") == runs["dataset"].nunique()
    per_seed_average = (
        runs[every_dataset].groupby(["algo", "seed"], as_index=False)[list(METRICS)].mean().assign(dataset=AVERAGE)
    )
    rows = []
    for frame in (runs, per_seed_average):
        for (algo, dataset), group in frame.groupby(["algo", "dataset"], sort=False):
            for metric in METRICS:
                values = group[metric].to_numpy()
                rows.append({"algo": algo, "dataset": dataset, "metric": metric, "mean": values.mean(),
                             "std": values.std(), "n_seeds": len(values)})  # fmt: skip
    return pd.DataFrame(rows)


def diagnostics_table(runs: pd.DataFrame) -> str:
    """
    :param runs: Output of :func:`run_table`
    :return: A markdown table of the final mean Q, entropy coefficient and training minutes (means over seeds) per
        algo and dataset
    """
    means = runs.groupby(["algo", "dataset"], sort=False)[[*DIAGNOSTICS.values(), "train_minutes"]].mean()
    lines = ["| algo | dataset | final mean Q | final ent_coef | minutes a run |", "|---|---|---|---|---|"]
    for (algo, dataset), row in means.iterrows():
        lines.append(
            f"| {algo} | {dataset} | {row['final_mean_q']:.4g} | {row['final_ent_coef']:.3g} | {row['train_minutes']:.0f} |"
        )
    return "\n".join(lines) + "\n"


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
        _plot_dataset(axis, runs[runs["dataset"] == dataset], dataset)
    for axis in list(axes.flat)[len(datasets) :]:
        axis.set_visible(False)
    figure.tight_layout()
    with atomic_path(path) as partial:
        figure.savefig(partial, format="png", dpi=100)


def plot_diagnostics(runs: pd.DataFrame, path: Path) -> None:
    """
    One column per dataset: the mean Q (top) and the entropy coefficient (bottom, log scale) against gradient
    steps, one line per run, coloured by algorithm.

    :param runs: Output of :func:`run_table`
    :param path: The PNG file to write
    """
    datasets = list(dict.fromkeys(runs["dataset"]))
    figure = Figure(figsize=(4.5 * len(datasets), 6.5))
    axes = figure.subplots(2, len(datasets), squeeze=False)
    colours = {algo: f"C{index}" for index, algo in enumerate(dict.fromkeys(runs["algo"]))}
    for column, dataset in enumerate(datasets):
        for row in runs[runs["dataset"] == dataset].itertuples():
            curves = training_curves(read_progress(Path(row.folder)))
            for axis, name in zip(axes[:, column], DIAGNOSTICS, strict=True):
                axis.plot(curves["step"], curves[name], color=colours[row.algo], alpha=0.7, linewidth=1,
                          label=f"{row.algo}" if row.seed == runs["seed"].min() else None)  # fmt: skip
        axes[0, column].set_title(dataset, fontsize=10)
        axes[0, column].set_ylabel("mean Q")
        axes[1, column].set_ylabel("ent_coef")
        axes[1, column].set_yscale("log")
        axes[1, column].set_xlabel("gradient steps")
        axes[0, column].legend(fontsize=7)
    figure.tight_layout()
    with atomic_path(path) as partial:
        figure.savefig(partial, format="png", dpi=100)


def plot_curves(runs: pd.DataFrame, path: Path) -> None:
    """
    One column per dataset: the normalized score, the mean Q and the entropy coefficient (a row for each
    diagnostic some run logs) against gradient steps, per algorithm the mean over seeds with a +- std band.

    :param runs: Output of :func:`run_table`
    :param path: The figure to write, in the format of its suffix (``.png``, ``.svg``, ``.pdf``)
    """
    datasets = list(dict.fromkeys(runs["dataset"]))
    colours = {algo: f"C{index}" for index, algo in enumerate(dict.fromkeys(runs["algo"]))}
    progress = {folder: training_curves(read_progress(Path(folder))) for folder in runs["folder"]}
    logged = [column for column in DIAGNOSTICS if any(curves[column].notna().any() for curves in progress.values())]
    figure = Figure(figsize=(5 * len(datasets), 3.2 * (1 + len(logged))))
    axes = figure.subplots(1 + len(logged), len(datasets), squeeze=False)
    for column, dataset in enumerate(datasets):
        of_dataset = runs[runs["dataset"] == dataset]
        _plot_dataset(axes[0, column], of_dataset, dataset, colours)
        for axis, name in zip(axes[1:, column], logged, strict=True):
            for algo, group in of_dataset.groupby("algo", sort=False):
                curves = [progress[folder][["step", name]].dropna() for folder in group["folder"]]
                steps_values = [(curve["step"].to_numpy(), curve[name].to_numpy()) for curve in curves]
                _plot_band(axis, steps_values, str(algo), colours[algo])
            axis.set_ylabel(name.removeprefix("train/"))
            axis.set_xlabel("gradient steps")
            if name == "train/ent_coef":
                axis.set_yscale("log")
    figure.tight_layout()
    with atomic_path(path) as partial:
        figure.savefig(partial, format=path.suffix.removeprefix("."), dpi=100)


def _plot_band(axis: Axes, curves: Sequence[tuple[np.ndarray, np.ndarray]], label: str, colour: str | None = None) -> None:
    """One line: the mean of the curves ``(steps, values)`` (cut to the shortest) with a +- std band."""
    curves = [(steps, values) for steps, values in curves if len(values)]
    if not curves:
        return
    length = min(len(values) for _, values in curves)
    values = np.stack([values[:length] for _, values in curves])
    mean, std = values.mean(axis=0), values.std(axis=0)
    axis.plot(curves[0][0][:length], mean, color=colour, label=f"{label} ({len(curves)} seeds)")
    axis.fill_between(curves[0][0][:length], mean - std, mean + std, color=colour, alpha=0.2)


def _plot_dataset(axis: Axes, runs: pd.DataFrame, dataset: str, colours: dict[str, str] | None = None) -> None:
    """The learning curves of one dataset: mean normalized score across seeds with a +- std band, per algorithm."""
    for algo, group in runs.groupby("algo", sort=False):
        curves = [learning_curve(Path(folder)) for folder in group["folder"]]
        _plot_band(axis, curves, str(algo), None if colours is None else colours[str(algo)])
    axis.set_title(dataset, fontsize=10)
    axis.set_xlabel("gradient steps")
    axis.set_ylabel("normalized score")
    axis.legend(fontsize=8)
