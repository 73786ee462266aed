"""One offline training run in RL Zoo's layout: a new run, an automatic resume, or a trained agent continued."""

import argparse
import csv
import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.logger import CSVOutputFormat, HumanOutputFormat, KVWriter, Logger, make_output_format

from sb3_rlad.common.callbacks import OfflineEvalCallback
from sb3_rlad.common.offline import OfflineAlgorithm
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.rlad import RLADMixin
from sb3_rlad.zoo.algos import ALGOS
from sb3_rlad.zoo.config import ConfigError, dataset_ids, load_yaml, model_kwargs, resolve_hyperparams, save_yaml
from sb3_rlad.zoo.runs import (
    ARGS_FILE,
    CONFIG_FILE,
    LOCK_FILE,
    checkpoints,
    create_partial_run,
    find_run,
    finish_run,
    run_lock,
    run_slug,
    save_model,
)

STEP_KEY = "time/total_timesteps"


@dataclass
class Start:
    """
    Where a run starts from.

    :param folder: The partial run folder to train in
    :param model_path: Zip to continue from (None: a new model)
    :param history: Folder whose ``evaluations.npz`` and ``progress.csv`` the run continues (None: none)
    """

    folder: Path
    model_path: Path | None = None
    history: Path | None = None


def run_hyperparams(args: argparse.Namespace) -> dict[str, Any]:
    """
    :param args: Arguments of ``python -m sb3_rlad.train``
    :return: The run's fully resolved hyperparameters: the zoo entry, ``-params``, the offline flags and the seed
    """
    overrides = dict(args.hyperparams or {})
    if args.n_timesteps == 0 or args.n_timesteps < -1:
        raise ConfigError(
            f"-n/--n-timesteps must be a positive number of gradient steps (or -1: the config's), got {args.n_timesteps}"
        )
    if args.n_timesteps > 0:
        overrides["n_timesteps"] = args.n_timesteps
    if args.dataset:
        overrides["dataset"] = args.dataset[0] if len(args.dataset) == 1 else list(args.dataset)
    is_rlad = issubclass(ALGOS[args.algo], RLADMixin)
    if (args.detector is not None or args.detector_epochs is not None) and not is_rlad:
        raise ConfigError(f"--detector and --detector-epochs apply to the RLAD algorithms only, not to {args.algo}")
    if args.detector is not None:
        overrides["detector"] = args.detector
    hyperparams = resolve_hyperparams(args.algo, args.env, args.conf_file, overrides)
    if args.detector_epochs is not None:
        hyperparams["detector_fit_kwargs"] = {**(hyperparams["detector_fit_kwargs"] or {}), "epochs": args.detector_epochs}
    return dict(sorted({**hyperparams, "seed": args.seed}.items()))


def _start(args: argparse.Namespace, hyperparams: dict[str, Any], algo_folder: Path, slug: str) -> Start:
    """Find the run to resume (an unlocked partial folder with the same hyperparameters), else create one."""
    if args.trained_agent:
        agent = Path(args.trained_agent)
        return Start(create_partial_run(algo_folder, slug), agent, agent.parent)
    interrupted = find_run(algo_folder, slug, hyperparams, partial=True)
    if interrupted is None:
        return Start(create_partial_run(algo_folder, slug))
    saved = checkpoints(interrupted)
    if saved:
        return Start(interrupted, saved[max(saved)], interrupted)
    for path in interrupted.iterdir():
        if path.name != LOCK_FILE:
            shutil.rmtree(path) if path.is_dir() else path.unlink()
    return Start(interrupted)


def _rows_until(path: Path, until: int) -> tuple[list[str], list[str]] | None:
    """:return: Header and lines of a ``progress.csv`` up to gradient step ``until``, or None without one"""
    if not path.is_file():
        return None
    lines = path.read_text().splitlines()
    if not lines:
        return None
    header = next(csv.reader(lines[:1]))
    step_column = header.index(STEP_KEY)
    kept = [line for line, row in zip(lines[1:], csv.reader(lines[1:]), strict=True) if float(row[step_column]) <= until]
    return header, kept


def _logger(args: argparse.Namespace, folder: Path, start: Start, done: int) -> Logger:
    """The run's logger: stdout (verbose), ``progress.csv`` (continuing an earlier one), TensorBoard events."""
    previous = None if start.history is None else _rows_until(start.history / "progress.csv", done)
    progress = CSVOutputFormat(str(folder / "progress.csv"))
    if previous is not None:
        progress.keys = previous[0]
        progress.file.write("\n".join([",".join(previous[0]), *previous[1]]) + "\n")
        progress.file.flush()
    formats: list[KVWriter] = [progress]
    if args.verbose >= 1:
        formats.append(HumanOutputFormat(sys.stdout))
    if args.tensorboard_log is not None:
        tensorboard = Path(args.tensorboard_log) / run_slug(args.env) / folder.name if args.tensorboard_log else folder
        formats.append(make_output_format("tensorboard", str(tensorboard)))
    return Logger(str(folder), formats)


