"""
Gradient steps per second of SB3's SAC and of every offline algorithm here (eager, and compiled where the
algorithm has the path), on the same data and network sizes.

Usage: ``MINARI_DATASETS_PATH=/path/to/datasets python benchmarks/throughput.py [--threads 1] [--steps 500]``

Batch 256, 256x256 MLPs, HalfCheetah shapes (17-dim observations, 6-dim actions): the
``mini-d4rl/halfcheetah/medium-v0`` dataset when it is there, else random data of the same shapes.
Every variant runs ``train(gradient_steps=steps)`` in one call after a warm-up of 50 steps, ``--repeats`` times
interleaved; the table shows the median, and the warm-up's time (for the compiled variants mostly the
compilation: run it with an empty ``TORCHINDUCTOR_CACHE_DIR`` for the cold compile time, then again for the
warm one). Writes ``benchmarks/results/throughput_<threads>threads.json``.
"""

import argparse
import json
import re
import resource
import statistics
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import minari
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.logger import configure

from sb3_rlad import (
    BC,
    BEAR,
    CQL,
    IQL,
    RLADBEAR,
    RLADCQL,
    RLADSAC,
    RLADTD3,
    RLADTQC,
    TD3BC,
    GaussianBC,
    OfflineCrossQ,
    OfflineReplayBuffer,
    OfflineSAC,
    OfflineTD3,
    RLADCrossQ,
)
from sb3_rlad.common.files import write_text
from sb3_rlad.common.mixed_buffer import MixedReplayBuffer
from sb3_rlad.common.offline import OfflineAlgorithm
from sb3_rlad.detectors import DAGMM, ActionDensity, DeepSVDD
from sb3_rlad.tqc import OfflineTQC

DATASET_ID = "mini-d4rl/halfcheetah/medium-v0"
RESULTS = Path(__file__).parent / "results"
POLICY_KWARGS = {"net_arch": [256, 256]}
BATCH_SIZE = 256
BASELINE = "SB3 SAC.train()"
TORCH_OPTIMIZER_STEP = "OfflineSAC torch.optim step"
# The variants also measured on a fine-tuning batch (finetune(): half the batch from the online transitions)
FINETUNE_ROWS = ("OfflineSAC", "RLADSAC recommended setting")


def load_data() -> OfflineReplayBuffer:
    if DATASET_ID in minari.list_local_datasets():
        return OfflineReplayBuffer.from_minari(DATASET_ID, device="cpu")
    rng = np.random.default_rng(0)
    n = 100_000
    observations = rng.normal(size=(n, 17)).astype(np.float32)
    truncations = np.zeros(n, dtype=bool)
    truncations[999::1000] = True
    return OfflineReplayBuffer.from_arrays(
        observations=observations,
        next_observations=observations + 0.01,
        actions=rng.uniform(-1, 1, size=(n, 6)),
        rewards=rng.normal(size=n),
        terminations=np.zeros(n, dtype=bool),
        truncations=truncations,
        observation_space=spaces.Box(-np.inf, np.inf, (17,), np.float32),
        action_space=spaces.Box(-1, 1, (6,), np.float32),
        env_id="HalfCheetah-v5",
        device="cpu",
    )


def make_variants(buffer: OfflineReplayBuffer, only: str | None = None) -> dict[str, Callable[[int], None]]:
    """
    Each variant: a function doing n gradient steps (eager, then compiled where the algorithm has the path; the
    rows of :data:`FINETUNE_ROWS` also on a fine-tuning batch, half from online transitions).

    :param only: Keep the variants whose label contains one of these comma-separated texts (and SB3's SAC, the
        baseline)
    """
    sac = SAC("MlpPolicy", buffer.make_env(), batch_size=BATCH_SIZE, policy_kwargs=dict(POLICY_KWARGS), seed=0, device="cpu")
    sac.replay_buffer = buffer
    sac.set_logger(configure(None, []))
    variants: dict[str, Callable[[int], None]] = {BASELINE: partial(sac.train, batch_size=BATCH_SIZE)}
    svdd = DeepSVDD().fit(buffer, epochs=1, seed=0, device="cpu")
    density = ActionDensity(atanh_actions=True).fit(buffer, epochs=1, seed=0, device="cpu")
    penalties = {"detector": density, "weight_fn": "none", "actor_penalty": 0.1, "target_penalty": 0.1}
    # zoo_configs/rlad_sac.yml's default entry (its observation standardization costs nothing per step)
    recommended = {"detector": density, "weight_fn": "none", "actor_penalty": 0.1, "ent_coef": 0.05}
    settings: dict[str, tuple[type[OfflineAlgorithm], dict[str, Any]]] = {
        "OfflineSAC": (OfflineSAC, {}),
        # The fused Adam through torch.optim's zero_grad(), backward(), step() instead of its kernel called directly
        TORCH_OPTIMIZER_STEP: (OfflineSAC, {}),
        # The recommended setting without its actor penalty: the reference of the penalty's cost
        "OfflineSAC ent_coef=0.05": (OfflineSAC, {"ent_coef": 0.05}),
        "RLADSAC deep_svdd (paper weights)": (RLADSAC, {"detector": svdd}),
        "RLADSAC dagmm (paper weights)": (RLADSAC, {"detector": DAGMM().fit(buffer, epochs=1, seed=0, device="cpu")}),
        "RLADSAC action_density penalties": (RLADSAC, penalties),
        "RLADSAC recommended setting": (RLADSAC, recommended),
        "OfflineTD3": (OfflineTD3, {}),
        "RLADTD3 action_density penalties": (RLADTD3, penalties),
        "TD3BC": (TD3BC, {}),
        "OfflineTQC": (OfflineTQC, {"policy_kwargs": {**POLICY_KWARGS, "n_quantiles": 25}}),
        "RLADTQC action_density penalties": (RLADTQC, {**penalties, "policy_kwargs": {**POLICY_KWARGS, "n_quantiles": 25}}),
        "OfflineCrossQ": (OfflineCrossQ, {"policy_kwargs": {}}),
        "RLADCrossQ deep_svdd": (RLADCrossQ, {"detector": svdd, "policy_kwargs": {}}),
        "BC": (BC, {}),
        "GaussianBC": (GaussianBC, {}),
        "IQL": (IQL, {}),
        "CQL": (CQL, {}),
        "RLADCQL action_density penalties": (RLADCQL, penalties),
        "BEAR": (BEAR, {"warmup_steps": 0}),
        "RLADBEAR action_density penalties": (RLADBEAR, {**penalties, "warmup_steps": 0}),
    }
    for label, (algo, kwargs) in settings.items():
        for compiled in (False, True) if algo.compilable else (False,):
            model = algo("MlpPolicy", dataset=buffer, batch_size=BATCH_SIZE, seed=0, device="cpu",
                         compile_update=compiled, **{"policy_kwargs": dict(POLICY_KWARGS), **kwargs})  # fmt: skip
            model.set_logger(configure(None, []))
            if label == TORCH_OPTIMIZER_STEP:
                if compiled:
                    continue
                for adam in model._functional_adams:
                    if adam is not None:
                        adam.is_plain_adam = False
            name = f"{label}{', compiled' if compiled else ''}"
            variants[name] = partial(train_on, model, buffer)
            if label in FINETUNE_ROWS:
                variants[f"{name}, fine-tuning batch"] = partial(train_on, model, fine_tuning_buffer(buffer))
    kept = None if only is None else only.split(",")
    return {
        label: step
        for label, step in variants.items()
        if kept is None or label == BASELINE or any(text in label for text in kept)
    }


