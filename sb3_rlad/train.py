"""
Train an offline agent, RL Zoo style: ``python -m sb3_rlad.train --algo rlad_sac --env mini-d4rl/hopper/medium-v0 -f logs/``.

``--env`` names the dataset (its Minari id, and the entry of ``zoo_configs/<algo>.yml``); the run goes to
``<log-folder>/<algo>/<dataset-slug>_<run-id>/``. An interrupted run with the same hyperparameters and
seed resumes from its last checkpoint that loads (``--save-freq``) when the same command is run again; a run
continued (resumed, or ``-i``) keeps the ``--eval-freq`` and ``--eval-episodes`` of the evaluations it continues;
``-i`` continues the agent with the hyperparameters its zip holds (checked as ``-params`` values are) on the
dataset of ``--env``.
``--finetune-steps N`` continues the trained agent online for N environment steps in the same run folder
(``finetune()`` with the entry's ``finetune_kwargs``); the evaluations go on, ``evaluations.npz`` marking the
online ones (``online_timesteps``).
"""

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from sb3_rlad.common.names import ALGORITHM_CLASSES, PENDULUM_DATASET_ID
from sb3_rlad.common.overrides import ConfigError, StoreDict, error_message, number, set_num_threads

OPTIMIZE_FLAGS = ("-optimize", "--optimize-hyperparameters", "--optimize")


def make_parser() -> argparse.ArgumentParser:
    """:return: The parser of ``python -m sb3_rlad.train`` (RL Zoo's flag names, plus the offline ones)"""
    parser = argparse.ArgumentParser(prog="python -m sb3_rlad.train", description=__doc__)
    parser.add_argument("--algo", help="Offline algorithm", default="rlad_sac", choices=list(ALGORITHM_CLASSES))
    parser.add_argument("--env", help="Dataset id (Minari), also the zoo_configs entry", default=PENDULUM_DATASET_ID)
    parser.add_argument(
        "--dataset", nargs="+", help="Minari id(s) to load when they differ from --env (several: concatenated)"
    )
    parser.add_argument(
        "-tb", "--tensorboard-log", nargs="?", const="", default=None,
        help="Write TensorBoard events: into the run folder, or into DIR/<dataset-slug>/<run> when DIR is given",
    )  # fmt: skip
    parser.add_argument("-i", "--trained-agent", default="", help="Path to a trained agent (.zip) to continue training")
    parser.add_argument(
        "-n", "--n-timesteps", type=number, default=-1, help="Overwrite the number of gradient steps (1e6 reads as 1000000)"
    )
    parser.add_argument("--num-threads", type=int, default=-1, help="Number of threads for PyTorch (-1 to use default)")
    parser.add_argument("--log-interval", type=int, default=-1, help="Override log interval in gradient steps (-1: default)")
    parser.add_argument(
        "--eval-freq", type=int, default=5000, help="Evaluate every n gradient steps (<= 0: never); D4RL: 5000"
    )
    parser.add_argument("--eval-episodes", type=int, default=10, help="Episodes per evaluation; D4RL: 10")
    parser.add_argument("--save-freq", type=int, default=-1, help="Checkpoint every n gradient steps (<= 0: never)")
    parser.add_argument("-f", "--log-folder", default="logs", help="Log folder")
    parser.add_argument("--seed", type=int, default=-1, help="Random generator seed (-1: a random one)")
    parser.add_argument("--device", default="auto", help="PyTorch device (cpu, cuda, ...)")
    parser.add_argument("--verbose", type=int, default=1, help="Verbose mode (0: no output, 1: INFO)")
    parser.add_argument(
        "-params", "--hyperparams", type=str, nargs="+", action=StoreDict,
        help="Overwrite hyperparameters (e.g. learning_rate:0.01 policy_kwargs:\"dict(net_arch=[64, 64])\")",
    )  # fmt: skip
    parser.add_argument("-conf", "--conf-file", help="YAML file of hyperparameters (default: zoo_configs/<algo>.yml)")
    parser.add_argument("-P", "--progress", action="store_true", help="Display a progress bar using tqdm and rich")
    parser.add_argument("--detector", help="RLAD detector: a registered name or the path of a fitted .pt detector")
    parser.add_argument("--detector-epochs", type=int, help="Epochs of the detector's training (RLAD)")
    parser.add_argument(
        "--finetune-steps", type=int, default=0,
        help="Environment steps of online fine-tuning after the offline phase (with -i and no -n: fine-tune only)",
    )  # fmt: skip
    search = parser.add_argument_group("hyperparameter search (Optuna; rl_zoo3's flags)")
    search.add_argument(
        *OPTIMIZE_FLAGS, action="store_true", default=False, dest="optimize",
        help="Search the hyperparameters of zoo_configs/search_spaces.yml, each trial an ordinary run",
    )  # fmt: skip
    search.add_argument("--n-trials", type=int, default=20, help="Finished trials of the study, earlier ones included")
    search.add_argument("--n-jobs", type=int, default=1, help="Trials run in parallel (threads)")
    search.add_argument("--sampler", default="tpe", choices=["tpe", "random"], help="Optuna sampler")
    search.add_argument("--pruner", default="median", choices=["median", "none"], help="Optuna pruner")
    search.add_argument("--n-startup-trials", type=int, default=5, help="Trials before the sampler and the pruner act (>= 1)")
    search.add_argument("--fqe-steps", type=int, default=10_000, help="FQE gradient steps of --objective fqe")
    search.add_argument("--storage", help="Optuna storage: sqlite:///PATH or a file path (default: in memory)")
    search.add_argument("--study-name", help="Study name (default: <algo>-<env>)")
    search.add_argument(
        "--objective", default="return", choices=["return", "fqe"],
        help="Trial value: the mean return of the last evaluation, or the FQE estimate of the final policy (no env)",
    )  # fmt: skip
    parser.add_argument(
        "--trust-files", action="store_true",
        help="Unpickle model zips and build envs from a dataset's stored spec as is: this runs any code they hold, "
        "only for files you trust (default: both are loaded without running code from the file)",
    )  # fmt: skip
    return parser


