"""
Run a grid of offline runs (algorithms x datasets x seeds) and aggregate it into the paper's table and figure.

``python -m sb3_rlad.benchmark --algos rlad_sac,sac --datasets paper-mujoco --seeds 0-4 -f logs/``

Each run is ``python -m sb3_rlad.train`` with the D4RL protocol (evaluation every ``--eval-freq`` steps,
``--eval-episodes`` deterministic episodes, ``zoo_configs/<algo>.yml``). A run already finished with the same
hyperparameters and seed is skipped (checked again when its turn comes, so that a run another invocation finished
meanwhile is not run twice, and one it is running is waited for); a crashed run is retried once (it resumes from its
last checkpoint); ``--aggregate-only`` starts no run and makes the table of the finished ones. The normalized scores
(last and best evaluation, mean +- std over seeds, per dataset and averaged) are written to ``--output-folder``
(default ``<log-folder>/benchmark/``): ``runs.csv``, ``summary.csv``, ``summary.md`` and ``learning_curves.png``,
with the training diagnostics of every run (its last mean Q and entropy coefficient in ``diagnostics.md``, their
curves in ``diagnostics.png``).

``--backend ray`` runs each run as a Ray task (one CPU; a share of a GPU when the cluster has one) on a
local Ray of ``--max-workers`` CPUs, or on an existing cluster with ``--ray-address``; the output is the
same as the local backend's.
"""

import argparse
import importlib.util
import itertools
import os
import re
import shlex
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from sb3_rlad import __version__, train
from sb3_rlad.common.files import write_text
from sb3_rlad.datasets import PENDULUM_DATASET_ID
from sb3_rlad.zoo.aggregate import (
    diagnostics_table,
    markdown_table,
    plot_diagnostics,
    plot_learning_curves,
    run_table,
    summary_table,
)
from sb3_rlad.zoo.algos import ALGOS
from sb3_rlad.zoo.backends import Display, Job, Outcome, run_local, run_ray, silence_stdout
from sb3_rlad.zoo.config import ConfigError
from sb3_rlad.zoo.experiment import run_hyperparams
from sb3_rlad.zoo.runs import CONFIG_FILE, find_run, is_locked, list_runs, run_slug, same_arguments, same_config

MUJOCO_TASKS = [
    f"mini-d4rl/{env}/{level}-v0"
    for env in ("hopper", "walker2d", "halfcheetah")
    for level in ("medium", "medium-replay", "medium-expert")
]
ADROIT_TASKS = [f"D4RL/{env}/{level}-v2" for env in ("pen", "hammer", "door", "relocate") for level in ("human", "cloned")]
PRESETS: dict[str, list[str]] = {
    "paper-mujoco": MUJOCO_TASKS,
    "paper-adroit": ADROIT_TASKS,
    "paper": MUJOCO_TASKS + ADROIT_TASKS,
    "pendulum": [PENDULUM_DATASET_ID],
}
# Seconds between two looks at a run that another invocation is running
RUNNING_POLL_SECONDS = 30.0


def parse_seeds(text: str) -> list[int]:
    """
    :param text: ``"0-4"``, ``"0,2,5"`` or a mix (``"0-2,7"``)
    :return: The seeds
    :raise ValueError: For a part that is neither a seed nor an ascending range of seeds
    """
    seeds: list[int] = []
    for part in text.split(","):
        bounds = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if bounds is None or int(bounds[2] or bounds[1]) < int(bounds[1]):
            raise ValueError(f"seeds: {part!r} is neither a seed (a whole number >= 0) nor a range such as 0-4")
        seeds.extend(range(int(bounds[1]), int(bounds[2] or bounds[1]) + 1))
    return seeds


