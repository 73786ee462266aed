"""
Loading time, memory and sampling speed of OfflineReplayBuffer.

Usage: ``MINARI_DATASETS_PATH=/path/to/datasets python benchmarks/offline_buffer.py [--transitions 1000000]``

Cases: every local ``mini-d4rl`` dataset and medium-expert (medium + expert), plus a synthetic
HalfCheetah-shaped dataset of ``--transitions`` steps written once as a Minari dataset and as a
D4RL HDF5 file in a temporary folder. Each load runs in a fresh process so its memory figures are its own.
Writes ``benchmarks/results/offline_buffer.json`` and prints a markdown table.
"""

import argparse
import json
import multiprocessing
import os
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Any

import h5py
import minari
import numpy as np
import torch as th
from gymnasium import spaces
from minari.data_collector import EpisodeBuffer
from stable_baselines3.common.buffers import ReplayBuffer

from sb3_rlad import OfflineReplayBuffer
from sb3_rlad.common.files import write_text

RESULTS = Path(__file__).parent / "results" / "offline_buffer.json"
OBS_DIM, ACTION_DIM, EPISODE_LENGTH = 17, 6, 1000
BATCH_SIZE, SAMPLE_CALLS = 256, 2000


def time_sampling(buffer: OfflineReplayBuffer | ReplayBuffer) -> float:
    """:return: Microseconds per ``sample(256)``"""
    for _ in range(100):
        buffer.sample(BATCH_SIZE)
    start = time.perf_counter()
    for _ in range(SAMPLE_CALLS):
        buffer.sample(BATCH_SIZE)
    return (time.perf_counter() - start) / SAMPLE_CALLS * 1e6


def measure_load(kind: str, source: Any, minari_root: str) -> dict[str, Any]:
    """
    Runs in a fresh process: load ``source``, return timings and memory.

    Memory is what tracemalloc sees of numpy's allocations (the buffer's tensor shares numpy's memory):
    held after loading, and the peak while loading.
    """
    os.environ["MINARI_DATASETS_PATH"] = minari_root
    th.set_num_threads(1)
    tracemalloc.start()
    start = time.perf_counter()
    if kind == "minari":
        buffer = OfflineReplayBuffer.from_minari(source, device="cpu")
    else:
        buffer = OfflineReplayBuffer.from_d4rl_hdf5(source, device="cpu")
    load_s = time.perf_counter() - start
    held_bytes, peak_bytes = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    obs_dim, action_dim = buffer.obs_shape[0], buffer.action_dim
    raw_bytes = buffer.size() * (2 * obs_dim + action_dim + 2) * 4
    return {
        "dataset": source if isinstance(source, str) else " + ".join(source),
        "source": kind,
        "transitions": buffer.size(),
        "load_s": round(load_s, 2),
        "buffer_mib": round(buffer.nbytes / 2**20, 1),
        "held_mib": round(held_bytes / 2**20, 1),
        "held_vs_raw_float32": round(held_bytes / raw_bytes, 3),
        "peak_load_mib": round(peak_bytes / 2**20, 1),
        "sample_us": round(time_sampling(buffer), 1),
    }


def sb3_sampling_us(n_transitions: int) -> float:
    """SB3's own ReplayBuffer (numpy storage, copy to torch per batch) on the same shapes."""
    obs_space = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
    action_space = spaces.Box(-1, 1, (ACTION_DIM,), np.float32)
    buffer = ReplayBuffer(n_transitions, obs_space, action_space, device="cpu")
    buffer.pos, buffer.full = 0, True
    return round(time_sampling(buffer), 1)


def write_synthetic(root: Path, n_transitions: int) -> tuple[str, Path]:
    """Write a HalfCheetah-shaped dataset as Minari (under ``root``) and as D4RL HDF5; return the id and path."""
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    rng = np.random.default_rng(0)
    n_episodes = n_transitions // EPISODE_LENGTH
    episodes, observations, actions = [], [], []
    for episode_id in range(n_episodes):
        obs = rng.normal(size=(EPISODE_LENGTH + 1, OBS_DIM))
        act = rng.uniform(-1, 1, size=(EPISODE_LENGTH, ACTION_DIM)).astype(np.float32)
        truncations = np.zeros(EPISODE_LENGTH, dtype=bool)
        truncations[-1] = True
        episodes.append(
            EpisodeBuffer(
                id=episode_id,
                observations=obs,
                actions=act,
                rewards=list(rng.normal(size=EPISODE_LENGTH)),
                terminations=[False] * EPISODE_LENGTH,
                truncations=list(truncations),
            )
        )
        observations.append(obs[:-1])
        actions.append(act)
    dataset_id = f"bench/halfcheetah/synthetic-{n_transitions}-v0"
    minari.create_dataset_from_buffers(dataset_id, episodes, env="HalfCheetah-v5", ref_min_score=0.0, ref_max_score=1.0)
    path = root / "halfcheetah_synthetic-v2.hdf5"
    timeouts = np.zeros(n_episodes * EPISODE_LENGTH, dtype=bool)
    timeouts[EPISODE_LENGTH - 1 :: EPISODE_LENGTH] = True
    with h5py.File(path, "w") as file:
        file["observations"] = np.concatenate(observations).astype(np.float32)
        file["next_observations"] = np.concatenate([episode.observations[1:] for episode in episodes]).astype(np.float32)
        file["actions"] = np.concatenate(actions)
        file["rewards"] = np.concatenate([episode.rewards for episode in episodes]).astype(np.float32)
        file["terminals"] = np.zeros_like(timeouts)
        file["timeouts"] = timeouts
    return dataset_id, path


def markdown_table(rows: list[dict[str, Any]]) -> str:
    header = list(rows[0])
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(row[key]) for key in header) + " |" for row in rows]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--transitions", type=int, default=1_000_000, help="size of the synthetic dataset")
    args = parser.parse_args()

    shared_root = os.environ.get("MINARI_DATASETS_PATH", "")
    local_ids = sorted(i for i in minari.list_local_datasets() if i.startswith("mini-d4rl/")) if shared_root else []
    cases: list[tuple[str, Any, str]] = [("minari", dataset_id, shared_root) for dataset_id in local_ids]
    for env in ("hopper", "halfcheetah"):
        if f"mini-d4rl/{env}/medium-v0" in local_ids and f"mini-d4rl/{env}/expert-v0" in local_ids:
            cases.append(("minari", [f"mini-d4rl/{env}/medium-v0", f"mini-d4rl/{env}/expert-v0"], shared_root))

    context = multiprocessing.get_context("spawn")
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        dataset_id, hdf5_path = write_synthetic(Path(tmp), args.transitions)
        print(f"wrote the synthetic {args.transitions:,}-transition dataset in {time.perf_counter() - start:.1f} s")
        cases += [("minari", dataset_id, tmp), ("d4rl_hdf5", str(hdf5_path), tmp)]
        rows = []
        for case in cases:
            with context.Pool(1) as pool:
                rows.append(pool.apply(measure_load, case))
            print(rows[-1])

    result = {
        "rows": rows,
        "sb3_replay_buffer_sample_us": sb3_sampling_us(args.transitions),
        "torch_threads": 1,
        "cpu_count": os.cpu_count(),
    }
    write_text(RESULTS, json.dumps(result, indent=2))
    print(markdown_table(rows))
    print(
        f"SB3 ReplayBuffer.sample({BATCH_SIZE}) on {args.transitions:,} transitions: "
        f"{result['sb3_replay_buffer_sample_us']} us"
    )


if __name__ == "__main__":
    main()
