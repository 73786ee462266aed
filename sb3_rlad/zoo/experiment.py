"""One offline training run in RL Zoo's layout: a new run, an automatic resume, or a trained agent continued."""

import argparse
import csv
import pickle
import sys
import zipfile
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.logger import CSVOutputFormat, HumanOutputFormat, KVWriter, Logger, make_output_format

from sb3_rlad.common.callbacks import OfflineEvalCallback
from sb3_rlad.common.env_util import UnsafeEnvSpecError
from sb3_rlad.common.files import FileContentError
from sb3_rlad.common.names import normalized_dataset_id
from sb3_rlad.common.offline import OfflineAlgorithm
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.common.safe_load import ModelClassError, UnsafeModelFileError, check_saved_algorithm
from sb3_rlad.common.validation import is_finite_number, is_whole_number
from sb3_rlad.datasets import ensure_pendulum_dataset
from sb3_rlad.detectors import DetectorFileError
from sb3_rlad.rlad import RLADMixin
from sb3_rlad.zoo.algos import ALGOS
from sb3_rlad.zoo.config import (
    ConfigError,
    check_gradient_steps,
    check_network_size,
    dataset_ids,
    dataset_kwargs,
    load_yaml,
    model_kwargs,
    resolve_hyperparams,
    save_yaml,
)
from sb3_rlad.zoo.runs import (
    ARGS_FILE,
    COMMAND_FILE,
    CONFIG_FILE,
    PROGRESS_FILE,
    checkpoints,
    create_partial_run,
    final_folder,
    find_run,
    finish_run,
    missing_folders,
    online_transitions_path,
    remove_run_files,
    remove_unstarted_run,
    run_lock,
    run_slug,
    save_model,
)
from sb3_rlad.zoo.trained_agent import TrainedAgent

STEP_KEY = "time/total_timesteps"
# A file refused because loading it would run its code or it is corrupt: the command line names it in one line
UNTRUSTED_FILE_ERRORS = (UnsafeEnvSpecError, UnsafeModelFileError, DetectorFileError, FileContentError)
# The arguments that shape evaluations.npz: a run continuing one keeps the values it was written with
EVALUATION_ARGS = ("eval_freq", "eval_episodes")
# What loading a truncated or corrupt model zip or detector file raises
LOAD_ERRORS = (OSError, EOFError, RuntimeError, ValueError, pickle.UnpicklingError, zipfile.BadZipFile)


@dataclass
class Start:
    """
    Where a run starts from.

    :param folder: The partial run folder to train in
    :param model_path: Zip to continue from (None: a new model)
    :param history: Folder whose ``evaluations.npz`` and ``progress.csv`` the run continues (None: none)
    :param fresh: Whether this process created the folder (an interrupted run's folder is not fresh)
    :param agent: The trained agent (``-i``) the run continues, whose zip is ``model_path``
    """

    folder: Path
    model_path: Path | None = None
    history: Path | None = None
    fresh: bool = True
    agent: TrainedAgent | None = None

    @property
    def starts_over(self) -> bool:
        """Whether an interrupted run starts over (it has no checkpoint), replacing what it wrote"""
        return not self.fresh and self.model_path is None


def run_hyperparams(args: argparse.Namespace) -> dict[str, Any]:
    """
    :param args: Arguments of ``python -m sb3_rlad.train``
    :return: The run's fully resolved hyperparameters: the zoo entry, ``-params``, the offline flags and the seed
    :raise ConfigError: For flags that cannot make a run (step and episode counts, RLAD flags on a baseline, ...)
    """
    try:
        args.env = normalized_dataset_id(args.env)
    except ValueError as error:
        raise ConfigError(str(error)) from error
    if Path(args.log_folder).exists() and not Path(args.log_folder).is_dir():
        raise ConfigError(f"-f/--log-folder {args.log_folder} is a file, not a folder")
    overrides = dict(args.hyperparams or {})
    agent_keys = sorted(set(overrides) - {"finetune_kwargs"})
    continued = "-i/--trained-agent continues an agent with its own hyperparameters"
    if args.trained_agent and args.conf_file:
        raise ConfigError(f"{continued}: -conf cannot be used")
    if args.trained_agent and agent_keys:
        raise ConfigError(
            f"{continued}: -params can only set finetune_kwargs (the arguments of its fine-tuning), "
            f"not {', '.join(agent_keys)}"
        )
    _check_counts(args)
    if args.n_timesteps > 0:
        overrides["n_timesteps"] = args.n_timesteps
    if args.finetune_steps > 0:
        overrides["finetune_steps"] = args.finetune_steps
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


