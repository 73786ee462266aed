"""
D4RL normalized scores of the RLAD algorithms (loss weights, actor and target penalties, on the SAC and TD3
hosts) and of offline SAC on the project's datasets.

Usage::

    MINARI_DATASETS_PATH=../shared/datasets python benchmarks/scores.py \\
        [--datasets mini-d4rl/hopper/medium-v0,mini-d4rl/halfcheetah/medium-replay-v0] \\
        [--seeds 0,1] [--n-timesteps 30000] [--workers 2]

D4RL's evaluation protocol (every ``--eval-freq`` gradient steps, 10 deterministic
episodes, normalized score x100; ``last`` = final evaluation, ``best`` = best evaluation), at a budget
that fits 2 CPU cores. Each run is a process of its own with one torch thread, ``--workers`` at a time;
finished runs (their ``result.json``) are skipped when the script is run again. Writes every run's
``evaluations.npz`` and ``progress.csv`` (the training diagnostics: ``train/mean_q``, ``train/ent_coef``,
``rlad/*`` every 1,000 steps) under ``--output`` (``benchmarks/results/scores/``) and the table as
``scores.csv`` and ``scores.md``. A run that diverges (``DivergenceError``) is recorded as such, with the
scores it reached. ``medium-expert-v0`` ids load the medium and expert datasets together (D4RL's definition).
"""

import argparse
import json
import multiprocessing
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch as th
from stable_baselines3.common.logger import configure

from sb3_rlad import OfflineReplayBuffer
from sb3_rlad.common.callbacks import OfflineEvalCallback
from sb3_rlad.common.files import write_text
from sb3_rlad.common.offline import DivergenceError
from sb3_rlad.zoo.algos import ALGOS

RESULTS = Path(__file__).parent / "results" / "scores"
# The detector of the penalty variants: a behaviour density on atanh(a), whose score is -log p(a | s)
DENSITY: dict[str, Any] = {"detector": "action_density", "detector_kwargs": {"atanh_actions": True}}
TD3_HOST: dict[str, Any] = {"algo": "rlad_td3", "learning_rate": 3e-4, "policy_kwargs": {"net_arch": [256, 256]}}
# Penalties only: no loss weights, the SAC host compiled
PENALTY: dict[str, Any] = {**DENSITY, "weight_fn": "none"}
VARIANTS: dict[str, dict[str, Any]] = {
    "offline SAC": {"weight_fn": "none"},
    "RLADSAC Deep SVDD": {"detector": "deep_svdd"},
    "RLADSAC DAGMM": {"detector": "dagmm"},
    "RLADSAC Deep SVDD residual atanh": {
        "detector": "deep_svdd",
        "detector_kwargs": {"action_features": "residual", "atanh_actions": True},
    },
    "RLADSAC ActionDensity atanh": {"detector": "action_density", "detector_kwargs": {"atanh_actions": True}},
    # The penalty sweep: lambda (actor_penalty), beta (target_penalty), the entropy coefficient, the host
    "SAC AD actor 0.3 ent 0.05": {**PENALTY, "actor_penalty": 0.3, "ent_coef": 0.05, "compile_update": True},
    "SAC AD actor 1 ent 0.05": {**PENALTY, "actor_penalty": 1.0, "ent_coef": 0.05, "compile_update": True},
    "SAC AD actor 1 ent auto": {**PENALTY, "actor_penalty": 1.0, "compile_update": True},
    "SAC AD actor 1 ent 0.01": {**PENALTY, "actor_penalty": 1.0, "ent_coef": 0.01, "compile_update": True},
    "SAC AD actor 1 target 0.3 ent 0.05": {
        **PENALTY, "actor_penalty": 1.0, "target_penalty": 0.3, "ent_coef": 0.05, "compile_update": True,
    },
    "SAC AD target 1 ent 0.05": {**PENALTY, "target_penalty": 1.0, "ent_coef": 0.05, "compile_update": True},
    "TD3 AD actor 0.1": {**PENALTY, **TD3_HOST, "actor_penalty": 0.1},
    "TD3 AD actor 0.3": {**PENALTY, **TD3_HOST, "actor_penalty": 0.3},
    "TD3 AD actor 1": {**PENALTY, **TD3_HOST, "actor_penalty": 1.0},
    "TD3 AD actor 1 target 0.3": {**PENALTY, **TD3_HOST, "actor_penalty": 1.0, "target_penalty": 0.3},
    # Second round: weaker actor penalties, and the detector (VAE as SPOT, RND as SAC-RND) on the TD3 host
    "SAC AD actor 0.1 ent 0.05": {**PENALTY, "actor_penalty": 0.1, "ent_coef": 0.05, "compile_update": True},
    "TD3 AD actor 0.03": {**PENALTY, **TD3_HOST, "actor_penalty": 0.03},
    "TD3 AD actor 0.1 target 0.03": {**PENALTY, **TD3_HOST, "actor_penalty": 0.1, "target_penalty": 0.03},
    "TD3 VAE actor 0.1": {
        **TD3_HOST, "detector": "vae", "detector_kwargs": {"atanh_actions": True, "n_samples": 1}, "weight_fn": "none",
        "actor_penalty": 0.1,
    },
    "TD3 RND actor 0.1": {
        **TD3_HOST, "detector": "rnd", "detector_kwargs": {"atanh_actions": True}, "weight_fn": "none", "actor_penalty": 0.1,
    },
}  # fmt: skip


