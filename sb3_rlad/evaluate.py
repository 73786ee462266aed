"""
Evaluate a trained run: ``python -m sb3_rlad.evaluate -f logs/ --algo rlad_sac --env mini-d4rl/hopper/medium-v0``.

Loads the run's final model (or its best model, or a checkpoint) and its dataset's env with the
transforms and reference scores of the run's ``config.yml``, then prints the mean return and the
D4RL normalized score over ``-n`` deterministic episodes.
"""

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_rlad.common.names import normalized_dataset_id
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.common.overrides import ConfigError, add_model_arguments, error_message, set_num_threads
from sb3_rlad.datasets import PENDULUM_DATASET_ID
from sb3_rlad.zoo.algos import ALGOS
from sb3_rlad.zoo.config import dataset_ids, dataset_kwargs, load_yaml
from sb3_rlad.zoo.experiment import UNTRUSTED_FILE_ERRORS, load_algorithm
from sb3_rlad.zoo.runs import CONFIG_FILE, checkpoints, latest_run_id, list_runs, run_slug


def run_folder(log_folder: Path, algo: str, env_key: str, exp_id: int = 0) -> Path:
    """
    :param log_folder: The ``-f`` folder
    :param algo: Algorithm name
    :param env_key: Dataset id
    :param exp_id: Run id (0: the latest finished run)
    :return: The finished run folder
    """
    algo_folder, slug = log_folder / algo, run_slug(env_key)
    if exp_id == 0:
        finished = list_runs(algo_folder, slug)
        if not finished:
            raise FileNotFoundError(f"No finished run of {algo} on {env_key} in {algo_folder}")
        return finished[-1]
    folder = algo_folder / f"{slug}_{exp_id}"
    if not folder.is_dir():
        raise FileNotFoundError(f"The run folder {folder} was not found (latest run id: {latest_run_id(algo_folder, slug)})")
    return folder


def model_path(folder: Path, env_key: str, load_best: bool = False, load_checkpoint: int | None = None) -> Path:
    """
    :param folder: A run folder
    :param env_key: Its dataset id
    :param load_best: The best model of the evaluations instead of the final one
    :param load_checkpoint: The checkpoint of this gradient step instead of the final model
    :return: The model's zip
    """
    if load_best:
        path = folder / "best_model.zip"
    elif load_checkpoint is not None:
        saved = checkpoints(folder)
        if load_checkpoint not in saved:
            raise FileNotFoundError(f"No checkpoint at step {load_checkpoint} in {folder}; checkpoints: {list(saved)}")
        path = saved[load_checkpoint]
    else:
        path = folder / f"{run_slug(env_key)}.zip"
    if not path.is_file():
        raise FileNotFoundError(f"No model {path}")
    return path


def run_config(folder: Path) -> dict[str, Any]:
    """
    :param folder: A run folder
    :return: Its hyperparameters (``config.yml``), which name its dataset and transforms
    """
    path = folder / CONFIG_FILE
    if not path.is_file():
        raise FileNotFoundError(f"The run folder {folder} has no {CONFIG_FILE}, which names its dataset and transforms")
    config = load_yaml(path)
    if not isinstance(config, dict):
        raise ConfigError(f"{path} holds no mapping of hyperparameters")
    return config


def run_dataset(folder: Path, device: str, trusted: bool) -> OfflineReplayBuffer:
    """
    :param folder: A run folder
    :param device: PyTorch device of the buffer
    :param trusted: Build the env from the dataset's stored spec as is
    :return: Its dataset with its transforms, as its ``config.yml`` names them
    :raise ConfigError: Naming the ``config.yml``, when its dataset fields are malformed or name a dataset that
        cannot be loaded
    """
    config = run_config(folder)
    try:
        return OfflineReplayBuffer.from_minari(dataset_ids(config), device, trust_env_spec=trusted, **dataset_kwargs(config))
    except UNTRUSTED_FILE_ERRORS:
        raise
    except (FileNotFoundError, ValueError) as error:  # ConfigError included
        raise ConfigError(f"{folder / CONFIG_FILE}: {error}") from error


def make_parser() -> argparse.ArgumentParser:
    """:return: The parser of ``python -m sb3_rlad.evaluate``"""
    parser = argparse.ArgumentParser(prog="python -m sb3_rlad.evaluate", description=__doc__)
    add_model_arguments(parser, "Load", ALGOS, PENDULUM_DATASET_ID)
    parser.add_argument("-n", "--n-episodes", type=int, default=10, help="Evaluation episodes (default 10)")
    parser.add_argument("--stochastic", action="store_true", help="Use stochastic actions (default: deterministic)")
    parser.add_argument("--seed", type=int, default=0, help="Seed of the evaluation env")
    parser.add_argument("--device", default="auto", help="PyTorch device")
    parser.add_argument("--num-threads", type=int, default=-1, help="Number of threads for PyTorch (-1 to use default)")
    parser.add_argument(
        "--trust-files", action="store_true",
        help="Unpickle the model zip and build the env from the dataset's stored spec as is (only for files you trust)",
    )  # fmt: skip
    return parser


def main(argv: Sequence[str] | None = None) -> tuple[float, float]:
    """
    :param argv: Command-line arguments (default: ``sys.argv[1:]``)
    :return: Mean return and mean normalized score
    """
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        set_num_threads(args.num_threads)
        return evaluate_run(args)
    except (ConfigError, OSError, *UNTRUSTED_FILE_ERRORS) as error:  # OSError: a file name too long, ...
        parser.exit(2, f"{parser.prog}: error: {error_message(error)}\n")


def evaluate_run(args: argparse.Namespace) -> tuple[float, float]:
    """
    :param args: Arguments of ``python -m sb3_rlad.evaluate``
    :return: Mean return and mean normalized score
    """
    if args.n_episodes < 1:
        raise ConfigError(f"-n/--n-episodes must be a positive number of episodes, got {args.n_episodes}")
    try:
        args.env = normalized_dataset_id(args.env)
    except ValueError as error:
        raise ConfigError(str(error)) from error
    folder = run_folder(Path(args.folder), args.algo, args.env, args.exp_id)
    path = model_path(folder, args.env, args.load_best, args.load_checkpoint)
    buffer = run_dataset(folder, args.device, args.trust_files)
    env = Monitor(buffer.make_env())
    env.reset(seed=args.seed)
    model = load_algorithm(args.algo, path, env=env, device=args.device, verbose=0, trusted=args.trust_files)
    returns, _ = evaluate_policy(model, env, n_eval_episodes=args.n_episodes, deterministic=not args.stochastic,
                                 return_episode_rewards=True)  # fmt: skip
    scores = np.asarray(buffer.normalized_score(np.asarray(returns)))
    print(f"{path} on {buffer.dataset_name}, {args.n_episodes} episodes:")
    print(
        f"return {np.mean(returns):.2f} +- {np.std(returns):.2f}, normalized score {scores.mean():.2f} +- {scores.std():.2f}"
    )
    sys.stdout.flush()
    return float(np.mean(returns)), float(scores.mean())


if __name__ == "__main__":
    main()