def _check_counts(args: argparse.Namespace) -> None:
    """
    Refuse the step and episode counts of the command line that cannot make a run; ``-n`` given as ``1e6`` becomes
    an int.
    """
    steps = args.n_timesteps
    if steps != -1 and not (is_finite_number(steps) and float(steps).is_integer() and steps >= 1):
        raise ConfigError(f"-n/--n-timesteps must be a positive number of gradient steps (or -1: the config's), got {steps}")
    check_gradient_steps("-n/--n-timesteps", steps)
    args.n_timesteps = int(steps)
    if args.finetune_steps < 0:
        raise ConfigError(f"--finetune-steps must be a number of environment steps >= 0, got {args.finetune_steps}")
    if args.log_interval == 0 or args.log_interval < -1:
        raise ConfigError(f"--log-interval must be a whole number >= 1, or -1 for the default, got {args.log_interval}")
    if args.eval_episodes < 1:
        raise ConfigError(f"--eval-episodes must be a positive number of episodes, got {args.eval_episodes}")


def _start(
    args: argparse.Namespace, hyperparams: dict[str, Any], algo_folder: Path, slug: str, agent: TrainedAgent | None
) -> Start:
    """
    Find the run to resume (an unlocked partial folder with the same hyperparameters: its checkpoint is chosen
    once its lock is held), else create one; a trained agent always starts a new one.
    """
    if agent is not None:
        return Start(create_partial_run(algo_folder, slug), agent.path, agent.path.parent, agent=agent)
    interrupted = find_run(algo_folder, slug, hyperparams, partial=True)
    if interrupted is None:
        return Start(create_partial_run(algo_folder, slug))
    return Start(interrupted, history=interrupted, fresh=False)


def _starting_model(
    args: argparse.Namespace, hyperparams: dict[str, Any], buffer: OfflineReplayBuffer, start: Start
) -> tuple[Start, OfflineAlgorithm]:
    """
    The model a run starts from: in a fresh folder, a new model or the trained agent; for an interrupted run, its
    latest checkpoint that loads (one that does not is named in a warning), or a new model when it has none.

    :return: The start, with the checkpoint chosen, and the model
    :raise ConfigError: When an interrupted run has checkpoints and none of them loads
    """
    if start.agent is not None:
        return start, _continued_model(args, hyperparams, buffer, start.agent, start)
    if start.fresh:
        return start, _make_model(args, hyperparams, buffer, start)
    saved = checkpoints(start.folder)
    if not saved:
        over = Start(start.folder, fresh=False)
        return over, _make_model(args, hyperparams, buffer, over)
    for path in reversed(saved.values()):
        resumed = replace(start, model_path=path)
        try:
            return resumed, _make_model(args, hyperparams, buffer, resumed)
        except LOAD_ERRORS as error:
            _warn(f"the checkpoint {path} cannot be loaded, skipped: {error}")
    raise ConfigError(
        f"None of the checkpoints of {start.folder} can be loaded (see the warnings): move them away to start over"
    )


