"""
Run folders in RL Zoo's layout: ``<log-folder>/<algo>/<dataset-slug>_<run-id>/``.

A run trains in ``<slug>_<id>.partial/`` and is renamed to ``<slug>_<id>/`` once its final model is
saved, so a folder without the suffix is always complete. A partial folder is locked while its run
is alive; an unlocked one belongs to an interrupted run and can be resumed from its last checkpoint.
"""

import fcntl
import functools
import inspect
import os
import re
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import yaml

from sb3_rlad.common.offline import OfflineAlgorithm
from sb3_rlad.zoo.algos import ALGOS
from sb3_rlad.zoo.config import hyperparameter_defaults, load_yaml, plain_data

PARTIAL_SUFFIX = ".partial"
CONFIG_FILE = "config.yml"
ARGS_FILE = "args.yml"
COMMAND_FILE = "command.txt"
PROGRESS_FILE = "progress.csv"
LOCK_FILE = ".lock"
CHECKPOINT_PATTERN = re.compile(r"rl_model_(\d+)_steps\.zip")
# What a run writes into its folder besides its final model (glob patterns)
RUN_FILES = (
    CONFIG_FILE,
    ARGS_FILE,
    COMMAND_FILE,
    PROGRESS_FILE,
    "evaluations.npz",
    "best_model.zip",
    "best_model.detector.pt",
    "rl_model_*_steps.zip",
    "rl_model_*_steps.detector.pt",
    "rl_model_*_steps.online.pt",
    "events.out.tfevents.*",
)


def run_slug(env_key: str) -> str:
    """
    :param env_key: Dataset id (``"mini-d4rl/hopper/medium-v0"``)
    :return: Its folder name, ``/`` replaced by ``-`` as RL Zoo does for env ids (``"mini-d4rl-hopper-medium-v0"``)
    """
    return env_key.replace("/", "-")


def _run_id(folder: Path, slug: str) -> int | None:
    name = folder.name.removesuffix(PARTIAL_SUFFIX)
    prefix, _, run_id = name.rpartition("_")
    return int(run_id) if prefix == slug and run_id.isdigit() else None


def list_runs(algo_folder: Path, slug: str, partial: bool = False) -> list[Path]:
    """
    :param algo_folder: ``<log-folder>/<algo>``
    :param slug: The dataset slug
    :param partial: List the unfinished runs instead of the finished ones
    :return: The run folders, by run id
    """
    if not algo_folder.is_dir():
        return []
    runs = [
        path
        for path in algo_folder.glob(f"{slug}_*")
        if path.is_dir() and path.name.endswith(PARTIAL_SUFFIX) == partial and _run_id(path, slug) is not None
    ]
    return sorted(runs, key=lambda path: _run_id(path, slug) or 0)


def latest_run_id(algo_folder: Path, slug: str) -> int:
    """:return: The largest run id of the slug, finished or not (0 when there is none)"""
    runs = list_runs(algo_folder, slug) + list_runs(algo_folder, slug, partial=True)
    return max((_run_id(path, slug) or 0 for path in runs), default=0)


def create_partial_run(algo_folder: Path, slug: str) -> Path:
    """
    Reserve the next run id: create ``<slug>_<id>.partial`` (atomically, so concurrent runs get distinct ids).

    :param algo_folder: ``<log-folder>/<algo>``
    :param slug: The dataset slug
    :return: The new, empty partial folder
    """
    run_id = latest_run_id(algo_folder, slug) + 1
    while True:
        partial = algo_folder / f"{slug}_{run_id}{PARTIAL_SUFFIX}"
        if not (algo_folder / f"{slug}_{run_id}").exists():
            try:
                partial.mkdir(parents=True)  # its parents too, also if a run that failed to start removed them
                return partial
            except FileExistsError:
                pass
        run_id += 1


def missing_folders(folder: Path) -> list[Path]:
    """:return: ``folder`` and those of its parents that do not exist, deepest first: what creating it creates"""
    return [path for path in (folder, *folder.parents) if not path.exists()]


def remove_unstarted_run(partial: Path, created: list[Path]) -> None:
    """
    Remove the folder of a run that failed before it started, and the parent folders made for it that it leaves empty.

    :param partial: The run folder (the caller holds its lock, or it is unlocked)
    :param created: Its parents that did not exist before (:func:`missing_folders`), deepest first
    """
    shutil.rmtree(partial)
    for folder in created:
        try:
            folder.rmdir()
        except OSError:  # not empty: another run uses it
            return


def final_folder(partial: Path) -> Path:
    """:return: Where a partial run folder goes once it is complete"""
    return partial.with_name(partial.name.removesuffix(PARTIAL_SUFFIX))


