"""
Command line of the Q-value analysis (paper sections 5.1, 5.2 and A.3)::

    python -m sb3_rlad.analysis qstar --env Pendulum-v1 --steps 20000 --work-dir runs/qstar-pendulum [--seed 0]
    python -m sb3_rlad.analysis ood --dataset mini-d4rl/hopper/medium-v0 -o out/ [--random-steps 10000] \\
        [--threshold-factor 10] [--threshold-samples N] [--mc-samples 50] [--dropout 0.1] [--epochs N] [--seed 0]
    python -m sb3_rlad.analysis qdiff --dataset mini-d4rl/hopper/medium-v0 --qstar hopper-sac.zip --trust-files \\
        --models RLAD-SAC=rlad_sac:run1/model.zip SAC=sac:run2/model.zip -o out/ [--ood out/ood.npz] [--n-normal 10000]
    python -m sb3_rlad.analysis qrank --dataset mini-d4rl/walker2d/medium-v0 --qstar walker2d-sac.zip --trust-files \\
        --models RLAD-SAC=rlad_sac:run1/model.zip -o out/ [--n-normal 10000] [--before-termination 30]
    python -m sb3_rlad.analysis tsne --dataset mini-d4rl/hopper/medium-v0 -o out/ [--ood out/ood.npz] [--n-per-set 1000]
    python -m sb3_rlad.analysis pendulum-q --qstar pendulum-sac.zip --trust-files \\
        --models RLAD-SAC=rlad_sac:run/model.zip -o out/
    python -m sb3_rlad.analysis fqe -f logs/ --algo rlad_sac td3_bc --env mini-d4rl/hopper/medium-v0 -o fqe.csv \\
        [--checkpoints] [--exp-id N] [--dataset ID ...] [--n-steps 10000] [--gamma 0.99]

A model is ``[LABEL=]ALGO:PATH``: ALGO is a name of the train CLI (``rlad_sac``, ``sac``, ...) or a dotted
class path (``sb3_rlad.cql.CQL``). ``qdiff`` and ``tsne`` extract ``D_ood`` (and write ``ood.npz``) unless
``--ood`` names a file that ``ood`` wrote. The ``Q*`` proxy is an SB3 SAC zip, which SB3's ``load()`` unpickles:
``--trust-files`` loads it, only for files you made or trust. ``fqe`` fits a fitted Q evaluation
(:class:`~sb3_rlad.ope.FQE`) per saved policy of finished runs and ranks them against their evaluated scores.
"""

import argparse
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from sb3_rlad.common.files import write_text
from sb3_rlad.common.names import ALGORITHM_CLASSES, normalized_dataset_id
from sb3_rlad.common.overrides import set_num_threads

# The analysis modules are imported by the subcommands: --help and a bad flag answer without loading torch
if TYPE_CHECKING:
    from sb3_rlad.analysis.ood import OODResult
    from sb3_rlad.analysis.qvalues import QFunction
    from sb3_rlad.common.offline_buffer import OfflineReplayBuffer

OOD_FILE = "ood.npz"
QSTAR_LABEL = "online SAC (Q*)"


