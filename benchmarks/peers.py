"""
Peer check: this project's BC, TD3BC, ReBRAC, CQL, IQL and BEAR against d3rlpy's implementations of the same
algorithms.

Usage::

    MINARI_DATASETS_PATH=/path/to/datasets python benchmarks/peers.py \\
        --datasets mini-d4rl/hopper/medium-v0 mini-d4rl/halfcheetah/medium-replay-v0 \\
        --algos bc td3_bc cql iql bear --steps 30000 --seeds 0 1 --eval-episodes 10 --jobs 2

Both sides get the same data, budget and evaluation:

- Data: the Minari dataset is loaded with ``OfflineReplayBuffer.from_minari`` and the transforms of the
  algorithm's ``zoo_configs/<algo>.yml`` (TD3BC's observation normalization, a reward scale); d3rlpy gets
  exactly the buffer's transitions (:func:`d3rlpy_arrays`: observations, actions rescaled to [-1, 1],
  transformed rewards, terminations; an episode that does not terminate gets its last next observation as
  an extra row marked ``timeout``, so d3rlpy's ``MDPDataset`` holds the same transitions, no more, no fewer).
- Hyperparameters: ours are the zoo config's; d3rlpy's config is derived from them (:data:`D3RLPY_CONFIGS`):
  batch size, learning rates, gamma, tau, network sizes, the algorithm's own coefficients.
- Budget: ``--steps`` gradient steps on both sides (``learn(steps)``, d3rlpy ``fit(n_steps=steps)``).
- Evaluation: after training, the greedy policy (ours: ``predict(deterministic=True)``; d3rlpy's:
  ``save_policy`` TorchScript, run here, its [-1, 1] actions rescaled to the env's bounds as SB3 does) is
  evaluated in this process by :func:`evaluate`, the protocol of ``python -m sb3_rlad.evaluate``: the
  buffer's env (with its observation normalization), seeded with the run's seed, ``--eval-episodes``
  episodes, D4RL normalized scores.
- Speed: gradient steps per second of the training call alone (networks already built; no dataset
  building, no evaluation), one torch thread on both sides; ``--jobs`` runs share the cores, ours and
  d3rlpy's alike. ``--speed-only`` trains nothing to the end: it times ``--steps`` steps of each side after
  ``--warmup-steps`` (ours eager and compiled, the compilation in the warm-up), one after the other in one
  process, into ``peers_speed.md``.

Verdicts: ``within spread`` when our mean score over seeds lies in d3rlpy's mean +- std (ddof=0, as the
project's tables; with one seed that spread is a point); ``speed`` is our steps/s over d3rlpy's.

Differences that remain (the rest is matched):

- Everywhere: d3rlpy samples a batch transition by transition in Python (ours: one tensor ``index_select``);
  d3rlpy updates the critic before the actor, SB3's SAC-based algorithms update the entropy coefficient first.
- BC, TD3BC: none in the losses or networks (256x256 ReLU MLPs, tanh deterministic actor, Adam).
- ReBRAC: none in the losses or networks (3x256, LayerNorm after each ReLU of the critics, the actor's Q divided
  by its batch mean magnitude); the dataset's next action of an episode's last transition is d3rlpy's zero
  padding row for an episode without termination (ours: the transition's own action).
- CQL: without ``backup_entropy`` d3rlpy's target uses the policy's mean action at s' (ours: a sampled one);
  the fixed-alpha variant is d3rlpy's Lagrange one with alpha' frozen at 1 (``alpha_learning_rate=0``).
  A ``bc_steps`` warm start has no counterpart (refused).
- IQL: the same losses; d3rlpy's Gaussian log-likelihood is of an unsquashed normal around tanh(mean), as ours.
- BEAR: d3rlpy's entropy coefficient is a learned temperature; ``ent_coef=0`` maps to its reproduction's
  fixed 1e-20. The log Lagrange bounds (-5, 10) and the VAE latent size (2 x action_dim) are fixed there.

d3rlpy runs in its own virtual environment (``--venv``, default ``benchmarks/.venv-d3rlpy``), created on
first use with the local CPU torch first, then d3rlpy 2.8.1 (it pins gymnasium 1.0.0), h5py and numpy
(``benchmarks/d3rlpy_runner.py`` is what runs there). Every run's ``result.json`` goes under
``--output``/``runs`` and is reused when run again with the same settings; the table is written
atomically to ``peers.json``, ``peers.csv`` and ``peers.md`` in ``--output`` (``benchmarks/results``).
"""