def run_folder(output: Path, dataset_id: str, variant: str, seed: int) -> Path:
    return output / dataset_id.replace("/", "_") / f"{variant.replace(' ', '_')}_seed{seed}"


def dataset_ids(dataset_id: str) -> str | list[str]:
    """:return: The Minari id(s) to load: medium-expert is medium and expert together"""
    if dataset_id.endswith("/medium-expert-v0"):
        prefix = dataset_id.removesuffix("medium-expert-v0")
        return [f"{prefix}medium-v0", f"{prefix}expert-v0"]
    return dataset_id


def train_one(
    output: Path, dataset_id: str, variant: str, seed: int, n_timesteps: int, eval_freq: int, eval_episodes: int
) -> dict:
    """Runs in a fresh process: train one variant, evaluate it along the way, return its summary."""
    th.set_num_threads(1)
    folder = run_folder(output, dataset_id, variant, seed)
    folder.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    kwargs = dict(VARIANTS[variant])
    algo = ALGOS[kwargs.pop("algo", "rlad_sac")]
    buffer = OfflineReplayBuffer.from_minari(dataset_ids(dataset_id), device="cpu", **kwargs.pop("dataset_kwargs", {}))
    model = algo("MlpPolicy", dataset=buffer, seed=seed, batch_size=256, **kwargs)
    model.set_logger(configure(str(folder), ["csv"]))
    callback = OfflineEvalCallback(buffer, eval_freq=eval_freq, n_eval_episodes=eval_episodes, log_path=str(folder), verbose=0)
    callback.eval_env.seed(seed)
    diverged = None
    try:
        model.learn(n_timesteps, callback=callback, log_interval=1000)
    except DivergenceError as error:
        diverged = str(error)
    evaluations = folder / "evaluations.npz"
    scores = np.load(evaluations)["normalized_scores"].mean(axis=1) if evaluations.exists() else np.array([np.nan])
    progress = pd.read_csv(folder / "progress.csv")
    summary = {
        "dataset": dataset_id,
        "variant": variant,
        "seed": seed,
        "last": float(scores[-1]),
        "best": float(scores.max()),
        "diverged": diverged,
        "final_mean_q": float(progress["train/mean_q"].dropna().iloc[-1]) if "train/mean_q" in progress else None,
        "final_ent_coef": float(progress["train/ent_coef"].dropna().iloc[-1]) if "train/ent_coef" in progress else None,
        "seconds": time.perf_counter() - start,
    }
    write_text(folder / "result.json", json.dumps(summary))
    return summary


def aggregate(summaries: list[dict]) -> pd.DataFrame:
    """:return: last and best normalized score, mean +- std (ddof=0, as CORL) over seeds, per dataset and variant"""
    frame = pd.DataFrame(summaries)
    frame["diverged"] = frame.get("diverged", pd.Series(None, index=frame.index)).notna()
    grouped = frame.groupby(["dataset", "variant"], sort=False)
    statistics = {f"{score}_{name}": (score, function) for score in ("last", "best") for name, function in
                  (("mean", "mean"), ("std", lambda values: values.std(ddof=0)))}  # fmt: skip
    columns = {"seeds": ("seed", "count"), "diverged": ("diverged", "sum")}
    for name in ("final_mean_q", "final_ent_coef"):
        if name in frame:
            columns[name] = (name, "mean")
    return grouped.agg(**statistics, **columns).reset_index()


def markdown(table: pd.DataFrame) -> str:
    lines = ["| dataset | variant | last | best | diverged | final mean Q | final ent_coef |", "|---|---|---|---|---|---|---|"]
    for row in table.itertuples():
        last, best = f"{row.last_mean:.1f} +- {row.last_std:.1f}", f"{row.best_mean:.1f} +- {row.best_std:.1f}"
        diagnostics = [f"{getattr(row, name, float('nan')):.3g}" for name in ("final_mean_q", "final_ent_coef")]
        diverged = f"{row.diverged}/{row.seeds}"
        lines.append(f"| {row.dataset} | {row.variant} | {last} | {best} | {diverged} | {' | '.join(diagnostics)} |")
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
        for variant in args.variants.split(",")
        for seed in args.seeds.split(",")
        for dataset_id in args.datasets.split(",")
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
    write_text(args.output / "scores.csv", table.to_csv(index=False))
    budget = (
        f"{args.n_timesteps:,} gradient steps, seeds {args.seeds}, "
        f"eval every {args.eval_freq:,} steps x {args.eval_episodes} episodes"
    )
    run_minutes = sum(summary["seconds"] for summary in done) / 60
    text = (
        f"{markdown(table)}\n\nBudget: {budget}. {len(done)} runs took {run_minutes:.1f} min of process time "
        f"in all; this invocation ran {len(todo)} of them in {wall / 60:.1f} min on {args.workers} workers.\n"
    )
    write_text(args.output / "scores.md", text)
    print(text)


if __name__ == "__main__":
    main()