def seeds_argument(text: str) -> str:
    """:return: ``text``, once :func:`parse_seeds` reads it (the ``type`` of a ``--seeds`` option)"""
    try:
        parse_seeds(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from error
    return text


def union(*lists: str) -> str:
    """
    :param lists: Comma-separated lists (algorithms, dataset ids)
    :return: Their items as one comma-separated list, each once, in order of first appearance
    """
    return ",".join(dict.fromkeys(item for text in lists for item in text.split(",")))


def seed_union(*texts: str) -> str:
    """
    :param texts: Seeds as :func:`parse_seeds` reads them
    :return: All their seeds, each once, in ascending order
    """
    return ",".join(map(str, sorted({seed for text in texts for seed in parse_seeds(text)})))


def parse_datasets(text: str) -> list[str]:
    """
    :param text: Comma-separated dataset ids and preset names (:data:`PRESETS`)
    :return: The dataset ids
    """
    return list(dict.fromkeys(itertools.chain.from_iterable(PRESETS.get(item, [item]) for item in text.split(","))))


def make_parser() -> argparse.ArgumentParser:
    """:return: The parser of ``python -m sb3_rlad.benchmark``"""
    parser = argparse.ArgumentParser(prog="python -m sb3_rlad.benchmark", description=__doc__)
    parser.add_argument("--algos", default="rlad_sac,sac", help=f"Comma-separated algorithms of {sorted(ALGOS)}")
    parser.add_argument("--datasets", default="pendulum", help=f"Comma-separated dataset ids or presets {sorted(PRESETS)}")
    parser.add_argument("--seeds", type=seeds_argument, default="0-4", help="Seeds: 0-4, 0,1,2 or a mix (default 0-4)")
    parser.add_argument("-n", "--n-timesteps", type=int, default=-1, help="Gradient steps per run (default: the zoo config's)")
    parser.add_argument("--eval-freq", type=int, default=5000, help="Evaluate every n gradient steps; D4RL: 5000")
    parser.add_argument("--eval-episodes", type=int, default=10, help="Episodes per evaluation; D4RL: 10")
    parser.add_argument("--save-freq", type=int, default=100_000, help="Checkpoint every n gradient steps, for resuming")
    parser.add_argument("--log-interval", type=int, default=1000, help="Gradient steps between two training log dumps")
    parser.add_argument(
        "--finetune-steps", type=int, default=0, help="Environment steps of online fine-tuning after each run (default 0)"
    )
    parser.add_argument("--backend", choices=["local", "ray"], default="local", help="Where the runs execute")
    parser.add_argument("--ray-address", help="Address of an existing Ray cluster (default: a local Ray)")
    parser.add_argument("--max-workers", type=int, default=1, help="Runs at a time, or the local Ray's CPUs (default 1)")
    parser.add_argument("-f", "--log-folder", default="logs", help="Log folder")
    parser.add_argument(
        "-o", "--output-folder", help="Folder of the table, diagnostics and figures (default: <log-folder>/benchmark)"
    )
    parser.add_argument("-conf", "--conf-file", help="YAML file for every algorithm, or a folder of <algo>.yml files")
    parser.add_argument("-params", "--hyperparams", nargs="+", default=[], help="key:value overrides for every run")
    parser.add_argument("--device", default="auto", help="PyTorch device of the runs")
    parser.add_argument(
        "--aggregate-only", action="store_true", help="Start no run: aggregate the grid's finished runs (a partial table)"
    )
    return parser


def train_argv(args: argparse.Namespace, algo: str, dataset: str, seed: int) -> list[str]:
    """:return: The ``python -m sb3_rlad.train`` arguments of one run of the grid"""
    argv = ["--algo", algo, "--env", dataset, "--seed", str(seed), "-f", args.log_folder, "--eval-freq", str(args.eval_freq),
            "--eval-episodes", str(args.eval_episodes), "--save-freq", str(args.save_freq), "-n", str(args.n_timesteps),
            "--log-interval", str(args.log_interval),
            "--device", args.device, "--num-threads", "1"]  # fmt: skip
    if args.conf_file:
        conf = Path(args.conf_file)
        argv += ["-conf", str(conf / f"{algo}.yml" if conf.is_dir() else conf)]
    if args.finetune_steps > 0:
        argv += ["--finetune-steps", str(args.finetune_steps)]
    if args.hyperparams:
        argv += ["-params", *args.hyperparams]
    return argv


def resolve_run(argv: Sequence[str]) -> tuple[dict[str, Any], Path | None]:
    """
    :param argv: Arguments of ``python -m sb3_rlad.train``
    :return: The run's resolved hyperparameters, and its finished run folder (None while there is none)
    """
    hyperparams, algo_folder, slug, evaluation = _run_lookup(argv)
    return hyperparams, find_run(algo_folder, slug, hyperparams, arguments=evaluation)


def finished_run(job: Job) -> Path | None:
    """
    :return: The folder of ``job`` if another invocation finished it since the plan was made, else None; while
        another invocation is running it (its partial folder is locked), this waits for that run to end
    """
    hyperparams, algo_folder, slug, evaluation = _run_lookup(job.argv)
    while True:
        # Partial folders first: a run that ends between the two looks is then found finished, not missed
        running = any(_running(partial, hyperparams, evaluation) for partial in list_runs(algo_folder, slug, True))
        folder = find_run(algo_folder, slug, hyperparams, arguments=evaluation)
        if folder is not None or not running:
            return folder
        time.sleep(RUNNING_POLL_SECONDS)


def _run_lookup(argv: Sequence[str]) -> tuple[dict[str, Any], Path, str, dict[str, Any]]:
    """
    :return: What finds the run of the ``python -m sb3_rlad.train`` arguments ``argv``: its resolved
        hyperparameters, its algorithm folder, its dataset slug and its evaluation settings
    """
    train_args = train.make_parser().parse_args(argv)
    evaluation = {"eval_freq": train_args.eval_freq, "eval_episodes": train_args.eval_episodes}
    return run_hyperparams(train_args), Path(train_args.log_folder) / train_args.algo, run_slug(train_args.env), evaluation


def _running(partial: Path, hyperparams: dict[str, Any], evaluation: dict[str, Any]) -> bool:
    """
    :return: Whether a live process runs the partial folder with these hyperparameters and evaluation settings, or
        has only just started it (its run files are not written yet: look again)
    """
    if not _held(partial):
        return False
    written = (partial / CONFIG_FILE).is_file()
    return not written or (same_config(partial, hyperparams) and same_arguments(partial, evaluation))


def _held(partial: Path) -> bool:
    """:return: Whether a live process holds the partial folder; True if it has just gone (finished: look again)"""
    try:
        return is_locked(partial)
    except FileNotFoundError:
        return True


def plan(args: argparse.Namespace) -> tuple[list[Job], list[tuple[str, str, int, Path]]]:
    """
    :param args: Parsed arguments
    :return: The runs to do, and the ``(algo, dataset, seed, folder)`` of those already finished
    """
    todo, finished = [], []
    for algo, dataset, seed in itertools.product(
        args.algos.split(","), parse_datasets(args.datasets), parse_seeds(args.seeds)
    ):
        if algo not in ALGOS:
            raise ConfigError(f"Unknown algorithm {algo!r}; registered: {sorted(ALGOS)}")
        argv = train_argv(args, algo, dataset, seed)
        hyperparams, folder = resolve_run(argv)
        if folder is None:
            todo.append(Job(algo, dataset, seed, hyperparams["n_timesteps"], tuple(argv)))
        else:
            finished.append((algo, dataset, seed, folder))
    return todo, finished


def execute(args: argparse.Namespace, jobs: Sequence[Job], display: Display) -> list[Outcome]:
    """:return: The outcomes of the jobs on the chosen backend"""
    log_dir = Path(args.log_folder) / "benchmark" / "logs"
    if args.backend == "ray":
        gpu = args.device != "cpu"
        return run_ray(jobs, args.max_workers, log_dir, display, finished_run, args.ray_address, gpu=gpu)
    return run_local(jobs, args.max_workers, log_dir, display, finished_run)


def made_by(command: Sequence[str]) -> str:
    """
    :param command: The command line that made a table
    :return: A line naming the command, the package version and, in a git checkout, the commit
    """
    line = f"Made by `{shlex.join(command)}` with sb3-rlad {__version__}"
    checkout = Path(__file__).resolve().parent.parent
    completed = subprocess.run(["git", "-C", str(checkout), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return line + (f" at commit {completed.stdout.strip()}." if completed.returncode == 0 else ".")


def write_results(runs: pd.DataFrame, folder: Path, log_folder: Path, command: Sequence[str] = ()) -> pd.DataFrame:
    """
    Write ``runs.csv`` (each run's folder relative to the grid's log folder, so that the results move with it),
    ``summary.csv``, ``summary.md``, ``diagnostics.md``, ``learning_curves.png`` and ``diagnostics.png`` (the mean Q
    and entropy coefficient curves of every run).

    :param runs: Output of :func:`run_table`
    :param folder: Output folder
    :param log_folder: The grid's log folder
    :param command: The command line that made the tables: the markdown tables end with it (:func:`made_by`)
    :return: The summary table
    """
    folder.mkdir(parents=True, exist_ok=True)
    summary = summary_table(runs)
    relative = [os.path.relpath(run_folder, log_folder) for run_folder in runs["folder"]]
    write_text(folder / "runs.csv", runs.assign(folder=relative).to_csv(index=False))
    write_text(folder / "summary.csv", summary.to_csv(index=False))
    footer = f"\n{made_by(command)}\n" if command else ""
    write_text(folder / "summary.md", markdown_table(summary) + footer)
    write_text(folder / "diagnostics.md", diagnostics_table(runs) + footer)
    plot_learning_curves(runs, folder / "learning_curves.png")
    plot_diagnostics(runs, folder / "diagnostics.png")
    return summary


def say(text: str) -> None:
    """
    Print ``text``; once the reader of standard output has gone (``| head``), print nothing more and go on.

    :param text: The line(s) to print
    """
    try:
        print(text, flush=True)
    except BrokenPipeError:
        silence_stdout()


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    """
    :param argv: Command-line arguments (default: ``sys.argv[1:]``)
    :return: The summary table
    """
    parser = make_parser()
    args = parser.parse_args(argv)
    if args.max_workers < 1:
        parser.error(f"--max-workers must be a whole number >= 1, got {args.max_workers}")
    if args.ray_address and args.backend != "ray":
        parser.error("--ray-address needs --backend ray")
    if args.backend == "ray" and importlib.util.find_spec("ray") is None:
        parser.error('--backend ray needs Ray: pip install "sb3-rlad[ray]"')
    try:
        jobs, finished = plan(args)
    except ConfigError as error:
        parser.exit(2, f"{parser.prog}: error: {error}\n")
    total = len(jobs) + len(finished)
    if args.aggregate_only:
        say(f"{total} runs: {len(finished)} finished, {len(jobs)} left out (--aggregate-only)")
        jobs = []
    else:
        say(f"{total} runs: {len(finished)} already finished, {len(jobs)} to do on the {args.backend} backend")
    outcomes = []
    if jobs:
        with Display(len(jobs), len(finished)) as display:
            outcomes = execute(args, jobs, display)
    done = finished + [(o.job.algo, o.job.dataset, o.job.seed, o.folder) for o in outcomes if o.folder is not None]
    failed = [outcome for outcome in outcomes if outcome.folder is None]
    for outcome in failed:
        say(f"FAILED: {outcome.job.name} (python -m sb3_rlad.train {' '.join(outcome.job.argv)})\n{outcome.error}")
    if not done:
        parser.exit(1, "No finished run to aggregate\n")
    output = Path(args.output_folder or Path(args.log_folder) / "benchmark")
    command = ["python", "-m", "sb3_rlad.benchmark", *(sys.argv[1:] if argv is None else argv)]
    summary = write_results(run_table(done), output, Path(args.log_folder), command)
    say(f"\nNormalized scores (mean ± std over seeds), written to {output}:\n\n{markdown_table(summary)}")
    if failed:
        sys.exit(1)
    return summary


if __name__ == "__main__":
    main()
