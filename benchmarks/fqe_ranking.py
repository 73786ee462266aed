"""
Does fitted Q evaluation rank the policies of finished runs as their evaluations do? Per dataset, over many policies.

Usage::

    MINARI_DATASETS_PATH=/path/to/datasets python benchmarks/fqe_ranking.py \\
        --datasets mini-d4rl/hopper/medium-v0 mini-d4rl/walker2d/medium-v0 -f benchmarks/results/grid \\
        [--algos td3_bc iql ...] [--n-steps 10000] [--gamma 0.99] [--seed 0] [-o benchmarks/results/fqe]

The logic of ``python -m sb3_rlad.analysis fqe`` (:func:`sb3_rlad.analysis.fqe_table`), over every finished run of
each algorithm (default: every algorithm with runs on the dataset) under each log folder: a run contributes its
checkpoints (``rl_model_<step>_steps.zip``), or its final model when it has none, so that the policies span the
steps of training and the settings of the runs. FQE fits one per policy on the dataset, with the same settings and
seed; each policy's evaluated score is its run's evaluation at its step (``evaluations.npz``).

Per dataset, ``fqe_ranking.md`` and ``.csv`` give the number of policies and runs, Spearman's rank correlation of
the FQE value and the evaluated score over all its evaluated policies, whether FQE's pick among them all is within
5 points of the best one, and the rate at which FQE's pick among the checkpoints of one run is within 5 points of
that run's best (over the runs with at least two evaluated checkpoints). ``fqe_policies.csv`` holds every policy's
row. All three are written to ``-o`` (``benchmarks/results/fqe`` by default).
"""

import argparse
import math
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from sb3_rlad.analysis import RunPolicy, fqe_table, ranking_summary, run_folders, run_policies
from sb3_rlad.analysis.fqe_ranking import WITHIN_POINTS
from sb3_rlad.common.files import write_text
from sb3_rlad.common.names import ALGORITHM_CLASSES
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.common.overrides import set_num_threads
from sb3_rlad.zoo.runs import checkpoints, list_runs, run_slug

RESULTS = Path(__file__).parent / "results" / "fqe"
RUN_KEYS = ["log_folder", "algo", "run"]


def dataset_policies(log_folder: Path, dataset: str, algos: Sequence[str] | None) -> list[RunPolicy]:
    """:return: The policies of the finished runs on ``dataset`` under ``log_folder``: checkpoints, else final models"""
    found = [algo for algo in algos or ALGORITHM_CLASSES if list_runs(log_folder / algo, run_slug(dataset))]
    policies = []
    for run in run_folders(log_folder, found, dataset):
        policies += run_policies([run], dataset, use_checkpoints=bool(checkpoints(run[1])))
    return policies


def dataset_table(args: argparse.Namespace, dataset: str) -> pd.DataFrame:
    """:return: The FQE table of every policy on ``dataset`` under the log folders, with a ``log_folder`` column"""
    buffer = OfflineReplayBuffer.from_minari(dataset, device=args.device)
    tables = []
    for log_folder in args.log_folders:
        policies = dataset_policies(log_folder, dataset, args.algos)
        if policies:
            table = fqe_table(policies, buffer, args.n_steps, device=args.device, seed=args.seed, gamma=args.gamma)
            tables.append(table.assign(log_folder=str(log_folder)))
    if not tables:
        raise FileNotFoundError(f"No finished run on {dataset} under {', '.join(map(str, args.log_folders))}")
    return pd.concat(tables, ignore_index=True).assign(dataset=dataset)


def dataset_row(table: pd.DataFrame) -> dict[str, object]:
    """:return: The ranking statistics of one dataset's table"""
    overall = ranking_summary(table)
    runs = [ranking_summary(rows.reset_index(drop=True)) for _, rows in table.groupby(RUN_KEYS, sort=False)]
    ranked_runs = [summary for summary in runs if summary.n_evaluated >= 2]
    return {
        "dataset": table["dataset"].iloc[0],
        "n_policies": overall.n_policies,
        "n_evaluated": overall.n_evaluated,
        "n_runs": len(runs),
        "spearman": overall.spearman,
        "pick_regret": overall.regret,
        "pick_within": overall.pick_within if overall.pick is not None else None,
        "runs_ranked": len(ranked_runs),
        "run_pick_within_rate": np.mean([s.pick_within for s in ranked_runs]) if ranked_runs else math.nan,
    }


def markdown(summary: pd.DataFrame, args: argparse.Namespace, argv: Sequence[str]) -> str:
    """:return: The per-dataset table in markdown, with its settings and the command that made it"""
    header = ["dataset", "policies (evaluated)", "runs", "Spearman's rho", f"pick within {WITHIN_POINTS:g}",
              "pick regret", f"run picks within {WITHIN_POINTS:g}"]  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for row in summary.itertuples(index=False):
        within = "" if row.pick_within is None else ("yes" if row.pick_within else "no")
        rate = "" if math.isnan(row.run_pick_within_rate) else f"{row.run_pick_within_rate:.0%} of {row.runs_ranked}"
        cells = [str(row.dataset), f"{row.n_policies} ({row.n_evaluated})", str(row.n_runs), f"{row.spearman:.3f}",
                 within, f"{row.pick_regret:.1f}", rate]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    settings = (
        f"FQE: {args.n_steps:,} gradient steps per policy, gamma {args.gamma:g}, seed {args.seed}, d3rlpy's other "
        "defaults. Spearman's rho: FQE value against the evaluated normalized score of every evaluated policy of the "
        f"dataset; pick within {WITHIN_POINTS:g}: FQE's pick among them all scores at most {WITHIN_POINTS:g} points "
        "below the best (pick regret: how far below); run picks: the same among the checkpoints of each run with at "
        "least two evaluated ones."
    )
    command = f"Made by: `python benchmarks/fqe_ranking.py {shlex.join(argv)}`"
    return "\n".join([*lines, "", settings, "", command]) + "\n"


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    """
    :param argv: Command-line arguments (default: ``sys.argv[1:]``)
    :return: The per-dataset table
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--datasets", nargs="+", required=True, help="dataset ids of the runs")
    parser.add_argument("-f", "--log-folders", nargs="+", type=Path, required=True, help="log folders of the runs")
    parser.add_argument("--algos", nargs="+", choices=list(ALGORITHM_CLASSES), help="default: every algorithm with runs")
    parser.add_argument("--n-steps", type=int, default=10_000, help="FQE gradient steps per policy (default 10000)")
    parser.add_argument("--gamma", type=float, default=0.99, help="discount of the estimated return (default 0.99)")
    parser.add_argument("--seed", type=int, default=0, help="FQE's seed (default 0)")
    parser.add_argument("--device", default="cpu", help="torch device (default cpu)")
    parser.add_argument("--num-threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("-o", "--output", type=Path, default=RESULTS, help=f"output folder (default {RESULTS})")
    args = parser.parse_args(argv)
    if args.n_steps < 1:
        parser.error(f"--n-steps must be a whole number of gradient steps >= 1, got {args.n_steps}")
    set_num_threads(args.num_threads)
    tables = [dataset_table(args, dataset) for dataset in args.datasets]
    summary = pd.DataFrame([dataset_row(table) for table in tables])
    write_text(args.output / "fqe_policies.csv", pd.concat(tables, ignore_index=True).to_csv(index=False))
    write_text(args.output / "fqe_ranking.csv", summary.to_csv(index=False))
    write_text(args.output / "fqe_ranking.md", markdown(summary, args, argv))
    print(summary.to_string(index=False))
    return summary


if __name__ == "__main__":
    main()