def _make_model(
    args: argparse.Namespace, hyperparams: dict[str, Any], buffer: OfflineReplayBuffer, start: Start
) -> OfflineAlgorithm:
    algo_class = ALGOS[args.algo]
    if start.model_path is None:
        return algo_class(
            dataset=buffer, seed=hyperparams["seed"], verbose=args.verbose, device=args.device, **model_kwargs(hyperparams)
        )
    model = algo_class.load(start.model_path, dataset=buffer, device=args.device, verbose=args.verbose)
    model.set_random_seed(hyperparams["seed"] + model.num_timesteps)
    return model


def _callbacks(
    args: argparse.Namespace, folder: Path, buffer: OfflineReplayBuffer, seed: int, start: Start, done: int
) -> list[BaseCallback]:
    """Evaluation (continuing the history) and checkpoints, their step counters set to the gradient steps done."""
    callbacks: list[BaseCallback] = []
    if args.eval_freq > 0:
        evaluation = OfflineEvalCallback(
            buffer,
            n_eval_episodes=args.eval_episodes,
            eval_freq=args.eval_freq,
            log_path=str(folder),
            best_model_save_path=str(folder),
            verbose=args.verbose,
        )
        evaluation.eval_env.seed(seed + done)
        history = None if start.history is None else start.history / "evaluations.npz"
        if history is not None and history.is_file():
            evaluation.restore_evaluations(str(history), until=done)
        callbacks.append(evaluation)
    if args.save_freq > 0:
        callbacks.append(AtomicCheckpointCallback(args.save_freq, str(folder)))
    for callback in callbacks:
        callback.n_calls = done
    return callbacks


class AtomicCheckpointCallback(CheckpointCallback):
    """``CheckpointCallback`` whose ``rl_model_<steps>_steps.zip`` (and detector) appear only when complete."""

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            save_model(self.model, Path(self._checkpoint_path(extension="zip")))
        return True


def _trained_agent_config(
    args: argparse.Namespace, hyperparams: dict[str, Any], done: int, n_timesteps: int
) -> dict[str, Any]:
    """The config of a continued agent: its own run's config if it has one, with the total number of steps."""
    if args.hyperparams or args.conf_file:
        raise ConfigError(
            "-i/--trained-agent continues an agent with its own hyperparameters: -params and -conf cannot be used"
        )
    agent_config = Path(args.trained_agent).parent / CONFIG_FILE
    config = load_yaml(agent_config) if agent_config.is_file() else dict(hyperparams)
    return {**config, "n_timesteps": done + n_timesteps, "seed": hyperparams["seed"]}


def train(args: argparse.Namespace, argv: Sequence[str]) -> Path:
    """
    Train (or resume) one run and move its folder to its final name.

    :param args: Parsed arguments of ``python -m sb3_rlad.train``
    :param argv: The command line, written to ``command.txt``
    :return: The finished run folder
    """
    hyperparams = run_hyperparams(args)
    # Loaded first: a missing dataset must not leave a run folder behind.
    buffer = OfflineReplayBuffer.from_minari(dataset_ids(hyperparams), args.device, **hyperparams["dataset_kwargs"])
    algo_folder, slug = Path(args.log_folder) / args.algo, run_slug(args.env)
    while True:
        start = _start(args, hyperparams, algo_folder, slug)
        try:
            with run_lock(start.folder):
                return _train_in(args, argv, hyperparams, buffer, start)
        except BlockingIOError:
            continue  # another process took this interrupted run first


def _train_in(
    args: argparse.Namespace, argv: Sequence[str], hyperparams: dict[str, Any], buffer: OfflineReplayBuffer, start: Start
) -> Path:
    folder = start.folder
    model = _make_model(args, hyperparams, buffer, start)
    done = model.num_timesteps
    if args.trained_agent:
        hyperparams = _trained_agent_config(args, hyperparams, done, hyperparams["n_timesteps"])
    save_yaml(folder / CONFIG_FILE, hyperparams)
    save_yaml(folder / ARGS_FILE, dict(sorted(vars(args).items())))
    (folder / "command.txt").write_text(" ".join(["python -m sb3_rlad.train", *argv]) + "\n")
    if args.verbose >= 1:
        action = f"Resuming from step {done:,}" if start.model_path else "Training"
        print(
            f"{action} {args.algo} on {buffer.dataset_name}: {hyperparams['n_timesteps']:,} gradient steps, log path {folder}"
        )
    logger = _logger(args, folder, start, done)
    model.set_logger(logger)
    try:
        model.learn(
            hyperparams["n_timesteps"] - done,
            callback=_callbacks(args, folder, buffer, hyperparams["seed"], start, done),
            reset_num_timesteps=start.model_path is None,
            progress_bar=args.progress,
            **({} if args.log_interval < 0 else {"log_interval": args.log_interval}),
        )
        save_model(model, folder / f"{run_slug(args.env)}.zip")
    finally:
        logger.close()
    final = finish_run(folder)
    if args.verbose >= 1:
        print(f"Saved to {final}")
    return final


def seeded(seed: int) -> int:
    """:return: ``seed``, or a random one when it is negative (RL Zoo's ``--seed -1``)"""
    return seed if seed >= 0 else int(np.random.randint(2**31 - 1))
