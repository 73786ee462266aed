"""
D4RL normalized scores of offline SAC and RLADSAC (Deep SVDD, DAGMM, and Deep SVDD and ActionDensity
with the residual / atanh action inputs) on the project's datasets.

Usage::

    MINARI_DATASETS_PATH=../shared/datasets python benchmarks/scores.py \\
        [--datasets mini-d4rl/hopper/medium-v0,mini-d4rl/halfcheetah/medium-replay-v0] \\
        [--seeds 0,1] [--n-timesteps 30000] [--workers 2]

The evaluation protocol of DESIGN.md section 4 (every ``--eval-freq`` gradient steps, 10 deterministic
episodes, normalized score x100; ``last`` = final evaluation, ``best`` = best evaluation), at a budget
that fits 2 CPU cores. Each run is a process of its own with one torch thread, ``--workers`` at a time;
finished runs (their ``result.json``) are skipped when the script is run again. Writes every run's
``evaluations.npz`` under ``--output`` (``benchmarks/results/scores/``) and the table as ``scores.csv`` and ``scores.md``.
"""

import argparse
import json
import multiprocessing
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch as th

from sb3_rlad import OfflineReplayBuffer
from sb3_rlad.common.callbacks import OfflineEvalCallback
from sb3_rlad.rlad_sac import RLADSAC

RESULTS = Path(__file__).parent / "results" / "scores"
VARIANTS: dict[str, dict[str, Any]] = {
    "offline SAC": {"weight_fn": "none"},
    "RLADSAC Deep SVDD": {"detector": "deep_svdd"},
    "RLADSAC DAGMM": {"detector": "dagmm"},
    "RLADSAC Deep SVDD residual atanh": {
        "detector": "deep_svdd",
        "detector_kwargs": {"action_features": "residual", "atanh_actions": True},
    },
    "RLADSAC ActionDensity atanh": {"detector": "action_density", "detector_kwargs": {"atanh_actions": True}},
}


def run_folder(output: Path, dataset_id: str, variant: str, seed: int) -> Path:
    return output / dataset_id.replace("/", "_") / f"{variant.replace(' ', '_')}_seed{seed}"


def train_one(
    output: Path, dataset_id: str, variant: str, seed: int, n_timesteps: int, eval_freq: int, eval_episodes: int
) -> dict:
    """Runs in a fresh process: train one variant, evaluate it along the way, return its summary."""
    th.set_num_threads(1)
    folder = run_folder(output, dataset_id, variant, seed)
    folder.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    buffer = OfflineReplayBuffer.from_minari(dataset_id, device="cpu")
    model = RLADSAC("MlpPolicy", dataset=buffer, seed=seed, batch_size=256, **VARIANTS[variant])
    callback = OfflineEvalCallback(buffer, eval_freq=eval_freq, n_eval_episodes=eval_episodes, log_path=str(folder), verbose=0)
    callback.eval_env.seed(seed)
    model.learn(n_timesteps, callback=callback)
    scores = np.load(folder / "evaluations.npz")["normalized_scores"].mean(axis=1)
    summary = {
        "dataset": dataset_id,
        "variant": variant,
        "seed": seed,
        "last": float(scores[-1]),
        "best": float(scores.max()),
        "seconds": time.perf_counter() - start,
    }
    tmp = folder / "result.json.tmp"
    tmp.write_text(json.dumps(summary))
    os.replace(tmp, folder / "result.json")
    return summary


def aggregate(summaries: list[dict]) -> pd.DataFrame:
    """:return: last and best normalized score, mean +- std (ddof=0, as CORL) over seeds, per dataset and variant"""
    grouped = pd.DataFrame(summaries).groupby(["dataset", "variant"], sort=False)
    statistics = {f"{score}_{name}": (score, function) for score in ("last", "best") for name, function in
                  (("mean", "mean"), ("std", lambda values: values.std(ddof=0)))}  # fmt: skip
    return grouped.agg(**statistics).reset_index()


def markdown(table: pd.DataFrame) -> str:
    lines = ["| dataset | variant | last | best |", "|---|---|---|---|"]
    for row in table.itertuples():
        last, best = f"{row.last_mean:.1f} +- {row.last_std:.1f}", f"{row.best_mean:.1f} +- {row.best_std:.1f}"
        lines.append(f"| {row.dataset} | {row.variant} | {last} | {best} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--datasets", default="mini-d4rl/hopper/medium-v0,mini-d4rl/halfcheetah/medium-replay-v0")
    parser.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated, from the VARIANTS table")
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("-n", "--n-timesteps", type=int, default=30_000)
    parser.add_argument("--eval-freq", type=int, default=5_000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("-o", "--output", type=Path, default=RESULTS, help=f"results folder (default {RESULTS})")
    args = parser.parse_args()

    grid = [
        (args.output, dataset_id, variant, int(seed))
        for dataset_id in args.datasets.split(",")
        for variant in args.variants.split(",")
        for seed in args.seeds.split(",")
    ]
    done = [
        json.loads((run_folder(*run) / "result.json").read_text())
        for run in grid
        if (run_folder(*run) / "result.json").exists()
    ]
    todo = [run for run in grid if not (run_folder(*run) / "result.json").exists()]
    start = time.perf_counter()
    settings = (args.n_timesteps, args.eval_freq, args.eval_episodes)
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        for summary in pool.starmap(train_one, [(*run, *settings) for run in todo]):
            done.append(summary)
    wall = time.perf_counter() - start

    table = aggregate(done)
    table.to_csv(args.output / "scores.csv", index=False)
    budget = (
        f"{args.n_timesteps:,} gradient steps, seeds {args.seeds}, "
        f"eval every {args.eval_freq:,} steps x {args.eval_episodes} episodes"
    )
    run_minutes = sum(summary["seconds"] for summary in done) / 60
    text = (
        f"{markdown(table)}\n\nBudget: {budget}. {len(done)} runs took {run_minutes:.1f} min of process time "
        f"in all; this invocation ran {len(todo)} of them in {wall / 60:.1f} min on {args.workers} workers.\n"
    )
    (args.output / "scores.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