def _continued_model(
    args: argparse.Namespace, hyperparams: dict[str, Any], buffer: OfflineReplayBuffer, agent: TrainedAgent, start: Start
) -> OfflineAlgorithm:
    """
    :return: The trained agent, loaded on the run's dataset (``--env``'s, as RL Zoo continues an agent on the
        ``--env`` given); one trained on another dataset is named in a warning
    :raise ConfigError: When the zip does not load on that dataset, naming both
    """
    try:
        model = _make_model(args, hyperparams, buffer, start)
    except (ConfigError, *UNTRUSTED_FILE_ERRORS):
        raise
    except (*LOAD_ERRORS, TypeError) as error:
        trained_on = "" if agent.dataset_name is None else f", trained on {agent.dataset_name},"
        raise ConfigError(
            f"-i/--trained-agent {agent.path}{trained_on} cannot be continued on {buffer.dataset_name}: {error}"
        ) from error
    if agent.dataset_name not in (None, buffer.dataset_name):
        _warn(
            f"-i/--trained-agent {agent.path} was trained on {agent.dataset_name}: this run continues it on "
            f"{buffer.dataset_name}, the dataset of --env {args.env}"
        )
    return model


def _continued_arguments(args: argparse.Namespace, history: Path | None) -> argparse.Namespace:
    """
    :return: ``args`` with the evaluation settings of the run whose evaluations this one continues (its
        ``args.yml``), so that ``evaluations.npz`` keeps one shape; a different value asked for is named in a warning
    """
    stored_path = None if history is None else history / ARGS_FILE
    if stored_path is None or not stored_path.is_file():
        return args
    stored = load_yaml(stored_path)
    kept = {key: stored[key] for key in EVALUATION_ARGS if key in stored and stored[key] != getattr(args, key)}
    for key, value in kept.items():
        asked = f"--{key.replace('_', '-')} {getattr(args, key)}"
        _warn(f"{asked} differs from the {value} in {stored_path}, whose evaluations this run continues: using {value}")
    return argparse.Namespace(**{**vars(args), **kept})


def _warn(message: str) -> None:
    """Print a warning of ``python -m sb3_rlad.train`` on stderr, whatever the verbosity."""
    print(f"Warning: {message}", file=sys.stderr)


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
    previous = None if start.history is None else _rows_until(start.history / PROGRESS_FILE, done)
    progress = CSVOutputFormat(str(folder / PROGRESS_FILE))
    if previous is not None:
        progress.keys = previous[0]
        progress.file.write("\n".join([",".join(previous[0]), *previous[1]]) + "\n")
        progress.file.flush()
    formats: list[KVWriter] = [progress]
    if args.verbose >= 1:
        formats.append(HumanOutputFormat(sys.stdout))
    if args.tensorboard_log is not None:
        named = Path(args.tensorboard_log) / run_slug(args.env) / final_folder(folder).name
        tensorboard = named if args.tensorboard_log else folder
        formats.append(make_output_format("tensorboard", str(tensorboard)))
    return Logger(str(folder), formats)


def _make_model(
    args: argparse.Namespace, hyperparams: dict[str, Any], buffer: OfflineReplayBuffer, start: Start
) -> OfflineAlgorithm:
    algo_class = ALGOS[args.algo]
    if start.model_path is None:
        try:
            return algo_class(
                dataset=buffer, seed=hyperparams["seed"], verbose=args.verbose, device=args.device, **model_kwargs(hyperparams)
            )
        except (TypeError, ValueError) as error:  # the constructor's checks of a value, an unknown keyword argument
            raise ConfigError(f"{args.algo}: {error}") from error
    model = load_algorithm(
        args.algo, start.model_path, dataset=buffer, device=args.device, verbose=args.verbose, trusted=args.trust_files
    )
    online = online_transitions_path(start.model_path)
    if model.finetune_start is not None and online.is_file():
        model.load_replay_buffer(online)
    model.set_random_seed(hyperparams["seed"] + model.num_timesteps)
    return model


def load_algorithm(algo: str, path: Path, **kwargs: Any) -> OfflineAlgorithm:
    """
    :param algo: The ``--algo`` name
    :param path: A model zip
    :param kwargs: ``load()``'s arguments
    :return: The model
    :raise ConfigError: When another algorithm saved the zip, naming the ``--algo`` that loads it
    """
    try:
        return ALGOS[algo].load(path, **kwargs)
    except ModelClassError as error:
        raise _naming_the_algo(error) from error