import argparse
import json
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch as th
from gymnasium import spaces
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_rlad.common.files import write_text
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.zoo.algos import ALGOS
from sb3_rlad.zoo.config import dataset_ids, model_kwargs, plain_data, resolve_hyperparams
from sb3_rlad.zoo.runs import run_slug

BENCHMARKS = Path(__file__).parent
RESULTS = BENCHMARKS / "results"
VENV = BENCHMARKS / ".venv-d3rlpy"
RUNNER = BENCHMARKS / "d3rlpy_runner.py"
D3RLPY_REQUIREMENTS = (["torch==2.13.0"], ["d3rlpy==2.8.1", "h5py", "numpy"])
SIDES = ("ours", "d3rlpy")
THREADS = 1


# Hyperparameters: ours (a resolved zoo config) -> d3rlpy's config


def hidden_units(hyperparams: dict[str, Any], network: str) -> list[int]:
    """
    :param hyperparams: Resolved hyperparameters
    :param network: ``"pi"`` or ``"qf"`` (SB3's ``net_arch`` keys)
    :return: The network's hidden layer sizes
    """
    policy_kwargs = hyperparams.get("policy_kwargs") or {}
    activation = policy_kwargs.get("activation_fn", "ReLU")
    if getattr(activation, "__name__", activation) not in ("ReLU", "nn.ReLU", "th.nn.ReLU"):
        raise ValueError(f"policy_kwargs activation_fn must be ReLU (d3rlpy's encoders use it), got {activation!r}")
    net_arch = policy_kwargs.get("net_arch", [256, 256])
    return list(net_arch[network] if isinstance(net_arch, dict) else net_arch)


def learning_rate(hyperparams: dict[str, Any], key: str = "learning_rate") -> float:
    """:return: The constant learning rate ``hyperparams[key]`` (d3rlpy's configs take no schedule)"""
    value = hyperparams[key]
    if not isinstance(value, int | float):
        raise ValueError(f"{key} must be a constant for the peer check, got {value!r}")
    return float(value)


