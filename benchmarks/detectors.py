"""
Detector benchmark: fit time, scoring time per 256 batch against one SB3 SAC gradient step (same run),
and detection AUROC on the mini-d4rl medium datasets. A detector is given as its
registered name with input options after a colon: ``deep_svdd``, ``deep_svdd:residual`` (``action_features="residual"``),
``deep_svdd:atanh`` (``atanh_actions=True``), ``deep_svdd:residual,atanh`` (both).

A second table puts the detectors next to the best score there is, on the expert datasets, whose behaviour
policy is known (the online SAC agents in ``--policies``): ``-log pi(a|s)`` under that policy. Both tables repeat
(b) with every action clipped to +-0.99 before scoring: (b)'s clipped noise puts many action coordinates exactly
at a bound, where no dataset action is, and that column shows what is left once a scorer cannot see it.

    MINARI_DATASETS_PATH=/path/to/datasets python benchmarks/detectors.py [--envs hopper halfcheetah] [--skip-1m]

Writes ``benchmarks/results/detectors.json`` and prints markdown tables.
"""

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.distributions import SquashedDiagGaussianDistribution
from stable_baselines3.common.logger import configure

from sb3_rlad import OfflineReplayBuffer
from sb3_rlad.common.files import write_text
from sb3_rlad.detectors import BaseDetector, make_detector
from sb3_rlad.detectors.evaluation import Scorer, detection_auroc

BATCH_SIZE = 256
RESULTS = Path(__file__).parent / "results" / "detectors.json"
DEFAULT_DETECTORS = [
    *(f"{name}{options}" for name in ("deep_svdd", "dagmm") for options in ("", ":atanh", ":residual", ":residual,atanh")),
    *(f"{name}{options}" for name in ("action_density", "vae", "rnd") for options in ("", ":atanh")),
]
LABELS = {"deep_svdd": "Deep SVDD", "dagmm": "DAGMM", "action_density": "ActionDensity", "vae": "VAE", "rnd": "RND"}
# (b) once more with every action clipped to this bound before scoring
CLIP_CHECK_BOUND = 0.99
OPTIONS: dict[str, dict[str, Any]] = {"residual": {"action_features": "residual"}, "atanh": {"atanh_actions": True}}


class BehaviourPolicy:
    """``-log pi(a|s)`` under the SB3 SAC policy that generated a dataset: the score detectors approximate."""

    def __init__(self, path: Path) -> None:
        self.actor = SAC.load(path, device="cpu").actor
        distribution = self.actor.action_dist
        assert isinstance(distribution, SquashedDiagGaussianDistribution)
        self.distribution: SquashedDiagGaussianDistribution = distribution

    @th.no_grad()
    def score(self, observations: th.Tensor, actions: th.Tensor) -> th.Tensor:
        mean, log_std, _ = self.actor.get_action_dist_params(observations)
        return -self.distribution.proba_distribution(mean, log_std).log_prob(actions)