def main(argv: Sequence[str] | None = None) -> int:
    """
    Run the command line.

    :param argv: Arguments without the program name (default: ``sys.argv[1:]``)
    :return: Exit status: 0 on success, 2 on bad input
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    args = _parser().parse_args(argv)
    args.argv = argv
    try:
        set_num_threads(getattr(args, "num_threads", -1))
        COMMANDS[args.command](args)
    except (ValueError, FileNotFoundError) as error:  # the files' content errors are ValueErrors
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m sb3_rlad.analysis", description="Q-value analysis of trained models.")
    commands = parser.add_subparsers(dest="command", required=True)
    qstar = commands.add_parser("qstar", help="train (or resume) the online SB3 SAC whose critic is the Q* proxy")
    qstar.add_argument("--env", required=True, help="Gymnasium env id of the dataset")
    qstar.add_argument("--steps", type=int, required=True, help="online env steps")
    qstar.add_argument("--work-dir", required=True, help="folder of the resumable run")
    qstar.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    qstar.add_argument("--eval-freq", type=int, default=5_000, help="steps between evaluations and checkpoints (default 5000)")
    qstar.add_argument("--learning-starts", type=int, default=1_000, help="random warm-up steps (default 1000)")
    ood = argparse.ArgumentParser(add_help=False)
    ood.add_argument("--random-steps", type=int, default=10_000, help="random-policy steps tested for D_ood (default 10000)")
    ood.add_argument("--threshold-factor", type=float, default=10.0, help="x the largest dataset variance (default 10)")
    ood.add_argument("--threshold-samples", type=int, help="dataset pairs the largest variance is taken over (default all)")
    ood.add_argument("--mc-samples", type=int, default=50, help="MC dropout passes per pair (default 50)")
    ood.add_argument("--dropout", type=float, default=0.1, help="dropout probability of the autoencoder (default 0.1)")
    ood.add_argument("--epochs", type=int, help="autoencoder epochs (default: about 5000 gradient steps)")
    runtime = argparse.ArgumentParser(add_help=False)
    runtime.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    runtime.add_argument("--device", default="cpu", help="torch device (default cpu)")
    runtime.add_argument("--num-threads", type=int, default=-1, help="torch threads (-1: torch's default)")
    common = argparse.ArgumentParser(add_help=False, parents=[runtime])
    common.add_argument("-o", "--output", required=True, help="output folder")
    dataset = argparse.ArgumentParser(add_help=False)
    dataset.add_argument("--dataset", required=True, help="Minari dataset id (D)")
    with_ood = argparse.ArgumentParser(add_help=False)
    with_ood.add_argument("--ood", help=f"an {OOD_FILE} written by 'ood' (default: extract D_ood now)")
    models = argparse.ArgumentParser(add_help=False)
    models.add_argument("--models", nargs="+", default=[], metavar="[LABEL=]ALGO:PATH", help="trained models")
    models.add_argument("--reduce", choices=["min", "mean"], default="min", help="over the critic's Q-networks (default min)")
    models.add_argument(
        "--trust-files",
        action="store_true",
        help="unpickle model zips that need it (SB3's own, such as the Q* proxy); only for files you trust",
    )
    commands.add_parser("ood", parents=[common, dataset, ood], help="extract D_ood (autoencoder + MC dropout) into ood.npz")
    against_qstar = argparse.ArgumentParser(add_help=False)
    against_qstar.add_argument("--qstar", required=True, help="zip of the online SB3 SAC (Q* proxy)")
    against_qstar.add_argument("--n-normal", type=int, default=10_000, help="pairs drawn from D (default 10000)")
    qdiff_parents = [common, dataset, ood, with_ood, models, against_qstar]
    qdiff = commands.add_parser("qdiff", parents=qdiff_parents, help="Q - Q* on D and D_ood")
    qdiff.add_argument("--weights-from", help="label of the RLAD model whose weights the others get (default: the first)")
    qrank = commands.add_parser(
        "qrank",
        parents=[common, dataset, models, against_qstar],
        help="the critic's ranking of pi(s) against the data's action, and Q*'s",
    )
    qrank.add_argument(
        "--before-termination",
        type=int,
        default=30,
        help="a second set: pairs at most this many steps before a termination (default 30; 0: none)",
    )
    tsne = commands.add_parser("tsne", parents=[common, dataset, ood, with_ood], help="t-SNE of D and D_ood")
    tsne.add_argument("--n-per-set", type=int, default=1_000, help="pairs embedded per set (default 1000)")
    tsne.add_argument("--perplexity", type=float, default=30.0, help="t-SNE perplexity (default 30)")
    pendulum = commands.add_parser("pendulum-q", parents=[common, models], help="Pendulum Q-functions on 2-D grids")
    pendulum.add_argument("--qstar", help="zip of an online SB3 SAC, shown first")
    pendulum.add_argument("--points", type=int, default=101, help="grid points per axis (default 101)")
    pendulum.add_argument("--action", type=float, default=0.0, help="torque of the angle x velocity grid (default 0)")
    pendulum.add_argument("--velocity", type=float, default=0.0, help="velocity of the angle x torque grid (default 0)")
    _add_fqe_parser(commands, runtime)
    return parser


def _add_fqe_parser(commands: "argparse._SubParsersAction[argparse.ArgumentParser]", runtime: argparse.ArgumentParser) -> None:
    fqe = commands.add_parser(
        "fqe",
        parents=[runtime],
        help="fitted Q evaluation of the saved policies of finished runs, ranked against their evaluated scores",
    )
    fqe.add_argument("-f", "--folder", default="logs", help="log folder of the runs (default logs)")
    fqe.add_argument(
        "--algo",
        nargs="+",
        required=True,
        choices=list(ALGORITHM_CLASSES),
        metavar="ALGO",
        help="--algo names of the runs (rlad_sac, td3_bc, ...)",
    )
    fqe.add_argument("--env", required=True, help="dataset id the runs were trained on")
    fqe.add_argument("--exp-id", type=int, default=0, help="run id of each algorithm (default 0: all finished runs)")
    fqe.add_argument("--checkpoints", action="store_true", help="the runs' checkpoints instead of their final models")
    fqe.add_argument("--dataset", nargs="+", help="Minari dataset(s) FQE fits on (default: --env)")
    fqe.add_argument("--n-steps", type=int, default=10_000, help="FQE gradient steps per policy (default 10000)")
    fqe.add_argument("--gamma", type=float, default=0.99, help="discount of the estimated return (default 0.99)")
    fqe.add_argument("-o", "--output", required=True, help="the table's CSV file; its markdown goes beside it (.md)")
    fqe.add_argument(
        "--trust-files", action="store_true", help="unpickle model zips that need it (older ones); only for files you trust"
    )


def _model_specs(specs: Sequence[str]) -> dict[str, tuple[str, str]]:
    """``[LABEL=]ALGO:PATH`` -> {label: (algo, path)}; the label defaults to the algorithm name."""
    parsed: dict[str, tuple[str, str]] = {}
    for spec in specs:
        head, separator, path = spec.partition(":")
        label, _, algo = head.rpartition("=")
        if not separator or not algo or not path:
            raise ValueError(f"--models expects [LABEL=]ALGO:PATH, got {spec!r}")
        label = label or algo
        if label in parsed:
            raise ValueError(f"Two models are labelled {label!r}: give each one a label (LABEL=ALGO:PATH)")
        parsed[label] = (algo, path)
    return parsed


def _q_functions(args: argparse.Namespace) -> "dict[str, QFunction]":
    from sb3_rlad.analysis.qvalues import QFunction, load_model

    return {
        label: QFunction(load_model(algo, path, args.device, args.trust_files), args.reduce)
        for label, (algo, path) in _model_specs(args.models).items()
    }


def _raw_dataset(args: argparse.Namespace) -> "OfflineReplayBuffer":
    from sb3_rlad.common.offline_buffer import OfflineReplayBuffer

    return OfflineReplayBuffer.from_minari(args.dataset, device="cpu")


def _ood_set(args: argparse.Namespace, buffer: "OfflineReplayBuffer") -> "OODResult":
    from sb3_rlad.analysis.ood import MCDropoutAutoencoder, OODExtractor, OODResult, extract_ood

    if getattr(args, "ood", None):
        return OODResult.load(args.ood)
    extractor = OODExtractor(
        threshold_factor=args.threshold_factor,
        threshold_samples=args.threshold_samples,
        autoencoder=MCDropoutAutoencoder(dropout=args.dropout, mc_samples=args.mc_samples),
        fit_kwargs={"epochs": args.epochs, "device": args.device},
        seed=args.seed,
    )
    result = extract_ood(buffer, args.random_steps, extractor, seed=args.seed)
    output = Path(args.output)
    output.mkdir(parents=True, exist_ok=True)
    result.save(output / OOD_FILE)
    print(
        f"D_ood of {args.dataset}: {len(result.ood):,} of {result.n_candidates:,} random-policy pairs above the threshold "
        f"{result.threshold:.4g} ({args.threshold_factor:g} x the largest dataset variance {result.max_train_variance:.4g}); "
        f"wrote {output / OOD_FILE}"
    )
    return result


def _ood(args: argparse.Namespace) -> None:
    _ood_set(args, _raw_dataset(args))


def _qdiff(args: argparse.Namespace) -> None:
    from sb3_rlad.analysis.figures import plot_weight_q_difference
    from sb3_rlad.analysis.qvalues import (
        QFunction,
        dataset_pairs,
        load_qstar,
        q_difference_table,
        summary_markdown,
        summary_table,
    )

    if not args.models:
        raise ValueError("qdiff needs --models")
    buffer = _raw_dataset(args)
    sets = [dataset_pairs(buffer, args.n_normal, args.seed), _ood_set(args, buffer).ood]
    q_star = QFunction(load_qstar(args.qstar, args.device, args.trust_files), args.reduce)
    table = q_difference_table(_q_functions(args), q_star, [pairs for pairs in sets if len(pairs) > 0], args.weights_from)
    output = Path(args.output)
    figure = plot_weight_q_difference(table, output / "qdiff_weights.png")
    summary = summary_table(table)
    write_text(output / "qdiff_summary.csv", summary.to_csv())
    write_text(output / "qdiff_summary.md", summary_markdown(summary))
    print(summary.to_string(float_format=lambda value: f"{value:.3f}"))
    print(f"wrote {figure}, {figure.with_suffix('.csv')}, {output / 'qdiff_summary.csv'}, {output / 'qdiff_summary.md'}")


def _qrank(args: argparse.Namespace) -> None:
    from sb3_rlad.analysis.qvalues import QFunction, dataset_pairs, load_qstar, summary_markdown
    from sb3_rlad.analysis.ranking import action_ranking_table

    if not args.models:
        raise ValueError("qrank needs --models")
    buffer = _raw_dataset(args)
    sets = [dataset_pairs(buffer, args.n_normal, args.seed)]
    if args.before_termination:
        name = f"D, <= {args.before_termination} steps before a termination"
        sets.append(dataset_pairs(buffer, args.n_normal, args.seed, name, before_termination=args.before_termination))
    q_star = QFunction(load_qstar(args.qstar, args.device, args.trust_files), args.reduce)
    table = action_ranking_table(_q_functions(args), q_star, [pairs for pairs in sets if len(pairs) > 0])
    output = Path(args.output)
    write_text(output / "qrank.csv", table.to_csv())
    write_text(output / "qrank.md", summary_markdown(table))
    print(table.to_string(float_format=lambda value: f"{value:.3f}"))
    print(f"wrote {output / 'qrank.csv'} and {output / 'qrank.md'}")


def _tsne(args: argparse.Namespace) -> None:
    from sb3_rlad.analysis.figures import plot_tsne, tsne_table
    from sb3_rlad.analysis.qvalues import dataset_pairs

    buffer = _raw_dataset(args)
    sets = [dataset_pairs(buffer, args.n_per_set, args.seed), _ood_set(args, buffer).ood]
    table = tsne_table(sets, buffer.action_space, args.n_per_set, args.perplexity, args.seed)
    figure = plot_tsne(table, Path(args.output) / "tsne.png", title=f"t-SNE of D and D_ood, {args.dataset}")
    print(f"wrote {figure} and {figure.with_suffix('.csv')}")


def _pendulum_q(args: argparse.Namespace) -> None:
    from sb3_rlad.analysis.figures import pendulum_q_table, plot_pendulum_q
    from sb3_rlad.analysis.qvalues import QFunction, load_qstar

    q_functions = (
        {}
        if args.qstar is None
        else {QSTAR_LABEL: QFunction(load_qstar(args.qstar, args.device, args.trust_files), args.reduce)}
    )
    q_functions.update(_q_functions(args))
    if not q_functions:
        raise ValueError("pendulum-q needs --models or --qstar")
    table = pendulum_q_table(q_functions, args.points, args.action, args.velocity)
    figure = plot_pendulum_q(table, Path(args.output) / "pendulum_q.png")
    statistics = table.groupby(["grid", "model"], sort=False)["q"].agg(["mean", "min", "max"])
    print(statistics.to_string(float_format="{:.1f}".format))
    print(f"wrote {figure} and {figure.with_suffix('.csv')}")


def _qstar(args: argparse.Namespace) -> None:
    from sb3_rlad.analysis.qvalues import train_qstar

    path = train_qstar(args.env, args.steps, args.work_dir, args.seed, args.eval_freq, args.learning_starts)
    print(f"Q* proxy: {path}")


def _fqe(args: argparse.Namespace) -> None:
    output = Path(args.output)
    if output.suffix != ".csv":
        raise ValueError(f"-o/--output must be a .csv file (its markdown goes beside it), got {args.output!r}")
    if args.n_steps < 1:
        raise ValueError(f"--n-steps must be a whole number of gradient steps >= 1, got {args.n_steps}")
    from sb3_rlad.analysis.fqe_ranking import fqe_table, ranking_markdown, ranking_summary, run_folders, run_policies
    from sb3_rlad.common.offline_buffer import OfflineReplayBuffer

    env = normalized_dataset_id(args.env)
    policies = run_policies(run_folders(Path(args.folder), args.algo, env, args.exp_id), env, args.checkpoints)
    dataset = OfflineReplayBuffer.from_minari(args.dataset or env, device=args.device)
    table = fqe_table(
        policies, dataset, args.n_steps, device=args.device, trusted=args.trust_files, seed=args.seed, gamma=args.gamma
    )
    summary = ranking_markdown(table, ranking_summary(table))
    settings = (
        f"FQE: {args.n_steps:,} gradient steps per policy on {dataset.dataset_name}, gamma {args.gamma:g}, seed "
        f"{args.seed}. Made by: `python -m sb3_rlad.analysis {shlex.join(args.argv)}`"
    )
    write_text(output, table.to_csv(index=False))
    write_text(output.with_suffix(".md"), f"{summary}\n{settings}\n")
    print(summary, end="")
    print(f"wrote {output} and {output.with_suffix('.md')}")


COMMANDS = {
    "qstar": _qstar,
    "ood": _ood,
    "qdiff": _qdiff,
    "qrank": _qrank,
    "tsne": _tsne,
    "pendulum-q": _pendulum_q,
    "fqe": _fqe,
}

if __name__ == "__main__":
    sys.exit(main())
