"""
Latency of one action from an exported policy: onnxruntime, TorchScript and ``model.predict()``.

Usage: ``python benchmarks/export_latency.py [--algos sac,td3_bc,iql,bear] [--repeats 2000] [--threads 1]``

Each algorithm's policy at its default size (256x256 MLPs), on HalfCheetah shapes (17-dim observations, 6-dim
actions) with standardized observations, so that the graph holds the standardization and the action unscaling.
The graphs are written by :func:`sb3_rlad.export_policy` to a temporary folder and each path is timed on one raw
observation at a time (batch 1), after 100 warm-up calls: the median and the 99th percentile in microseconds.
BEAR's graph takes the standard normal draws of its sampled actions as an input: they are drawn (numpy, torch)
inside the timed call. Prints the table as reST, with the command, versions and commit that made it.
"""

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort
import torch as th
from gymnasium import spaces

from sb3_rlad import BEAR, OfflineReplayBuffer, export_policy
from sb3_rlad.benchmark import made_by
from sb3_rlad.zoo.algos import ALGOS

OBS_DIM, ACTION_DIM = 17, 6
WARMUP = 100


def random_data(n: int = 5000) -> OfflineReplayBuffer:
    """:return: Random transitions of HalfCheetah's shapes, observations standardized (off-centre and scaled)"""
    rng = np.random.default_rng(0)
    observations = (3.0 + 2.0 * rng.normal(size=(n, OBS_DIM))).astype(np.float32)
    truncations = np.zeros(n, dtype=bool)
    truncations[999::1000] = True
    return OfflineReplayBuffer.from_arrays(
        observations=observations,
        next_observations=observations + 0.01,
        actions=rng.uniform(-1, 1, size=(n, ACTION_DIM)),
        rewards=rng.normal(size=n),
        terminations=np.zeros(n, dtype=bool),
        truncations=truncations,
        observation_space=spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32),
        action_space=spaces.Box(-1, 1, (ACTION_DIM,), np.float32),
        env_id="HalfCheetah-v5",
        device="cpu",
        normalize_observations=True,
    )


def latencies(act: Callable[[np.ndarray], Any], observations: np.ndarray, repeats: int) -> np.ndarray:
    """:return: The time of each of ``repeats`` calls of ``act`` on one observation, in microseconds"""
    for observation in observations[:WARMUP]:
        act(observation)
    times = np.empty(repeats)
    for index in range(repeats):
        observation = observations[index % len(observations)]
        start = time.perf_counter_ns()
        act(observation)
        times[index] = (time.perf_counter_ns() - start) / 1000
    return times


def paths(model: Any, folder: Path, threads: int) -> dict[str, Callable[[np.ndarray], Any]]:
    """:return: The three ways to act on one raw observation: onnxruntime, TorchScript, predict()"""
    options = ort.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads = threads, 1
    session = ort.InferenceSession(export_policy(model, folder / "policy.onnx"), options, providers=["CPUExecutionProvider"])
    graph: Any = th.jit.load(export_policy(model, folder / "policy.pt", format="torchscript"))
    noise_shape = (1, model.policy.n_eval_samples, ACTION_DIM) if isinstance(model, BEAR) else None

    def onnxruntime(observation: np.ndarray) -> Any:
        inputs = {"observation": observation[None]}
        if noise_shape is not None:
            inputs["noise"] = np.random.standard_normal(noise_shape).astype(np.float32)
        return session.run(None, inputs)[0][0]

    def torchscript(observation: np.ndarray) -> Any:
        with th.inference_mode():
            inputs = [th.as_tensor(observation[None])]
            if noise_shape is not None:
                inputs.append(th.randn(noise_shape))
            return graph(*inputs)[0].numpy()

    def predict(observation: np.ndarray) -> Any:
        return model.predict(observation, deterministic=True)[0]

    return {"onnxruntime": onnxruntime, "TorchScript": torchscript, "predict()": predict}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", default="sac,td3_bc,iql,bear", help="Comma-separated --algo names")
    parser.add_argument("--repeats", type=int, default=2000, help="Timed calls per path")
    parser.add_argument("--threads", type=int, default=1, help="torch and onnxruntime threads")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    buffer = random_data()
    observations = np.random.default_rng(1).normal(3.0, 2.0, (1000, OBS_DIM)).astype(np.float32)
    rows = []
    for name in args.algos.split(","):
        model = ALGOS[name]("MlpPolicy", dataset=buffer, seed=0, device="cpu")
        with tempfile.TemporaryDirectory() as folder:
            for label, act in paths(model, Path(folder), args.threads).items():
                times = latencies(act, observations, args.repeats)
                rows.append((name, label, f"{np.median(times):.0f}", f"{np.percentile(times, 99):.0f}"))
    print_table([("algorithm", "path", "median (us)", "p99 (us)"), *rows])
    print(made_by(["python", "benchmarks/export_latency.py", *sys.argv[1:]]))
    print(f"onnxruntime {ort.__version__}, PyTorch {th.__version__}, {args.threads} thread(s)")


def print_table(rows: list[tuple[str, ...]]) -> None:
    """Print the rows, the first one the header, as a reST simple table."""
    widths = [max(len(row[column]) for row in rows) for column in range(len(rows[0]))]
    rule = "  ".join("=" * width for width in widths)
    lines = ["  ".join(text.ljust(width) for text, width in zip(row, widths, strict=True)).rstrip() for row in rows]
    print("\n".join([rule, lines[0], rule, *lines[1:], rule]))


if __name__ == "__main__":
    main()
