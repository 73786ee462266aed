"""
Offline-to-online fine-tuning: does an agent trained offline keep its score and improve once it collects its own
data, and how does it compare with learning online from scratch?

Usage::

    MINARI_DATASETS_PATH=/path/to/datasets python benchmarks/finetune.py [--seeds 0-2] [--offline-steps 30000] \\
        [--online-steps 30000] [--datasets ...] [--rows rlad_sac,sac,iql,sac_scratch] [--max-workers 2] \\
        [--aggregate-only]

Rows: the recommended RLAD setting (``rlad_sac``), offline SAC (``sac``: the naive continuation) and IQL, each
trained offline for ``--offline-steps`` gradient steps and then fine-tuned for ``--online-steps`` environment
steps (``python -m sb3_rlad.train --finetune-steps``, the zoo entry's ``finetune_kwargs``), and SAC from scratch:
the same online steps with ``offline_fraction=0`` after a single offline gradient step. Every run is evaluated
every ``--eval-freq`` steps (10 deterministic episodes) in both phases. The runs go through
``python -m sb3_rlad.benchmark`` (finished runs are skipped, interrupted ones resume), one torch thread each.

Written to ``benchmarks/results/finetune/``: ``finetune.csv`` and ``finetune.md`` (per dataset and row, mean
+- std over seeds: the offline score, the minimum during the first ``--dip-window`` online steps, the final
score, the largest drop below the offline score) and ``finetune.png`` (normalized score against online
environment steps), beside each runner's own tables and diagnostics (mean Q, entropy coefficient).
"""

import argparse
import contextlib
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from sb3_rlad import benchmark
from sb3_rlad.common.files import atomic_path, write_text
from sb3_rlad.zoo.aggregate import run_table
from sb3_rlad.zoo.runs import logged_datasets

RESULTS = Path(__file__).parent / "results" / "finetune"
FINETUNED = "rlad_sac,sac,iql"
SCRATCH = "sac_scratch"
DEFAULT_SEEDS = "0-2"
DATASETS = "mini-d4rl/hopper/medium-v0,mini-d4rl/halfcheetah/medium-replay-v0,mini-d4rl/walker2d/medium-v0"


def run_grids(args: argparse.Namespace) -> pd.DataFrame:
    """
    Run (or complete) the rows of ``args.rows``; :return: the finished runs of every row, one row per run (the rows
    run by earlier invocations included)
    """
    rows = args.rows.split(",")
    unknown = sorted(set(rows) - {*FINETUNED.split(","), SCRATCH})
    if unknown:
        raise SystemExit(f"Unknown rows {unknown}: choose from {FINETUNED},{SCRATCH}")
    # Checkpoints every 10k steps: an interrupted run (offline phase and fine-tuning) resumes from the last one
    shared = ["--eval-freq", str(args.eval_freq), "--eval-episodes", "10", "--save-freq", "10000",
              "--max-workers", str(args.max_workers), "--finetune-steps", str(args.online_steps)]  # fmt: skip
    if args.aggregate_only:
        rows = []
    finetuned = [row for row in FINETUNED.split(",") if row in rows]
    grids = {  # folder: (the grid's arguments, its algorithms to run now)
        args.results / "offline_then_online": (["--algos", FINETUNED, "-n", str(args.offline_steps)], finetuned),
        args.results / "scratch": (
            ["--algos", "sac", "-n", "1", "-params", "finetune_kwargs:dict(offline_fraction=0.0)"],
            ["sac"] if SCRATCH in rows else [],
        ),
    }
    # The tables cover the default datasets and seeds, those given and every dataset an earlier invocation ran
    logged = [dataset for folder in grids for dataset in logged_datasets(folder)]
    table_datasets = benchmark.union(DATASETS, ",".join(benchmark.parse_datasets(args.datasets)), *logged)
    table_seeds = benchmark.seed_union(DEFAULT_SEEDS, args.seeds)
    runs = []
    for folder, (grid, to_run) in grids.items():
        grid = [*grid, *shared, "-f", str(folder)]
        for seed in benchmark.parse_seeds(args.seeds) if to_run else []:
            with contextlib.suppress(SystemExit):  # a failed run is named by the runner; the others go on
                benchmark.main([*grid, "--algos", ",".join(to_run), "--datasets", args.datasets, "--seeds", str(seed)])
        table_grid = [*grid, "--datasets", table_datasets, "--seeds", table_seeds]
        _, finished = benchmark.plan(benchmark.make_parser().parse_args(table_grid))
        if finished:
            table = run_table(finished)
            benchmark.write_results(table, folder / "benchmark", folder)  # the grid's own tables, over every seed run so far
            runs.append(table.assign(algo=SCRATCH) if folder.name == "scratch" else table)
    return pd.concat(runs, ignore_index=True) if runs else pd.DataFrame()