def main(argv: Sequence[str] | None = None) -> Path:
    """
    :param argv: Command-line arguments (default: ``sys.argv[1:]``)
    :return: The finished run folder
    """
    parser = make_parser()
    args = parser.parse_args(argv)
    # Imported once the arguments parse: --help and a bad flag answer without loading torch
    from stable_baselines3.common.logger import SummaryWriter

    from sb3_rlad.zoo.experiment import UNTRUSTED_FILE_ERRORS, resolve_seed, train

    if args.trained_agent and not (args.trained_agent.endswith(".zip") and Path(args.trained_agent).is_file()):
        parser.error(f"--trained-agent must be an existing .zip file, got {args.trained_agent!r}")
    if args.tensorboard_log is not None and SummaryWriter is None:
        parser.error("--tensorboard-log needs TensorBoard: pip install tensorboard")
    counts = {
        "--n-trials": args.n_trials,
        "--n-startup-trials": args.n_startup_trials,
        "--n-jobs": args.n_jobs,
        "--fqe-steps": args.fqe_steps,
    }
    for flag, value in counts.items() if args.optimize else ():
        if value < 1:
            parser.exit(2, f"{parser.prog}: error: {flag} must be >= 1, got {value}\n")
    try:
        set_num_threads(args.num_threads)
        args.seed = resolve_seed(args.seed)
        command = list(argv) if argv is not None else sys.argv[1:]
        return search(args, command, train) if args.optimize else train(args, command)
    except (ConfigError, OSError, *UNTRUSTED_FILE_ERRORS) as error:  # OSError: a file name too long, a full disk, ...
        parser.exit(2, f"{parser.prog}: error: {error_message(error)}\n")


def search(args: argparse.Namespace, argv: Sequence[str], train: Callable[..., Path]) -> Path:
    """
    :param args: Parsed arguments with ``--optimize``
    :param argv: The command line
    :param train: Trains one run (``sb3_rlad.zoo.experiment.train``)
    :return: The best trial's run folder; its hyperparameters are printed as a zoo entry
    """
    try:
        from sb3_rlad.zoo.search import best_entry, optimize
    except ImportError as error:
        raise ConfigError('--optimize needs Optuna: pip install "sb3-rlad[search]"') from error
    study = optimize(
        args, [arg for arg in argv if arg not in ("-optimize", "--optimize-hyperparameters", "--optimize")], train
    )
    print(best_entry(study, args))
    return Path(study.best_trial.user_attrs["run_folder"])


if __name__ == "__main__":
    main()