def _naming_the_algo(error: ModelClassError) -> ConfigError:
    """:return: The error of a zip that another algorithm saved, naming the ``--algo`` that loads it"""
    names = [name for name, algorithm in ALGOS.items() if algorithm.__name__ == error.saved]
    return ConfigError(f"{error}" + (f" (on the command line: --algo {names[0]})" if names else ""))


def _callbacks(
    args: argparse.Namespace,
    folder: Path,
    buffer: OfflineReplayBuffer,
    seed: int,
    start: Start,
    done: int,
    callback_after_eval: BaseCallback | None,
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
            callback_after_eval=callback_after_eval,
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
            assert isinstance(self.model, OfflineAlgorithm), "the command line trains offline algorithms only"
            save_model(self.model, Path(self._checkpoint_path(extension="zip")))
        return True


def _trained_agent_config(
    args: argparse.Namespace, hyperparams: dict[str, Any], agent: TrainedAgent, done: int
) -> dict[str, Any]:
    """
    The config of a continued agent: its own hyperparameters (those its zip holds, over its run's config), on the
    run's dataset, with the total number of gradient steps (none more when it is only fine-tuned:
    ``--finetune-steps`` without ``-n``) and the fine-tuning.
    """
    more = 0 if args.finetune_steps > 0 and args.n_timesteps < 0 else hyperparams["n_timesteps"]
    finetuning: dict[str, Any] = {key: hyperparams[key] for key in ("finetune_steps", "finetune_kwargs") if key in hyperparams}
    return {
        **agent.hyperparams(hyperparams),
        "dataset": hyperparams["dataset"],
        "n_timesteps": done + more,
        "seed": hyperparams["seed"],
        **finetuning,
    }


def _trained_agent(args: argparse.Namespace, hyperparams: dict[str, Any]) -> TrainedAgent:
    """:return: The ``-i`` agent, its zip's values checked; ``hyperparams`` take its run's dataset transforms"""
    path = Path(args.trained_agent)
    try:  # first: another algorithm's values would be refused in its own terms
        check_saved_algorithm(ALGOS[args.algo], path)
    except ModelClassError as error:
        raise _naming_the_algo(error) from error
    agent = TrainedAgent.read(args.algo, path)
    agent.check(args.algo, hyperparams)
    hyperparams["dataset_kwargs"] = dataset_kwargs(agent.hyperparams(hyperparams))
    return agent


def _check_sizes(algo: str, hyperparams: dict[str, Any], buffer: OfflineReplayBuffer) -> None:
    """Refuse a network beyond the limit before it is allocated; a batch larger than the dataset is named in a warning."""
    check_network_size(algo, hyperparams, buffer)
    batch_size, rows = hyperparams.get("batch_size"), buffer.size()
    if is_whole_number(batch_size, 1) and batch_size > rows:
        _warn(
            f"batch_size {batch_size:,} is larger than the {rows:,} transitions of {buffer.dataset_name}: each batch "
            f"draws every transition {batch_size / rows:.3g} times on average, at the cost of a batch that large"
        )


def train(args: argparse.Namespace, argv: Sequence[str], callback_after_eval: BaseCallback | None = None) -> Path:
    """
    Train (or resume) one run and move its folder to its final name.

    :param args: Parsed arguments of ``python -m sb3_rlad.train``
    :param argv: The command line, written to ``command.txt``
    :param callback_after_eval: Called after every evaluation (SB3's ``EvalCallback`` argument): returning False
        stops the training
    :return: The finished run folder
    """
    hyperparams = run_hyperparams(args)
    agent = _trained_agent(args, hyperparams) if args.trained_agent else None
    # Loaded and checked first: a missing dataset or a network too large must not leave a run folder behind.
    ensure_pendulum_dataset(dataset_ids(hyperparams))
    buffer = OfflineReplayBuffer.from_minari(
        dataset_ids(hyperparams), args.device, trust_env_spec=args.trust_files, **hyperparams["dataset_kwargs"]
    )
    _check_sizes(args.algo, hyperparams if agent is None else agent.built_with(hyperparams), buffer)
    algo_folder, slug = Path(args.log_folder) / args.algo, run_slug(args.env)
    created = missing_folders(algo_folder)
    while True:
        start = _start(args, hyperparams, algo_folder, slug, agent)
        with ExitStack() as lock:
            try:
                lock.enter_context(run_lock(start.folder))
            except (BlockingIOError, FileNotFoundError):
                continue  # another process took (or finished) this interrupted run first
            return _train_in(args, argv, hyperparams, buffer, start, created, callback_after_eval)


def _train_in(
    args: argparse.Namespace,
    argv: Sequence[str],
    hyperparams: dict[str, Any],
    buffer: OfflineReplayBuffer,
    start: Start,
    created: list[Path],
    callback_after_eval: BaseCallback | None,
) -> Path:
    """
    Train in the locked ``start.folder``; a folder this process created is removed if the run fails before learning,
    with the parent folders made for it (``created``) that it leaves empty.
    """
    try:
        start, model = _starting_model(args, hyperparams, buffer, start)
        args = _continued_arguments(args, start.history)
        done = model.num_timesteps
        callbacks = _callbacks(args, start.folder, buffer, hyperparams["seed"], start, done, callback_after_eval)
        if start.agent is not None:
            hyperparams = _trained_agent_config(args, hyperparams, start.agent, done)
        _write_run_files(args, argv, hyperparams, start)
        logger = _logger(args, start.folder, start, done)
    except BaseException:
        if start.fresh:
            remove_unstarted_run(start.folder, created)  # the run did not start: its id is free again
        raise
    if args.verbose >= 1:
        action = f"Resuming from step {done:,}" if start.model_path else "Training"
        print(
            f"{action} {args.algo} on {buffer.dataset_name}: {hyperparams['n_timesteps']:,} gradient steps, "
            f"log path {start.folder}"
        )
    model.set_logger(logger)
    try:
        _learn(args, hyperparams, model, callbacks, fresh_model=start.model_path is None)
        save_model(model, start.folder / f"{run_slug(args.env)}.zip")
    finally:
        logger.close()
    final = finish_run(start.folder)
    if args.verbose >= 1:
        print(f"Saved to {final}")
    return final


def _learn(
    args: argparse.Namespace,
    hyperparams: dict[str, Any],
    model: OfflineAlgorithm,
    callbacks: list[BaseCallback],
    fresh_model: bool,
) -> None:
    """The gradient steps of the offline phase that are left, then the environment steps of fine-tuning."""
    offline_done = model.num_timesteps if model.finetune_start is None else model.finetune_start
    if hyperparams["n_timesteps"] > offline_done:
        model.learn(
            hyperparams["n_timesteps"] - offline_done,
            callback=callbacks,
            reset_num_timesteps=fresh_model,
            progress_bar=args.progress,
            **({} if args.log_interval < 0 else {"log_interval": args.log_interval}),
        )
    online_left = hyperparams.get("finetune_steps", 0) - model.online_timesteps
    if online_left > 0:
        if args.verbose >= 1:
            print(f"Fine-tuning online: {online_left:,} environment steps")
        model.finetune(online_left, callback=callbacks, progress_bar=args.progress, **hyperparams["finetune_kwargs"])


def _write_run_files(args: argparse.Namespace, argv: Sequence[str], hyperparams: dict[str, Any], start: Start) -> None:
    """Write ``config.yml``, ``args.yml`` and ``command.txt``, after removing what an attempt that starts over wrote."""
    if start.starts_over:
        remove_run_files(start.folder, run_slug(args.env))
    save_yaml(start.folder / CONFIG_FILE, hyperparams)
    save_yaml(start.folder / ARGS_FILE, dict(sorted(vars(args).items())))
    (start.folder / COMMAND_FILE).write_text(" ".join(["python -m sb3_rlad.train", *argv]) + "\n")


def resolve_seed(seed: int) -> int:
    """:return: ``seed``, or a random one when it is negative (RL Zoo's ``--seed -1``)"""
    return seed if seed >= 0 else int(np.random.randint(2**31 - 1))
