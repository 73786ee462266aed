"""
Command line of the dataset builder::

    python -m sb3_rlad.datasets make pendulum [--steps 50000] [--seed 0] [--overwrite]
    python -m sb3_rlad.datasets make --env Hopper-v5 --levels random,medium --online-steps 200000 \\
        --dataset-steps 100000 --namespace mini-d4rl --work-dir runs/hopper [--seed 0] [--overwrite]
    python -m sb3_rlad.datasets make --env Hopper-v5 --policy agent.zip --noise 0.3 --name noisy \\
        --dataset-steps 100000 --namespace heldout --trust-files [--seed 0] [--overwrite]
    python -m sb3_rlad.datasets list
"""

import argparse
import sys
from collections.abc import Sequence

import minari
from minari.storage.datasets_root_dir import get_dataset_path

from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.common.safe_load import UnsafeModelFileError
from sb3_rlad.datasets.d4rl_protocol import LEVELS, build_d4rl_datasets
from sb3_rlad.datasets.d4rl_protocol import dataset_id as level_dataset_id
from sb3_rlad.datasets.from_policy import build_policy_dataset
from sb3_rlad.datasets.pendulum import make_pendulum_dataset
from sb3_rlad.datasets.writing import dataset_exists


def main(argv: Sequence[str] | None = None) -> int:
    """
    Run the command line.

    :param argv: Arguments without the program name (default: ``sys.argv[1:]``)
    :return: Exit status: 0 on success, 2 on bad input
    """
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command == "list":
        _list_datasets()
        return 0
    if (args.preset is None) == (args.env is None):
        parser.error("make: name the preset 'pendulum' or give --env (one of the two)")
    try:
        if args.preset == "pendulum":
            dataset_ids = [_make_pendulum(args)]
        elif args.policy is not None:
            dataset_ids = [_make_from_policy(parser, args)]
        else:
            dataset_ids = [dataset.spec.dataset_id for dataset in _make_d4rl(parser, args).values()]
    except (ValueError, FileExistsError, UnsafeModelFileError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    for dataset_id in dataset_ids:
        _describe(dataset_id)
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m sb3_rlad.datasets", description="Build and list offline RL datasets.")
    commands = parser.add_subparsers(dest="command", required=True)
    make = commands.add_parser("make", help="build datasets: the 'pendulum' preset, or D4RL's recipe for --env")
    make.add_argument("preset", nargs="?", choices=["pendulum"], help="uniform-random Pendulum-v1 (builds in seconds)")
    make.add_argument("--steps", type=int, default=50_000, help="pendulum: dataset steps (default 50000)")
    make.add_argument("--seed", type=int, default=0, help="seed of every random choice (default 0)")
    make.add_argument("--overwrite", action="store_true", help="replace datasets that already exist")
    make.add_argument("--env", help="Gymnasium env id, e.g. Hopper-v5 or AdroitHandPen-v1")
    make.add_argument("--levels", default=",".join(LEVELS), help=f"comma-separated, from {','.join(LEVELS)} (default: all)")
    make.add_argument("--online-steps", type=int, help="online SAC steps (required with --env)")
    make.add_argument("--dataset-steps", type=int, help="steps of the random/medium/expert datasets (required with --env)")
    make.add_argument("--namespace", default="sb3-rlad", help="Minari namespace of the ids (default sb3-rlad)")
    make.add_argument("--work-dir", help="folder of the resumable online run (required with --env)")
    make.add_argument("--eval-freq", type=int, default=10_000, help="online steps between evaluations (default 10000)")
    make.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation (default 5)")
    make.add_argument("--learning-starts", type=int, default=10_000, help="SAC warm-up steps (default 10000)")
    make.add_argument("--policy", help="an SB3 SAC zip: a dataset of its actions (with --env, --dataset-steps)")
    make.add_argument("--noise", type=float, default=0.0, help="--policy: Gaussian action noise std, in half ranges")
    make.add_argument("--name", default="policy", help="--policy: the dataset's name, <namespace>/<env>/<name>-v0")
    make.add_argument("--trust-files", action="store_true", help="--policy: unpickle the zip (SB3's SAC.load())")
    commands.add_parser("list", help="list the local Minari datasets")
    return parser


def _make_pendulum(args: argparse.Namespace) -> str:
    new_id = level_dataset_id(args.namespace, "Pendulum-v1", "random")
    if dataset_exists(new_id) and not args.overwrite:
        print(f"{new_id} already exists; loading it (--overwrite rebuilds it)")
        return new_id
    return make_pendulum_dataset(new_id, n_steps=args.steps, seed=args.seed, overwrite=args.overwrite).spec.dataset_id


def _make_d4rl(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, minari.MinariDataset]:
    missing = [option for option in ("online_steps", "dataset_steps", "work_dir") if getattr(args, option) is None]
    if missing:
        parser.error("make --env needs " + ", ".join("--" + option.replace("_", "-") for option in missing))
    return build_d4rl_datasets(
        args.env,
        [level.strip() for level in args.levels.split(",") if level.strip()],
        online_steps=args.online_steps,
        dataset_steps=args.dataset_steps,
        work_dir=args.work_dir,
        namespace=args.namespace,
        seed=args.seed,
        eval_freq=args.eval_freq,
        eval_episodes=args.eval_episodes,
        learning_starts=args.learning_starts,
        overwrite=args.overwrite,
        verbose=1,
    )


def _make_from_policy(parser: argparse.ArgumentParser, args: argparse.Namespace) -> str:
    if args.dataset_steps is None:
        parser.error("make --policy needs --dataset-steps")
    new_id = level_dataset_id(args.namespace, args.env, args.name)
    dataset = build_policy_dataset(
        args.policy, args.env, new_id, args.dataset_steps, args.noise, args.seed, args.trust_files, args.overwrite
    )
    print(f"wrote {new_id}: {dataset.total_episodes} episodes, {dataset.total_steps} steps")
    return new_id


def _describe(dataset_id: str) -> None:
    print(OfflineReplayBuffer.from_minari(dataset_id).describe())


def _list_datasets() -> None:
    print(f"MINARI_DATASETS_PATH: {get_dataset_path()}")
    for dataset_id, metadata in minari.list_local_datasets().items():
        print(f"{dataset_id}: {metadata['total_steps']} steps, {metadata['total_episodes']} episodes")


if __name__ == "__main__":
    sys.exit(main())
