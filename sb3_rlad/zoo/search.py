"""
Hyperparameter search with `Optuna <https://optuna.org>`_: ``python -m sb3_rlad.train ... --optimize``.

Each trial samples the algorithm's search space (``zoo_configs/search_spaces.yml``) over its zoo entry and trains
an ordinary run (a run folder under ``-f``, its ``config.yml`` holding the sampled values). With the default
objective the run's evaluations are reported to the pruner as they come, and the trial's value is the mean return
of its last evaluation; with ``--objective fqe`` no environment is used: the value is the fitted Q evaluation of
the final policy on the dataset (:class:`sb3_rlad.ope.FQE`). A study in a ``--storage`` resumes after a kill:
Optuna's heartbeat marks a trial whose process died as failed, and it is tried again with the same values.
"""

import argparse
import copy
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import yaml
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

from sb3_rlad.common.overrides import ConfigError
from sb3_rlad.zoo.config import ZOO_CONFIGS, dataset_ids, dataset_kwargs, load_yaml, plain_data, read_entry

SEARCH_SPACES = ZOO_CONFIGS / "search_spaces.yml"
# By name: the sampler or pruner of a seed and a number of startup trials (rl_zoo3's choices)
SAMPLERS: dict[str, Callable[[int, int], optuna.samplers.BaseSampler]] = {
    "tpe": lambda seed, startup: optuna.samplers.TPESampler(n_startup_trials=startup, seed=seed),
    "random": lambda seed, startup: optuna.samplers.RandomSampler(seed=seed),
}
PRUNERS: dict[str, Callable[[int], optuna.pruners.BasePruner]] = {
    "median": lambda startup: optuna.pruners.MedianPruner(n_startup_trials=startup, n_warmup_steps=1),
    "none": lambda startup: optuna.pruners.NopPruner(),
}
OBJECTIVES = ("return", "fqe")
# Seconds between two heartbeats of a running trial, and after which a silent one counts as dead
HEARTBEAT_INTERVAL = 30
GRACE_PERIOD = 90


def search_space(algo: str, path: Path = SEARCH_SPACES) -> dict[str, dict[str, Any]]:
    """
    :param algo: An ``--algo`` name
    :param path: The search-space file
    :return: The algorithm's hyperparameter ranges, each ``{low, high[, log]}`` or ``{choices}``
    :raise ConfigError: When the algorithm has no search space or a range is malformed
    """
    spaces = load_yaml(path)
    space = spaces.get(algo) if isinstance(spaces, dict) else None
    if not isinstance(space, dict) or not space:
        raise ConfigError(f"{path} has no search space for {algo}")
    for name, spec in space.items():
        choices = isinstance(spec, dict) and isinstance(spec.get("choices"), list) and spec["choices"]
        numbers = isinstance(spec, dict) and all(isinstance(spec.get(key), int | float) for key in ("low", "high"))
        if not (choices or (numbers and spec["low"] < spec["high"] and (spec["low"] > 0 or not spec.get("log")))):
            raise ConfigError(f"{path}: the range of {algo}'s {name} must be {{low < high[, log]}} or {{choices: [...]}}")
    return space


def suggest(trial: optuna.Trial, space: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """
    :param trial: The trial
    :param space: A search space (:func:`search_space`)
    :return: The trial's value of every hyperparameter of the space
    """
    values = {}
    for name, spec in space.items():
        if "choices" in spec:
            values[name] = trial.suggest_categorical(name, spec["choices"])
        elif isinstance(spec["low"], int) and isinstance(spec["high"], int):
            values[name] = trial.suggest_int(name, spec["low"], spec["high"], log=bool(spec.get("log")))
        else:
            values[name] = trial.suggest_float(name, spec["low"], spec["high"], log=bool(spec.get("log")))
    return values


def storage(url: str | None) -> optuna.storages.RDBStorage | None:
    """
    :param url: ``--storage``: ``sqlite:///PATH``, a file path (an SQLite file there), or None (in memory)
    :return: The storage, whose heartbeat retries a trial once when its process died
    :raise ConfigError: For a URL of another database
    """
    if url is None:
        return None
    if "://" in url and not url.startswith("sqlite:///"):
        raise ConfigError(f"--storage must be sqlite:///PATH or a file path, got {url!r}")
    path = Path(url.removeprefix("sqlite:///")).resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    sqlite = f"sqlite:///{path}"
    with warnings.catch_warnings():  # the heartbeat options are marked experimental
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.storages.RDBStorage(
            sqlite,
            heartbeat_interval=HEARTBEAT_INTERVAL,
            grace_period=GRACE_PERIOD,
            heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=1),
        )


