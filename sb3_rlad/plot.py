"""
Plot finished runs: ``python -m sb3_rlad.plot -f logs/ --algos rlad_sac,td3_bc --env mini-d4rl/hopper/medium-v0 -o a.png``.

One column per dataset: the normalized score of the evaluations (``evaluations.npz``), the mean Q and the entropy
coefficient (``progress.csv``) against gradient steps, each the mean over the seeds (the finished runs of the
algorithm on the dataset under ``-f``) with a +- std band, as ``rl_zoo3.plots`` and d3rlpy's ``plot-all`` draw
them. The figure's format is the output's suffix (``.png``, ``.svg`` or ``.pdf``).
"""

import argparse
from collections.abc import Sequence
from pathlib import Path

FORMATS = (".png", ".svg", ".pdf")


def find_runs(log_folder: Path, algos: Sequence[str], datasets: Sequence[str]) -> list[tuple[str, str, int, Path]]:
    """
    :param log_folder: The ``-f`` folder, ``<algo>/<dataset slug>_<n>/`` inside
    :param algos: Algorithm names
    :param datasets: Dataset ids
    :return: ``(algo, dataset, seed, folder)`` of every finished run of each algorithm on each dataset
    :raise FileNotFoundError: When an algorithm has no finished run on a dataset
    """
    from sb3_rlad.zoo.config import load_yaml
    from sb3_rlad.zoo.runs import ARGS_FILE, list_runs, run_slug

    runs = []
    for dataset in datasets:
        for algo in algos:
            folders = list_runs(log_folder / algo, run_slug(dataset))
            if not folders:
                raise FileNotFoundError(f"No finished run of {algo} on {dataset} in {log_folder / algo}")
            runs += [(algo, dataset, int(load_yaml(folder / ARGS_FILE)["seed"]), folder) for folder in folders]
    return runs


def make_parser() -> argparse.ArgumentParser:
    """:return: The parser of ``python -m sb3_rlad.plot``"""
    parser = argparse.ArgumentParser(prog="python -m sb3_rlad.plot", description=__doc__)
    parser.add_argument("-f", "--log-folder", required=True, help="Log folder of the runs")
    parser.add_argument("--algos", required=True, help="Comma-separated algorithms")
    parser.add_argument("--env", required=True, help="Comma-separated dataset ids")
    parser.add_argument("-o", "--output", required=True, help=f"The figure to write, one of {', '.join(FORMATS)}")
    return parser


def main(argv: Sequence[str] | None = None) -> Path:
    """
    :param argv: Command-line arguments (default: ``sys.argv[1:]``)
    :return: The figure written
    """
    parser = make_parser()
    args = parser.parse_args(argv)
    output = Path(args.output)
    if output.suffix not in FORMATS:
        parser.exit(2, f"{parser.prog}: error: -o must end in one of {', '.join(FORMATS)}, got {args.output!r}\n")
    # Imported once the arguments parse: --help and a bad flag answer without loading torch
    from sb3_rlad.zoo.aggregate import plot_curves, run_table

    try:
        runs = run_table(find_runs(Path(args.log_folder), args.algos.split(","), args.env.split(",")))
        plot_curves(runs, output)
    except (FileNotFoundError, OSError) as error:
        parser.exit(2, f"{parser.prog}: error: {error}\n")
    print(f"{len(runs)} runs plotted to {output}")
    return output


if __name__ == "__main__":
    main()