@contextmanager
def run_lock(partial: Path) -> Iterator[None]:
    """
    Hold the lock of a partial run folder (released when the block ends or the process dies).

    :param partial: The folder
    :raises BlockingIOError: When another live process holds it
    """
    with open(partial / LOCK_FILE, "a") as file:
        fcntl.flock(file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        yield


def is_locked(partial: Path) -> bool:
    """:return: Whether a live run holds the folder's lock"""
    try:
        with run_lock(partial):
            return False
    except BlockingIOError:
        return True


def finish_run(partial: Path) -> Path:
    """
    Rename a complete partial folder to its final name (the caller holds its lock).

    :param partial: The folder
    :return: The final folder
    """
    (partial / LOCK_FILE).unlink()
    final = final_folder(partial)
    partial.rename(final)
    return final


def remove_run_files(partial: Path, slug: str) -> None:
    """
    Remove what a run wrote into its partial folder, so that it can start over; other files (a user's) stay.

    :param partial: The folder (the caller holds its lock)
    :param slug: The dataset slug, which names the final model
    """
    patterns = [*RUN_FILES, f"{slug}.zip", f"{slug}.detector.pt", f"{slug}.online.pt"]
    # atomic_path's temporaries, left by a killed process: ".<name>.<random>" (nested, in folders of earlier versions)
    for pattern in [*patterns, *(f".*{pattern}.*" for pattern in patterns)]:
        for path in partial.glob(pattern):
            if path.is_file():
                path.unlink()


def same_config(folder: Path, hyperparams: dict[str, Any]) -> bool:
    """
    :param folder: A run folder, ``<log-folder>/<algo>/<slug>_<n>``
    :param hyperparams: Resolved hyperparameters, seed included
    :return: Whether the run was started with ``hyperparams``. A hyperparameter its ``config.yml`` lacks matches
        when ``hyperparams`` hold it at the algorithm's default: an argument added to the algorithm since the run
        started, whose default keeps the earlier behaviour, does not make finished runs look different
    """
    stored = _run_file(folder / CONFIG_FILE)
    if stored is None:
        return False
    current = _as_written(hyperparams)
    defaults = _written_defaults(folder.parent.name)
    added = {key for key in current.keys() - stored.keys() if key in defaults and defaults[key] == current[key]}
    return stored == {key: value for key, value in current.items() if key not in added}


@functools.cache
def _written_defaults(algo: str) -> dict[str, Any]:
    """:return: The defaults of the algorithm registered as ``algo`` as ``config.yml`` reads back (none if unknown)"""
    return _as_written(hyperparameter_defaults(ALGOS[algo])) if algo in ALGOS else {}


def _as_written(hyperparams: dict[str, Any]) -> dict[str, Any]:
    """:return: ``hyperparams`` as ``config.yml`` reads back, without the required arguments (no default)"""
    given = {key: value for key, value in hyperparams.items() if value is not inspect.Parameter.empty}
    return yaml.safe_load(yaml.safe_dump(plain_data(given)))


def find_run(
    algo_folder: Path,
    slug: str,
    hyperparams: dict[str, Any],
    partial: bool = False,
    arguments: dict[str, Any] | None = None,
) -> Path | None:
    """
    :param algo_folder: ``<log-folder>/<algo>``
    :param slug: The dataset slug
    :param hyperparams: Resolved hyperparameters, seed included
    :param partial: Look for an interrupted run (unlocked partial folder) instead of a finished one
    :param arguments: Command-line arguments the run must also have had (in its ``args.yml``), such as the
        evaluation settings, which are not hyperparameters
    :return: The latest such run with these hyperparameters, or None
    """
    for folder in reversed(list_runs(algo_folder, slug, partial)):
        matches = same_config(folder, hyperparams) and same_arguments(folder, arguments or {})
        if matches and not (partial and is_locked(folder)):
            return folder
    return None


def logged_datasets(log_folder: Path) -> list[str]:
    """
    :param log_folder: A log folder, ``<log-folder>/<algo>/<slug>_<n>/`` inside
    :return: The dataset ids (``env`` in ``args.yml``) of its finished runs, each once, sorted
    """
    found = set()
    for path in log_folder.glob(f"*/*/{ARGS_FILE}"):
        if not path.parent.name.endswith(PARTIAL_SUFFIX):
            env = (_run_file(path) or {}).get("env")
            if isinstance(env, str):
                found.add(env)
    return sorted(found)


def same_arguments(folder: Path, arguments: dict[str, Any]) -> bool:
    """:return: Whether the run in ``folder`` was started with these command-line argument values"""
    if not arguments:
        return True
    saved = _run_file(folder / ARGS_FILE) or {}
    return all(saved.get(key) == value for key, value in arguments.items())


def _run_file(path: Path) -> dict[str, Any] | None:
    """:return: The mapping in a run's ``config.yml`` / ``args.yml``; None when the file is missing or holds no mapping"""
    content = load_yaml(path) if path.is_file() else None
    return content if isinstance(content, dict) else None


def checkpoints(folder: Path) -> dict[int, Path]:
    """:return: The complete checkpoints ``rl_model_<steps>_steps.zip`` of a run folder, by step"""
    found = {}
    for path in folder.glob("rl_model_*_steps.zip"):
        match = CHECKPOINT_PATTERN.fullmatch(path.name)
        if match:
            found[int(match.group(1))] = path
    return dict(sorted(found.items()))


def online_transitions_path(model_path: str | os.PathLike) -> Path:
    """:return: Where the online transitions of a model being fine-tuned are saved: ``model.zip`` -> ``model.online.pt``"""
    path = Path(model_path)
    return path.with_name(f"{path.stem}.online.pt")


def save_model(model: OfflineAlgorithm, path: Path) -> None:
    """
    Save a model, and the online transitions of a model being fine-tuned beside it, so that ``path`` only ever
    names a complete zip: each file is written atomically and the zip last (an RLAD model's own ``save()`` writes
    its detector before its zip).

    :param model: The model
    :param path: The ``.zip`` path
    """
    if model.finetune_start is not None:
        model.save_replay_buffer(online_transitions_path(path))
    model.save(path)