class TrialPruningCallback(BaseCallback):
    """
    Called after every evaluation (``callback_after_eval``): reports its mean return to the trial and stops the
    training when the pruner says so.

    :param trial: The trial the run belongs to
    """

    def __init__(self, trial: optuna.Trial):
        super().__init__()
        self.trial = trial
        self.pruned = False

    def _on_step(self) -> bool:
        assert isinstance(self.parent, EvalCallback)
        self.trial.report(float(self.parent.last_mean_reward), self.parent.num_timesteps)
        self.pruned = self.trial.should_prune()
        return not self.pruned


TrainFunction = Callable[[argparse.Namespace, Sequence[str], BaseCallback | None], Path]


def optimize(args: argparse.Namespace, argv: Sequence[str], train: TrainFunction) -> optuna.Study:
    """
    Run ``args.n_trials`` finished trials (completed or pruned) of the study, those of earlier invocations included.

    :param args: Arguments of ``python -m sb3_rlad.train`` with ``--optimize``
    :param argv: Its command line
    :param train: Trains one run: ``train(args, argv, callback_after_eval)`` returns the finished run folder
    :return: The study
    """
    space = search_space(args.algo)
    study = optuna.create_study(
        storage=storage(args.storage),
        study_name=args.study_name or f"{args.algo}-{args.env}",
        direction="maximize",
        sampler=SAMPLERS[args.sampler](args.seed, args.n_startup_trials),
        pruner=PRUNERS["none" if args.objective == "fqe" else args.pruner](args.n_startup_trials),
        load_if_exists=True,
    )

    def objective(trial: optuna.Trial) -> float:
        values = suggest(trial, space)
        trial_args = copy.copy(args)
        trial_args.hyperparams = {**(args.hyperparams or {}), **values}
        pruning = TrialPruningCallback(trial) if args.objective == "return" else None
        folder = train(trial_args, [*argv, "-params", *(f"{key}:{value}" for key, value in values.items())], pruning)
        trial.set_user_attr("run_folder", str(folder))
        if pruning is not None and pruning.pruned:
            raise optuna.TrialPruned()
        return trial_value(folder, args)

    finished = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    study.optimize(objective, n_jobs=args.n_jobs, callbacks=[optuna.study.MaxTrialsCallback(args.n_trials, finished)])
    return study


def trial_value(folder: Path, args: argparse.Namespace) -> float:
    """
    :param folder: A trial's finished run folder
    :param args: The search's arguments
    :return: The mean return of the run's last evaluation, or (``--objective fqe``) the FQE estimate of its final
        policy's return (``--fqe-steps`` gradient steps on the run's dataset, seeded with ``--seed``)
    """
    if args.objective == "return":
        with np.load(folder / "evaluations.npz") as evaluations:
            return float(evaluations["results"][-1].mean())
    from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
    from sb3_rlad.ope import FQE
    from sb3_rlad.zoo.experiment import load_algorithm
    from sb3_rlad.zoo.runs import run_slug

    model = load_algorithm(args.algo, folder / f"{run_slug(args.env)}.zip", device=args.device, verbose=0)
    config = load_yaml(folder / "config.yml")
    dataset = OfflineReplayBuffer.from_minari(dataset_ids(config), model.device, **dataset_kwargs(config))
    return FQE(model, dataset, seed=args.seed).fit(args.fqe_steps).estimate_return()


def best_entry(study: optuna.Study, args: argparse.Namespace) -> str:
    """
    :return: The best trial's zoo entry for ``args.env`` (the entry searched over, its ``-params`` and the trial's
        values), ready to paste into the algorithm's file
    """
    best = study.best_trial
    entry = {**read_entry(args.algo, args.env, args.conf_file), **(args.hyperparams or {}), **best.params}
    folder = best.user_attrs.get("run_folder")
    header = f"# Best of {len(study.trials)} trials: value {best.value:.4g} (trial {best.number}, run {folder})"
    return header + "\n" + yaml.safe_dump({args.env: plain_data(entry)}, sort_keys=False)
