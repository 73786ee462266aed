"""
The main job on the embedded default: offline SAC vs RLADSAC (Deep SVDD, DAGMM) on random-policy Pendulum-v1.

The paper's section 5.2 setting: the dataset comes from a uniform-random policy, so a learner that
trusts bootstraps from actions the data never took overestimates them. Run ``python -m sb3_rlad``.
"""

import argparse
import time
from collections.abc import Sequence
from typing import Any

import pandas as pd
import torch as th
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.datasets import PENDULUM_DATASET_ID, ensure_pendulum_dataset
from sb3_rlad.rlad_sac import RLADSAC

VARIANTS: dict[str, dict[str, Any]] = {
    "offline SAC": {"weight_fn": "none"},
    "RLADSAC Deep SVDD": {"detector": "deep_svdd"},
    "RLADSAC DAGMM": {"detector": "dagmm"},
}


def load_pendulum() -> OfflineReplayBuffer:
    """:return: The embedded Pendulum dataset, built first if it is not in the Minari root"""
    ensure_pendulum_dataset([PENDULUM_DATASET_ID])
    return OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID)


def bootstrap_weight(model: RLADSAC, buffer: OfflineReplayBuffer, n_samples: int = 10_000) -> float:
    """
    :param model: A trained model
    :param buffer: Its dataset
    :param n_samples: Dataset transitions to average over
    :return: Mean weight of (s', a' ~ pi(s')) under the model's detector (1 without a detector)
    """
    if model.detector is None:
        return 1.0
    next_observations = buffer.sample(n_samples).next_observations
    with th.no_grad():
        next_actions, _ = model.actor.action_log_prob(next_observations)
    return float(model.bootstrap_weights(next_observations, next_actions).mean())  # type: ignore[union-attr]


def run(n_steps: int, seed: int, eval_episodes: int, detector_epochs: int | None = None, verbose: int = 0) -> pd.DataFrame:
    """
    Train and evaluate every variant on the same dataset.

    :param n_steps: Gradient steps per variant
    :param seed: Seed of the models and the evaluation env
    :param eval_episodes: Deterministic evaluation episodes per variant
    :param detector_epochs: Epochs of each detector training phase (None: the detector's default)
    :param verbose: Verbosity of the models
    :return: One row per variant: return mean and std, normalized score, mean bootstrap weight, seconds
    """
    buffer = load_pendulum()
    print(buffer.describe())
    rows = []
    for name, kwargs in VARIANTS.items():
        start = time.perf_counter()
        fit_kwargs = {} if detector_epochs is None else {"epochs": detector_epochs}
        settings: dict[str, Any] = {"seed": seed, "verbose": verbose, "setting": "paper", "detector_fit_kwargs": fit_kwargs}
        model = RLADSAC("MlpPolicy", dataset=buffer, **settings, **kwargs)
        model.learn(n_steps)
        env = Monitor(buffer.make_env())
        env.reset(seed=seed)
        returns, _ = evaluate_policy(model, env, n_eval_episodes=eval_episodes, return_episode_rewards=True)
        returns_series = pd.Series(returns, dtype=float)
        rows.append(
            {
                "variant": name,
                "return": returns_series.mean(),
                "return_std": returns_series.std(ddof=0),
                "normalized_score": buffer.normalized_score(returns_series.mean()),
                "mean_bootstrap_weight": bootstrap_weight(model, buffer),
                "seconds": time.perf_counter() - start,
            }
        )
        print(f"{name}: return {rows[-1]['return']:.1f} in {rows[-1]['seconds']:.0f} s")
    return pd.DataFrame(rows).set_index("variant")


def main(argv: Sequence[str] | None = None) -> None:
    """
    :param argv: Command-line arguments (default: ``sys.argv[1:]``)
    """
    parser = argparse.ArgumentParser(prog="python -m sb3_rlad", description=__doc__)
    parser.add_argument("-n", "--n-timesteps", type=int, default=5000, help="gradient steps per variant (default 5000)")
    parser.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    parser.add_argument("--eval-episodes", type=int, default=10, help="evaluation episodes (default 10)")
    parser.add_argument("--detector-epochs", type=int, help="epochs of each detector training phase (default: theirs)")
    parser.add_argument("--verbose", type=int, default=0, help="verbosity of the models (default 0)")
    args = parser.parse_args(argv)
    counts = {"-n/--n-timesteps": args.n_timesteps, "--eval-episodes": args.eval_episodes,
              "--detector-epochs": args.detector_epochs}  # fmt: skip
    for flag, count in counts.items():
        if count is not None and count < 1:
            parser.error(f"{flag} must be a whole number >= 1, got {count}")
    table = run(args.n_timesteps, args.seed, args.eval_episodes, args.detector_epochs, args.verbose)
    print(f"\nPendulum-v1, random-policy dataset, {args.n_timesteps} gradient steps, {args.eval_episodes} episodes:")
    print(table.to_string(float_format=lambda value: f"{value:.2f}"))