def online_curve(folder: Path) -> tuple[np.ndarray, np.ndarray, float]:
    """:return: Online steps and mean normalized scores of the online evaluations, and the last offline score"""
    with np.load(Path(folder) / "evaluations.npz") as evaluations:
        online, scores = evaluations["online_timesteps"], evaluations["normalized_scores"].mean(axis=1)
    offline = scores[online == 0]
    return online[online > 0], scores[online > 0], float(offline[-1]) if len(offline) else float("nan")


def finetune_table(runs: pd.DataFrame, dip_window: int) -> pd.DataFrame:
    """:return: Per run: offline score, minimum over the first ``dip_window`` online steps, final score, largest drop"""
    rows = []
    for run in runs.itertuples():
        steps, scores, offline = online_curve(Path(run.folder))
        early = scores[steps <= dip_window]
        rows.append({"algo": run.algo, "dataset": run.dataset, "seed": run.seed, "offline": offline,
                     "early_min": early.min() if len(early) else np.nan, "final": scores[-1] if len(scores) else np.nan,
                     "max_drop": offline - scores.min() if len(scores) else np.nan})  # fmt: skip
    return pd.DataFrame(rows)


def summary(table: pd.DataFrame) -> pd.DataFrame:
    """:return: Mean +- std over seeds per dataset and row"""
    grouped = table.groupby(["dataset", "algo"])[["offline", "early_min", "final", "max_drop"]]
    mean, std, count = grouped.mean(), grouped.std(ddof=0), grouped.size()
    formatted = mean.round(1).astype(str) + " ± " + std.round(1).astype(str)
    return formatted.assign(seeds=count).reset_index()


def markdown(table: pd.DataFrame) -> str:
    """:return: ``table`` as a markdown table"""
    lines = ["| " + " | ".join(table.columns) + " |", "|---" * len(table.columns) + "|"]
    return "\n".join([*lines, *("| " + " | ".join(map(str, row)) + " |" for row in table.itertuples(index=False))]) + "\n"


def plot(runs: pd.DataFrame, path: Path) -> None:
    """Normalized score against online environment steps, mean and range over seeds, one panel per dataset."""
    datasets = sorted(runs["dataset"].unique())
    figure, axes = plt.subplots(1, len(datasets), figsize=(5 * len(datasets), 3.6), squeeze=False)
    for axis, dataset in zip(axes[0], datasets, strict=True):
        for algo, group in runs[runs["dataset"] == dataset].groupby("algo"):
            curves = [online_curve(Path(folder))[:2] for folder in group["folder"]]
            steps = curves[0][0]
            scores = np.array([score for _, score in curves if len(score) == len(steps)])
            axis.plot(steps, scores.mean(axis=0), label=algo)
            axis.fill_between(steps, scores.min(axis=0), scores.max(axis=0), alpha=0.2)
        axis.set(title=dataset, xlabel="online environment steps", ylabel="normalized score")
    axes[0][0].legend()
    figure.tight_layout()
    with atomic_path(path) as partial:
        figure.savefig(partial, format="png", dpi=120)
    plt.close(figure)


def main(argv: Sequence[str] | None = None) -> None:
    """
    :param argv: Command-line arguments (default: ``sys.argv[1:]``)
    """
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--datasets",
        default=DATASETS,
        help="comma-separated dataset ids to run (the table has the defaults and the earlier runs too)",
    )
    rows = f"{FINETUNED},{SCRATCH}"
    parser.add_argument("--rows", default=rows, help=f"comma-separated rows to run (default {rows}); the table has all")
    parser.add_argument(
        "--seeds",
        type=benchmark.seeds_argument,
        default=DEFAULT_SEEDS,
        help=f"seeds, run one after the other (default {DEFAULT_SEEDS})",
    )
    parser.add_argument("--offline-steps", type=int, default=30_000, help="gradient steps offline (default 30,000)")
    parser.add_argument("--online-steps", type=int, default=30_000, help="environment steps online (default 30,000)")
    parser.add_argument("--eval-freq", type=int, default=2500, help="steps between evaluations (default 2,500)")
    parser.add_argument("--dip-window", type=int, default=10_000, help="online steps of the dip measure (default 10k)")
    parser.add_argument("--max-workers", type=int, default=2, help="runs at a time (default 2)")
    parser.add_argument(
        "--aggregate-only", action="store_true", help="write the table and figure of the finished runs, start none"
    )
    parser.add_argument("-f", "--results", type=Path, default=RESULTS, help=f"results folder (default {RESULTS})")
    args = parser.parse_args(argv)
    runs = run_grids(args)
    if runs.empty:
        parser.exit(1, "No finished run\n")
    table = finetune_table(runs, args.dip_window)
    args.results.mkdir(parents=True, exist_ok=True)
    write_text(args.results / "finetune.csv", table.to_csv(index=False))
    write_text(args.results / "finetune.md", markdown(summary(table)))
    plot(runs, args.results / "finetune.png")
    print(markdown(summary(table)))


if __name__ == "__main__":
    main()