def train_on(model: OfflineAlgorithm, buffer: OfflineReplayBuffer | MixedReplayBuffer, gradient_steps: int) -> None:
    """``gradient_steps`` steps of ``model`` on batches of ``buffer`` (one model measured on two buffers)."""
    model.replay_buffer = buffer
    model.train(gradient_steps, batch_size=BATCH_SIZE)


def fine_tuning_buffer(buffer: OfflineReplayBuffer, n_online: int = 5000) -> MixedReplayBuffer:
    """:return: The buffer of fine-tuning, half of each batch from ``n_online`` transitions added as an env would"""
    mixed = MixedReplayBuffer(buffer, buffer_size=100_000)
    batch = buffer.sample(n_online)
    for row in range(n_online):
        rows = slice(row, row + 1)
        mixed.add(batch.observations[rows].numpy(), batch.next_observations[rows].numpy(), batch.actions[rows].numpy(),
                  batch.rewards[rows, 0].numpy(), batch.dones[rows, 0].numpy(), [{}])  # fmt: skip
    return mixed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--steps", type=int, default=500, help="gradient steps per measurement")
    parser.add_argument("--repeats", type=int, default=3, help="measurements per variant")
    parser.add_argument(
        "--only", help="measure only the variants whose label contains one of these comma-separated texts (and SB3's SAC)"
    )
    args = parser.parse_args()
    th.set_num_threads(args.threads)

    buffer = load_data()
    variants = make_variants(buffer, args.only)
    timings: dict[str, list[float]] = {label: [] for label in variants}
    warmup_seconds = {}
    for label, step in variants.items():
        start = time.perf_counter()
        step(50)
        warmup_seconds[label] = time.perf_counter() - start
    for _ in range(args.repeats):
        for label, step in variants.items():
            start = time.perf_counter()
            step(args.steps)
            timings[label].append(args.steps / (time.perf_counter() - start))

    baseline = statistics.median(timings[BASELINE])
    rows = []
    for label, values in timings.items():
        speed = statistics.median(values)
        rows.append({"variant": label, "steps_per_s": round(speed, 1), "ms_per_step": round(1000 / speed, 2),
                     "vs_sb3_sac": round(speed / baseline, 2), "warmup_s": round(warmup_seconds[label], 1)})  # fmt: skip
    result = {
        "dataset": buffer.dataset_name,
        "threads": args.threads,
        "steps": args.steps,
        "repeats": args.repeats,
        "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "rows": rows,
    }
    RESULTS.mkdir(exist_ok=True)
    only_slug = "" if args.only is None else "_" + re.sub(r"\W+", "_", args.only).strip("_")
    path = RESULTS / f"throughput_{args.threads}threads{only_slug}.json"
    write_text(path, json.dumps(result, indent=2))

    print(f"{buffer.dataset_name}, batch {BATCH_SIZE}, 256x256, {args.threads} torch thread(s), median of {args.repeats}")
    print("| variant | steps/s | ms/step | vs SB3 SAC | warm-up s |\n|---|---|---|---|---|")
    for row in rows:
        print(f"| {row['variant']} | {row['steps_per_s']} | {row['ms_per_step']} | {row['vs_sb3_sac']} | {row['warmup_s']} |")


if __name__ == "__main__":
    main()