class ClippedActions:
    """A scorer that clips every action to +-``bound`` first: hides which actions sit exactly at a bound, as
    (b)'s clipped noise puts many coordinates where no dataset action is."""

    def __init__(self, scorer: Scorer, bound: float) -> None:
        self.scorer = scorer
        self.bound = bound

    def score(self, observations: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return self.scorer.score(observations, actions.clamp(-self.bound, self.bound))


def make_spec(spec: str) -> BaseDetector:
    """A detector from ``name[:option,...]`` (options: the keys of ``OPTIONS``)."""
    name, _, options = spec.partition(":")
    kwargs: dict[str, Any] = {}
    for option in filter(None, options.split(",")):
        if option not in OPTIONS:
            raise ValueError(f"Unknown detector option {option!r} in {spec!r}: expected one of {sorted(OPTIONS)}")
        kwargs.update(OPTIONS[option])
    return make_detector(name, **kwargs)


def label(spec: str) -> str:
    name, _, options = spec.partition(":")
    return LABELS.get(name, name) + (f" ({options.replace(',', ' + ')})" if options else "")


def auroc_columns(
    scorer: Scorer, held_out: tuple[th.Tensor, th.Tensor], other: tuple[th.Tensor, th.Tensor] | None = None
) -> dict[str, str]:
    """The AUROC columns of a row: (a), (b), (c) when ``other`` is given, and (b) with the actions clipped."""
    aurocs = detection_auroc(scorer, *held_out, other=other)
    clipped_noisy_auroc = detection_auroc(ClippedActions(scorer, CLIP_CHECK_BOUND), *held_out)["noisy"]
    columns = {"AUROC (a) random": f"{aurocs['random']:.3f}", "(b) noisy 0.3": f"{aurocs['noisy']:.3f}"}
    if other is not None:
        columns["(c) expert"] = f"{aurocs['other']:.3f}"
    return columns | {f"(b) clipped to +-{CLIP_CHECK_BOUND}": f"{clipped_noisy_auroc:.3f}"}


def fit_spec(spec: str, buffer: OfflineReplayBuffer, n_fit: int, fit_threads: int) -> tuple[BaseDetector, float]:
    """Fit on the first ``n_fit`` pairs with ``fit_threads`` threads; return the detector and the fit seconds."""
    th.set_num_threads(fit_threads)
    start = time.perf_counter()
    detector = make_spec(spec).fit((buffer.observations[:n_fit], buffer.actions[:n_fit]), seed=0, device="cpu")
    seconds = time.perf_counter() - start
    th.set_num_threads(1)
    return detector, seconds


def seconds_per_call(function, n_calls: int = 300) -> float:
    """Mean wall time of ``function()`` after a warm-up."""
    for _ in range(20):
        function()
    start = time.perf_counter()
    for _ in range(n_calls):
        function()
    return (time.perf_counter() - start) / n_calls


def sac_step_seconds(buffer: OfflineReplayBuffer, n_steps: int = 200) -> float:
    """Seconds per ``SAC.train()`` gradient step (batch 256, default network) on transitions of the dataset."""
    model = SAC("MlpPolicy", buffer.make_env(), batch_size=BATCH_SIZE, device="cpu", seed=0)
    model.set_logger(configure(None, []))
    observations, actions = buffer.observations[:5000].numpy(), buffer.actions[:5000].numpy()
    assert model.replay_buffer is not None
    for index in range(len(observations) - 1):
        model.replay_buffer.add(observations[index], observations[index + 1], actions[index], np.zeros(1), np.zeros(1), [{}])
    model.train(gradient_steps=10, batch_size=BATCH_SIZE)
    start = time.perf_counter()
    model.train(gradient_steps=n_steps, batch_size=BATCH_SIZE)
    return (time.perf_counter() - start) / n_steps


def score_seconds(detector: BaseDetector, buffer: OfflineReplayBuffer) -> float:
    observations, actions = buffer.observations[:BATCH_SIZE].contiguous(), buffer.actions[:BATCH_SIZE].contiguous()
    with th.no_grad():
        return seconds_per_call(lambda: detector.score(observations, actions))


def benchmark_env(env: str, detectors: list[str], fit_threads: int) -> list[dict]:
    medium = OfflineReplayBuffer.from_minari(f"mini-d4rl/{env}/medium-v0", device="cpu")
    expert = OfflineReplayBuffer.from_minari(f"mini-d4rl/{env}/expert-v0", device="cpu")
    n_fit = medium.size() - medium.size() // 10
    th.set_num_threads(1)
    sac_seconds = sac_step_seconds(medium)
    held_out = (medium.observations[n_fit:], medium.actions[n_fit:])
    rows = []
    for spec in detectors:
        detector, fit_seconds = fit_spec(spec, medium, n_fit, fit_threads)
        columns = auroc_columns(detector, held_out, other=(expert.observations, expert.actions))
        seconds = score_seconds(detector, medium)
        rows.append(
            {
                "dataset": f"{env}/medium",
                "detector": label(spec),
                "pairs x dim": f"{n_fit:,} x {detector.input_dim}",
                "fit s": f"{fit_seconds:.1f}",
                "score ms/256": f"{1e3 * seconds:.3f}",
                "SAC step ms": f"{1e3 * sac_seconds:.1f}",
                "score/step": f"{100 * seconds / sac_seconds:.1f}%",
                **columns,
            }
        )
        print(rows[-1], flush=True)
    return rows


def expert_rows(env: str, detectors: list[str], policies: Path, fit_threads: int) -> list[dict]:
    """AUROC (a) and (b) on held-out expert pairs: the detectors fitted on the other 90%, and the behaviour policy."""
    (policy_path,) = sorted(policies.glob(f"{env}-*.zip"))
    expert = OfflineReplayBuffer.from_minari(f"mini-d4rl/{env}/expert-v0", device="cpu")
    n_fit = expert.size() - expert.size() // 10
    held_out = (expert.observations[n_fit:], expert.actions[n_fit:])
    scorers: dict[str, Scorer] = {f"behaviour policy ({policy_path.name})": BehaviourPolicy(policy_path)}
    scorers.update({label(spec): fit_spec(spec, expert, n_fit, fit_threads)[0] for spec in detectors})
    rows = []
    for name, scorer in scorers.items():
        rows.append({"dataset": f"{env}/expert", "scorer": name, **auroc_columns(scorer, held_out)})
        print(rows[-1], flush=True)
    return rows


def print_table(rows: list[dict]) -> None:
    print("| " + " | ".join(rows[0]) + " |")
    print("|" + "---|" * len(rows[0]))
    for row in rows:
        print("| " + " | ".join(row.values()) + " |")


def million_pair_fit_seconds(fit_threads: int) -> float:
    """Deep SVDD fit with default settings on 1M x 23 pairs (halfcheetah medium tiled 10x with small jitter)."""
    medium = OfflineReplayBuffer.from_minari("mini-d4rl/halfcheetah/medium-v0", device="cpu")
    generator = th.Generator().manual_seed(0)
    inputs = th.cat((medium.observations, medium.actions), dim=1).repeat(10, 1)[:1_000_000]
    inputs += 0.01 * th.randn(inputs.shape, generator=generator) * inputs.std(dim=0)
    obs_dim = medium.observations.shape[1]
    th.set_num_threads(fit_threads)
    start = time.perf_counter()
    make_detector("deep_svdd").fit((inputs[:, :obs_dim], inputs[:, obs_dim:]), seed=0, device="cpu")
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["hopper", "halfcheetah"])
    parser.add_argument("--detectors", nargs="+", default=DEFAULT_DETECTORS, help="name[:residual,atanh]")
    parser.add_argument("--fit-threads", type=int, default=2)
    parser.add_argument("--policies", type=Path, help="folder of the SB3 SAC agents that made the datasets (<env>-*.zip)")
    parser.add_argument("--skip-expert", action="store_true", help="skip the expert datasets' table")
    parser.add_argument("--skip-1m", action="store_true", help="skip the 1M x 23 Deep SVDD fit timing")
    parser.add_argument("-o", "--output", type=Path, default=RESULTS, help=f"results file (default {RESULTS})")
    args = parser.parse_args()
    if args.policies is None and not args.skip_expert:
        parser.error("the expert table needs --policies FOLDER (the SB3 SAC agents that made the datasets), or --skip-expert")
    rows = [row for env in args.envs for row in benchmark_env(env, args.detectors, args.fit_threads)]
    result: dict = {"rows": rows, "fit_threads": args.fit_threads, "score_threads": 1, "cpu_count": os.cpu_count()}
    if not args.skip_expert:
        result["expert_rows"] = [
            row for env in args.envs for row in expert_rows(env, args.detectors, args.policies, args.fit_threads)
        ]
    print_table(rows)
    if not args.skip_expert:
        print_table(result["expert_rows"])
    if not args.skip_1m:
        seconds = million_pair_fit_seconds(args.fit_threads)
        result["deep_svdd_1m_x_23_fit_s"] = round(seconds, 1)
        print(f"Deep SVDD fit on 1,000,000 x 23 pairs ({args.fit_threads} threads): {seconds:.1f} s")
    write_text(args.output, json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