def bc_config(hyperparams: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """:return: d3rlpy's ``BCConfig`` (deterministic policy, MSE) matching our ``bc``"""
    return "BCConfig", {
        "learning_rate": learning_rate(hyperparams),
        "batch_size": hyperparams["batch_size"],
        "policy_type": "deterministic",
        "encoder_factory": hidden_units(hyperparams, "pi"),
    }


def td3_bc_config(hyperparams: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """:return: d3rlpy's ``TD3PlusBCConfig`` matching our ``td3_bc``"""
    return "TD3PlusBCConfig", {
        **common_kwargs(hyperparams),
        "actor_learning_rate": learning_rate(hyperparams),
        "critic_learning_rate": learning_rate(hyperparams),
        "target_smoothing_sigma": hyperparams["target_policy_noise"],
        "target_smoothing_clip": hyperparams["target_noise_clip"],
        "alpha": hyperparams["alpha"],
        "update_actor_interval": hyperparams["policy_delay"],
    }


def rebrac_config(hyperparams: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """:return: d3rlpy's ``ReBRACConfig`` matching our ``rebrac`` (LayerNorm critic as its reproduction's)"""
    if not hyperparams["normalize_q"]:
        raise ValueError("normalize_q must be True (d3rlpy's ReBRAC always divides Q by its mean magnitude)")
    kwargs = common_kwargs(hyperparams)
    layer_norm = bool((hyperparams.get("policy_kwargs") or {}).get("critic_layer_norm", True))
    kwargs["critic_encoder_factory"] = {"hidden_units": kwargs["critic_encoder_factory"], "use_layer_norm": layer_norm}
    return "ReBRACConfig", {
        **kwargs,
        "actor_learning_rate": learning_rate(hyperparams),
        "critic_learning_rate": learning_rate(hyperparams),
        "target_smoothing_sigma": hyperparams["target_policy_noise"],
        "target_smoothing_clip": hyperparams["target_noise_clip"],
        "actor_beta": hyperparams["actor_beta"],
        "critic_beta": hyperparams["critic_beta"],
        "update_actor_interval": hyperparams["policy_delay"],
    }


def common_kwargs(hyperparams: dict[str, Any]) -> dict[str, Any]:
    """:return: The arguments every actor-critic config of d3rlpy shares with ours"""
    return {
        "batch_size": hyperparams["batch_size"],
        "gamma": hyperparams["gamma"],
        "tau": hyperparams["tau"],
        "n_critics": (hyperparams.get("policy_kwargs") or {}).get("n_critics", 2),
        "actor_encoder_factory": hidden_units(hyperparams, "pi"),
        "critic_encoder_factory": hidden_units(hyperparams, "qf"),
    }


def temperature(hyperparams: dict[str, Any], learning_rate_key: str) -> dict[str, float]:
    """
    :param hyperparams: Resolved hyperparameters of a SAC-based algorithm
    :param learning_rate_key: The key of the entropy coefficient's learning rate
    :return: d3rlpy's ``initial_temperature`` and ``temp_learning_rate`` for SB3's ``ent_coef``: ``"auto"``
        (``"auto_0.1"``) is learned from 1 (0.1), a number is fixed (0 as d3rlpy's reproductions: 1e-20)
    """
    if hyperparams.get("target_entropy", "auto") != "auto" or hyperparams.get("target_update_interval", 1) != 1:
        raise ValueError("target_entropy must be 'auto' and target_update_interval 1 (d3rlpy's fixed choices)")
    ent_coef = hyperparams["ent_coef"]
    if isinstance(ent_coef, str) and ent_coef.startswith("auto"):
        initial = float(ent_coef.removeprefix("auto_")) if "_" in ent_coef else 1.0
        return {"initial_temperature": initial, "temp_learning_rate": learning_rate(hyperparams, learning_rate_key)}
    return {"initial_temperature": max(float(ent_coef), 1e-20), "temp_learning_rate": 0.0}


def cql_config(hyperparams: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """:return: d3rlpy's ``CQLConfig`` matching our ``cql`` (fixed alpha or the Lagrange variant)"""
    if hyperparams["bc_steps"]:
        raise ValueError("bc_steps > 0 (a behaviour-cloning warm start) has no d3rlpy counterpart")
    lagrange = hyperparams["lagrange_threshold"] is not None
    return "CQLConfig", {
        **common_kwargs(hyperparams),
        **temperature(hyperparams, "actor_learning_rate"),
        "actor_learning_rate": learning_rate(hyperparams, "actor_learning_rate"),
        "critic_learning_rate": learning_rate(hyperparams),
        "conservative_weight": hyperparams["cql_alpha"],
        "n_action_samples": hyperparams["cql_n_actions"],
        "soft_q_backup": hyperparams["backup_entropy"],
        # Fixed variant: alpha' stays 1 (its threshold then only shifts the loss); Lagrange: log alpha' starts at 1
        "alpha_learning_rate": learning_rate(hyperparams) if lagrange else 0.0,
        "initial_alpha": float(np.e) if lagrange else 1.0,
        "alpha_threshold": hyperparams["lagrange_threshold"] if lagrange else 0.0,
    }


def iql_config(hyperparams: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """:return: d3rlpy's ``IQLConfig`` matching our ``iql`` (the actor's cosine decay over the run included)"""
    schedule = hyperparams["actor_lr_schedule"]
    if schedule not in ("cosine", "constant"):
        raise ValueError(f"actor_lr_schedule must be 'cosine' or 'constant', got {schedule!r}")
    kwargs = common_kwargs(hyperparams)
    kwargs.update(
        actor_learning_rate=learning_rate(hyperparams),
        critic_learning_rate=learning_rate(hyperparams),
        value_encoder_factory=kwargs["critic_encoder_factory"],
        expectile=hyperparams["expectile"],
        weight_temp=hyperparams["beta"],
        max_weight=hyperparams["max_weight"],
    )
    if schedule == "cosine":
        kwargs["actor_optim_factory"] = {"cosine_t_max": hyperparams["n_timesteps"]}
    return "IQLConfig", kwargs


def bear_config(hyperparams: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """:return: d3rlpy's ``BEARConfig`` matching our ``bear``"""
    policy_kwargs = hyperparams.get("policy_kwargs") or {}
    if tuple(hyperparams["log_lagrange_bounds"]) != (-5.0, 10.0) or policy_kwargs.get("vae_latent_dim") is not None:
        raise ValueError("log_lagrange_bounds must be (-5, 10) and vae_latent_dim None (d3rlpy's fixed choices)")
    return "BEARConfig", {
        **common_kwargs(hyperparams),
        **temperature(hyperparams, "learning_rate"),
        "actor_learning_rate": learning_rate(hyperparams, "actor_learning_rate"),
        "critic_learning_rate": learning_rate(hyperparams),
        "imitator_learning_rate": learning_rate(hyperparams, "vae_learning_rate"),
        "imitator_encoder_factory": list(policy_kwargs.get("vae_net_arch", [750, 750])),
        "alpha_learning_rate": learning_rate(hyperparams, "lagrange_learning_rate"),
        "initial_alpha": hyperparams["lagrange_init"],
        "alpha_threshold": hyperparams["mmd_threshold"],
        "lam": hyperparams["ensemble_lambda"],
        "n_action_samples": policy_kwargs.get("n_eval_samples", 100),
        "n_target_samples": hyperparams["n_target_samples"],
        "n_mmd_action_samples": hyperparams["n_mmd_samples"],
        "mmd_kernel": hyperparams["mmd_kernel"],
        "mmd_sigma": hyperparams["mmd_sigma"],
        "vae_kl_weight": hyperparams["vae_kl_weight"],
        "warmup_steps": hyperparams["warmup_steps"],
    }


# Algorithm name (of ALGOS) -> its d3rlpy config (class name, arguments) from our resolved hyperparameters
D3RLPY_CONFIGS: dict[str, Callable[[dict[str, Any]], tuple[str, dict[str, Any]]]] = {
    "bc": bc_config,
    "td3_bc": td3_bc_config,
    "rebrac": rebrac_config,
    "cql": cql_config,
    "iql": iql_config,
    "bear": bear_config,
}


# The same data


def d3rlpy_arrays(buffer: OfflineReplayBuffer) -> dict[str, np.ndarray]:
    """
    The buffer's transitions in the layout of d3rlpy's ``MDPDataset`` (one row per step, episodes ending at
    ``terminals | timeouts``; a row's next observation is the following row's, none after a terminal).
    An episode that does not terminate (time limit, or the dataset's unfinished last one) gets an extra row:
    its last next observation, a zero action and reward, ``timeouts`` 1, so that d3rlpy's ``size - 1``
    transitions of such an episode are exactly ours.

    :param buffer: The dataset, with the transforms the algorithm uses
    :return: ``observations, actions, rewards, terminals, timeouts`` (float32) and ``n_transitions``
    :raises ValueError: When a next observation is not the following observation of its episode
    """
    observations, next_observations, actions, rewards, dones = (
        tensor.cpu().numpy() for tensor in (buffer.observations, buffer.next_observations, buffer.actions,
                                            buffer.rewards[:, 0], buffer.dones[:, 0])
    )  # fmt: skip
    last = np.cumsum(buffer.stats.episode_lengths) - 1
    inner = np.ones(len(rewards), dtype=bool)
    inner[last] = False
    if not np.array_equal(next_observations[inner], observations[np.flatnonzero(inner) + 1]):
        raise ValueError(f"Dataset {buffer.dataset_name}: a next observation differs from its episode's next observation")
    open_last = last[dones[last] == 0]
    where = open_last + 1  # the extra row goes right after the episode's last one
    return {
        "observations": np.insert(observations, where, next_observations[open_last], axis=0),
        "actions": np.insert(actions, where, 0.0, axis=0),
        "rewards": np.insert(rewards, where, 0.0),
        "terminals": np.insert(dones, where, 0.0),
        "timeouts": np.insert(np.zeros_like(dones), where, 1.0),
        "n_transitions": np.asarray(len(rewards)),
    }


def load_buffer(hyperparams: dict[str, Any]) -> OfflineReplayBuffer:
    """:return: The run's dataset with the transforms of its zoo config, on the CPU"""
    return OfflineReplayBuffer.from_minari(dataset_ids(hyperparams), "cpu", **hyperparams["dataset_kwargs"])


# The same evaluation


class TorchScriptPolicy:
    """
    A greedy policy exported by d3rlpy's ``save_policy`` (TorchScript), with SB3's ``predict`` interface.

    :param path: The ``policy.pt``
    :param action_space: The env's action space: the policy's [-1, 1] actions are rescaled to its bounds
    """

    def __init__(self, path: Path, action_space: spaces.Box):
        self.module = th.jit.load(str(path), map_location="cpu")
        self.action_space = action_space

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """:return: The actions for a batch of observations (SB3's ``policy.unscale_action``), no state"""
        with th.no_grad():
            actions = self.module(th.as_tensor(observation, dtype=th.float32)).numpy()
        low, high = self.action_space.low, self.action_space.high
        return low + 0.5 * (actions + 1.0) * (high - low), None


def evaluate(model: Any, buffer: OfflineReplayBuffer, seed: int, n_episodes: int) -> np.ndarray:
    """
    The protocol of ``python -m sb3_rlad.evaluate``: deterministic episodes in the buffer's env (its observation
    transforms applied), the env seeded once with ``seed``.

    :param model: Anything with SB3's ``predict`` (a model, :class:`TorchScriptPolicy`)
    :param buffer: The dataset the model was trained on
    :param seed: Seed of the evaluation env
    :param n_episodes: Episodes
    :return: The D4RL normalized score of every episode
    """
    env = Monitor(buffer.make_env())
    env.reset(seed=seed)
    returns, _ = evaluate_policy(model, env, n_eval_episodes=n_episodes, deterministic=True, return_episode_rewards=True)
    env.close()
    return np.atleast_1d(np.asarray(buffer.normalized_score(np.asarray(returns))))


# Runs


@dataclass(frozen=True)
class Job:
    """
    One training run.

    :param side: ``"ours"`` or ``"d3rlpy"``
    :param algo: A name of :data:`ALGOS`
    :param dataset: Minari id
    :param seed: Seed of the training and of the evaluation env
    :param steps: Gradient steps
    :param eval_episodes: Evaluation episodes
    """

    side: str
    algo: str
    dataset: str
    seed: int
    steps: int
    eval_episodes: int

    def folder(self, output: Path) -> Path:
        """:return: Where the run's ``result.json`` goes"""
        return output / "runs" / run_slug(self.dataset) / f"{self.algo}_{self.side}_seed{self.seed}"

    def hyperparams(self) -> dict[str, Any]:
        """:return: Our resolved hyperparameters of the run (the zoo config, ``steps`` gradient steps)"""
        return resolve_hyperparams(self.algo, self.dataset, overrides={"n_timesteps": self.steps})

    def settings(self) -> dict[str, Any]:
        """:return: What a saved result must match to be reused: the job and both sides' hyperparameters"""
        hyperparams = self.hyperparams()
        config = D3RLPY_CONFIGS[self.algo](hyperparams)
        return json.loads(json.dumps(plain_data({**asdict(self), "hyperparams": hyperparams, "d3rlpy": config}), default=str))


def train_ours(job: Job, hyperparams: dict[str, Any], buffer: OfflineReplayBuffer) -> tuple[Any, float]:
    """:return: Our trained model and its gradient steps per second"""
    model = ALGOS[job.algo](dataset=buffer, seed=job.seed, device="cpu", verbose=0, **model_kwargs(hyperparams))
    start = time.perf_counter()
    model.learn(job.steps)
    return model, job.steps / (time.perf_counter() - start)


def train_d3rlpy(
    job: Job, hyperparams: dict[str, Any], buffer: OfflineReplayBuffer, python: Path, tmp: Path, warmup_steps: int = 0
) -> tuple[Any, float]:
    """
    :param warmup_steps: Gradient steps trained before the timed ``job.steps``
    :return: d3rlpy's trained greedy policy and its gradient steps per second (trained by the runner in its venv)
    """
    np.savez(tmp / "dataset.npz", **d3rlpy_arrays(buffer))  # type: ignore[arg-type]
    config, kwargs = D3RLPY_CONFIGS[job.algo](hyperparams)
    spec = {"dataset": str(tmp / "dataset.npz"), "config": config, "kwargs": kwargs, "steps": job.steps, "seed": job.seed,
            "threads": THREADS, "output": str(tmp), "warmup_steps": warmup_steps}  # fmt: skip
    (tmp / "spec.json").write_text(json.dumps(spec))
    environment = {**os.environ, "OMP_NUM_THREADS": str(THREADS), "PYTHONWARNINGS": "ignore"}
    completed = subprocess.run(
        [str(python), str(RUNNER), str(tmp / "spec.json")], env=environment, capture_output=True, text=True
    )
    if completed.returncode != 0:
        raise RuntimeError(f"d3rlpy runner failed on {job}:\n{completed.stderr[-3000:]}")
    result = json.loads((tmp / "result.json").read_text())
    return TorchScriptPolicy(tmp / "policy.pt", buffer.action_space), float(result["steps_per_s"])


def run_job(job: Job, output: Path, python: Path) -> dict[str, Any]:
    """
    Runs in a fresh process: train one side, evaluate it, save and return its ``result.json``.

    :param job: The run
    :param output: The results folder
    :param python: The d3rlpy venv's interpreter
    :return: The job's fields, ``scores`` (one per episode), ``score`` (their mean), ``steps_per_s`` and ``settings``
    """
    th.set_num_threads(THREADS)
    hyperparams = job.hyperparams()
    buffer = load_buffer(hyperparams)
    with tempfile.TemporaryDirectory() as tmp:
        if job.side == "ours":
            model, steps_per_s = train_ours(job, hyperparams, buffer)
        else:
            model, steps_per_s = train_d3rlpy(job, hyperparams, buffer, python, Path(tmp))
        scores = evaluate(model, buffer, job.seed, job.eval_episodes)
    result = {**asdict(job), "score": float(scores.mean()), "scores": scores.tolist(), "steps_per_s": steps_per_s,
              "settings": job.settings()}  # fmt: skip
    folder = job.folder(output)
    folder.mkdir(parents=True, exist_ok=True)
    write_text(folder / "result.json", json.dumps(result, indent=2))
    return result


def saved_result(job: Job, output: Path) -> dict[str, Any] | None:
    """:return: The job's saved result if it was run with the same settings, else None"""
    path = job.folder(output) / "result.json"
    if not path.is_file():
        return None
    result = json.loads(path.read_text())
    return result if result.get("settings") == job.settings() else None


def speed_rows(algo: str, dataset: str, steps: int, warmup_steps: int, python: Path) -> list[dict[str, Any]]:
    """
    Steps per second of both sides in one process, after a warm-up (ours: also the compilation), one thread.

    :param algo: A name of :data:`D3RLPY_CONFIGS`
    :param dataset: Minari id
    :param steps: Timed gradient steps
    :param warmup_steps: Gradient steps before the timing
    :param python: The d3rlpy venv's interpreter
    :return: One row per variant (ours eager, ours compiled where the algorithm has the path, d3rlpy)
    """
    th.set_num_threads(THREADS)
    job = Job("ours", algo, dataset, 0, steps, 0)
    hyperparams = job.hyperparams()
    buffer = load_buffer(hyperparams)
    rows = []
    for compiled in (False, True) if ALGOS[algo].compilable else (False,):
        kwargs = {**model_kwargs(hyperparams), "compile_update": compiled}
        model = ALGOS[algo](dataset=buffer, seed=0, device="cpu", verbose=0, **kwargs)
        model.learn(warmup_steps)
        start = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        variant = "ours, compiled" if compiled else "ours, eager"
        rows.append(
            {"algo": algo, "dataset": dataset, "variant": variant, "steps_per_s": steps / (time.perf_counter() - start)}
        )
    with tempfile.TemporaryDirectory() as tmp:
        _, steps_per_s = train_d3rlpy(job, hyperparams, buffer, python, Path(tmp), warmup_steps)
    rows.append({"algo": algo, "dataset": dataset, "variant": "d3rlpy", "steps_per_s": steps_per_s})
    return rows


def write_speed_table(rows: Sequence[dict[str, Any]], output: Path, budget: str) -> str:
    """:return: The speed table as markdown, also written to ``peers_speed.md`` and ``peers_speed.json``"""
    lines = ["| dataset | algo | variant | steps/s | vs d3rlpy |", "|---|---|---|---|---|"]
    for (dataset, algo), group in pd.DataFrame(rows).groupby(["dataset", "algo"], sort=False):
        theirs = float(group.loc[group["variant"] == "d3rlpy", "steps_per_s"].iloc[0])
        for row in group.itertuples():
            lines.append(f"| {dataset} | {algo} | {row.variant} | {row.steps_per_s:.1f} | {row.steps_per_s / theirs:.2f} |")
    text = "\n".join(lines) + f"\n\n{budget}.\n"
    output.mkdir(parents=True, exist_ok=True)
    write_text(output / "peers_speed.json", json.dumps({"budget": budget, "rows": list(rows)}, indent=2))
    write_text(output / "peers_speed.md", text)
    return text


# The venv


def venv_python(venv: Path) -> Path:
    """
    Create the d3rlpy virtual environment when it does not work yet (reused when it does).

    :param venv: Its folder
    :return: Its interpreter
    """
    python = venv / "bin" / "python"
    check = [str(python), "-W", "ignore", "-c", "import d3rlpy, torch; assert d3rlpy.__version__ == '2.8.1'"]
    if python.is_file() and subprocess.run(check, capture_output=True).returncode == 0:
        return python
    print(f"Creating the d3rlpy virtual environment {venv} (torch first: the local CPU build)")
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    for requirements in D3RLPY_REQUIREMENTS:
        subprocess.run([str(python), "-m", "pip", "install", "--quiet", *requirements], check=True)
    subprocess.run(check, check=True)
    return python


# The table


def within_spread(ours: Sequence[float], theirs: Sequence[float]) -> bool:
    """:return: Whether the mean of ``ours`` lies in ``mean(theirs) +- std(theirs)`` (ddof=0), bounds included"""
    mean, std = float(np.mean(theirs)), float(np.std(theirs))
    return bool(mean - std <= float(np.mean(ours)) <= mean + std)


def comparison_table(results: Sequence[dict[str, Any]]) -> pd.DataFrame:
    """
    :param results: Run results of both sides (``side, algo, dataset, seed, score, steps_per_s``)
    :return: One row per dataset and algorithm with both sides' results: score mean and std over seeds
        (ddof=0), steps/s mean, ``within_spread`` and ``speed_ratio`` (ours over d3rlpy's); an algorithm
        with one side only is left out
    """
    runs = pd.DataFrame(results)
    rows = []
    for (dataset, algo), group in runs.groupby(["dataset", "algo"], sort=False):
        sides = {side: group[group["side"] == side] for side in SIDES}
        if any(frame.empty for frame in sides.values()):
            continue
        row: dict[str, Any] = {"dataset": dataset, "algo": algo}
        for side, frame in sides.items():
            scores = frame["score"].to_numpy()
            row |= {f"{side}_mean": scores.mean(), f"{side}_std": scores.std(), f"{side}_seeds": len(scores),
                    f"{side}_steps_per_s": frame["steps_per_s"].mean()}  # fmt: skip
        row["within_spread"] = within_spread(sides["ours"]["score"], sides["d3rlpy"]["score"])
        row["speed_ratio"] = row["ours_steps_per_s"] / row["d3rlpy_steps_per_s"]
        rows.append(row)
    return pd.DataFrame(rows)


def markdown(table: pd.DataFrame) -> str:
    """:return: The comparison as a markdown table"""
    lines = [
        "| dataset | algo | ours | d3rlpy | within spread | steps/s ours | steps/s d3rlpy | speed ours/d3rlpy |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in table.itertuples():
        ours, theirs = f"{row.ours_mean:.1f} ± {row.ours_std:.1f}", f"{row.d3rlpy_mean:.1f} ± {row.d3rlpy_std:.1f}"
        verdict = "yes" if row.within_spread else "no"
        lines.append(f"| {row.dataset} | {row.algo} | {ours} | {theirs} | {verdict} | {row.ours_steps_per_s:.0f} | "
                     f"{row.d3rlpy_steps_per_s:.0f} | {row.speed_ratio:.2f} |")  # fmt: skip
    return "\n".join(lines) + "\n"


# The command line


def registered(algos: Sequence[str]) -> list[str]:
    """:return: The algorithms of ``algos`` registered in ALGOS; a note is printed for each one skipped"""
    available = []
    for algo in algos:
        if algo not in ALGOS:
            print(f"Skipping {algo}: not registered in sb3_rlad.zoo.algos.ALGOS yet")
        elif algo not in D3RLPY_CONFIGS:
            print(f"Skipping {algo}: no d3rlpy counterpart in D3RLPY_CONFIGS")
        else:
            available.append(algo)
    return available


def make_parser() -> argparse.ArgumentParser:
    """:return: The parser of ``benchmarks/peers.py``"""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--datasets", nargs="+", default=["mini-d4rl/hopper/medium-v0", "mini-d4rl/halfcheetah/medium-replay-v0"]
    )
    parser.add_argument("--algos", nargs="+", default=["bc", "td3_bc", "cql", "iql", "bear"])
    parser.add_argument("--steps", type=int, default=30_000, help="Gradient steps of every run")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=2, choices=[1, 2], help="Runs at a time (processes)")
    parser.add_argument("--venv", type=Path, default=VENV, help=f"The d3rlpy virtual environment (default {VENV})")
    parser.add_argument("-o", "--output", type=Path, default=RESULTS, help=f"Results folder (default {RESULTS})")
    parser.add_argument(
        "--speed-only", action="store_true",
        help="Only time both sides, in this process (--steps timed steps after --warmup-steps), into peers_speed.md",
    )  # fmt: skip
    parser.add_argument("--warmup-steps", type=int, default=100, help="Untimed steps before a --speed-only timing")
    return parser


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    """
    :param argv: Command-line arguments (default: ``sys.argv[1:]``)
    :return: The comparison table
    """
    args = make_parser().parse_args(argv)
    algos = registered(args.algos)
    if not algos:
        sys.exit("No algorithm to compare")
    python = venv_python(args.venv)
    if args.speed_only:
        rows = [row for dataset in args.datasets for algo in algos
                for row in speed_rows(algo, dataset, args.steps, args.warmup_steps, python)]  # fmt: skip
        budget = f"{args.steps:,} timed gradient steps after {args.warmup_steps:,}, {THREADS} torch thread, one process"
        print(write_speed_table(rows, args.output, budget))
        return pd.DataFrame(rows)
    grid = [Job(side, algo, dataset, seed, args.steps, args.eval_episodes)
            for dataset in args.datasets for algo in algos for seed in args.seeds for side in SIDES]  # fmt: skip
    results = [result for job in grid if (result := saved_result(job, args.output)) is not None]
    todo = [job for job in grid if saved_result(job, args.output) is None]
    print(f"{len(grid)} runs: {len(results)} already done, {len(todo)} to do on {args.jobs} process(es)")
    start = time.perf_counter()
    with multiprocessing.get_context("spawn").Pool(args.jobs) as pool:
        for result in pool.starmap(run_job, [(job, args.output, python) for job in todo]):
            results.append(result)
    wall = time.perf_counter() - start

    table = comparison_table(results)
    budget = (f"{args.steps:,} gradient steps, seeds {args.seeds}, {args.eval_episodes} evaluation episodes, "
              f"{THREADS} torch thread per run, {args.jobs} run(s) at a time; "
              f"this invocation took {wall / 60:.1f} min")  # fmt: skip
    text = f"{markdown(table)}\n{budget}.\n"
    args.output.mkdir(parents=True, exist_ok=True)
    report = {"budget": budget, "table": json.loads(table.to_json(orient="records")), "runs": results}
    write_text(args.output / "peers.json", json.dumps(report, indent=2))
    write_text(args.output / "peers.csv", table.to_csv(index=False))
    write_text(args.output / "peers.md", text)
    print(text)
    return table


if __name__ == "__main__":
    main()
