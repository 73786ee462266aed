"""
The penalty sweep behind the recommended RLAD setting: the actor and target penalty strengths, the entropy
coefficient, the detector and the host, each setting as ``-params`` overrides of a zoo algorithm, read from
``benchmarks/penalty_sweep.yml``.

Usage::

    MINARI_DATASETS_PATH=/path/to/datasets python benchmarks/penalty_sweep.py [--settings NAME,NAME] \\
        [--datasets mini-d4rl/hopper/medium-v0,mini-d4rl/halfcheetah/medium-replay-v0] [--seeds 0] [-n 30000]

A thin caller of ``python -m sb3_rlad.benchmark`` (one log folder per setting under ``--log-folder``, finished
runs skipped, interrupted ones resumed), then one table of every setting run so far (the rows of earlier
invocations are kept): ``sweep.csv`` and ``sweep.md`` with the last and best normalized scores and each run's final
mean Q and entropy coefficient.
"""

import argparse
import contextlib
from collections.abc import Sequence
from pathlib import Path

import pandas as pd
import yaml

from sb3_rlad import benchmark
from sb3_rlad.common.files import write_text

RESULTS = Path(__file__).parent / "results" / "penalty_sweep"
# The settings, in the order they run: benchmarks/penalty_sweep.yml
SETTINGS_FILE = Path(__file__).with_suffix(".yml")


def load_settings(path: Path = SETTINGS_FILE) -> dict[str, tuple[str, list[str]]]:
    """
    :param path: A settings file: under ``settings``, each setting's ``algo`` and ``params`` (key: quoted value)
    :return: Each setting's zoo algorithm and ``-params`` overrides (``key:value``), in the file's order
    """
    with open(path) as file:
        settings = yaml.safe_load(file)["settings"]
    loaded: dict[str, tuple[str, list[str]]] = {}
    for name, setting in settings.items():
        params = setting["params"]
        unquoted = [key for key, value in params.items() if not isinstance(value, str)]
        if unquoted:
            raise ValueError(f"{path}: {name}: quote the values of {', '.join(unquoted)}, which YAML would convert")
        loaded[name] = (setting["algo"], [f"{key}:{value}" for key, value in params.items()])
    return loaded


SETTINGS = load_settings()
DATASETS = "mini-d4rl/hopper/medium-v0,mini-d4rl/halfcheetah/medium-replay-v0"


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    """
    :param argv: Command-line arguments (default: ``sys.argv[1:]``)
    :return: One row per setting and dataset
    """
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--settings", default=",".join(SETTINGS), help="comma-separated names (default: all)")
    parser.add_argument("--datasets", default=DATASETS, help=f"comma-separated dataset ids (default {DATASETS})")
    parser.add_argument("--seeds", type=benchmark.seeds_argument, default="0", help="seeds (default 0)")
    parser.add_argument("-n", "--n-timesteps", type=int, default=30_000, help="gradient steps per run (default 30,000)")
    parser.add_argument("--eval-freq", type=int, default=5000, help="gradient steps between evaluations (default 5,000)")
    parser.add_argument("--eval-episodes", type=int, default=10, help="episodes per evaluation (default 10)")
    parser.add_argument("--max-workers", type=int, default=2, help="runs at a time (default 2)")
    parser.add_argument("-f", "--log-folder", type=Path, default=RESULTS, help=f"log folder (default {RESULTS})")
    args = parser.parse_args(argv)
    tables = []
    for name in args.settings.split(","):
        algo, overrides = SETTINGS[name]
        folder = args.log_folder / name
        # A failed (diverged) run is named by the runner, which then exits; the table says which runs finished
        with contextlib.suppress(SystemExit):
            benchmark.main(["--algos", algo, "--datasets", args.datasets, "--seeds", args.seeds, "-n", str(args.n_timesteps),
                            "-f", str(folder), "--max-workers", str(args.max_workers), "--eval-freq", str(args.eval_freq),
                            "--eval-episodes", str(args.eval_episodes), "-params", *overrides])  # fmt: skip
        runs = folder / "benchmark" / "runs.csv"
        if runs.is_file():
            tables.append(pd.read_csv(runs).assign(setting=name))
    columns = ["setting", "dataset", "seed", "last", "best", "final_mean_q", "final_ent_coef"]
    # The table keeps the rows of earlier invocations (other settings or datasets); this one's replace theirs
    earlier = args.log_folder / "sweep.csv"
    table = pd.concat([*([pd.read_csv(earlier)] if earlier.is_file() else []), *(t[columns] for t in tables)])
    table = table.drop_duplicates(subset=["setting", "dataset", "seed"], keep="last").reset_index(drop=True)
    write_text(earlier, table[columns].to_csv(index=False))
    lines = ["| setting | dataset | seed | last | best | final mean Q | final ent_coef |", "|---|---|---|---|---|---|---|"]
    lines += [f"| {row.setting} | {row.dataset} | {row.seed} | {row.last:.1f} | {row.best:.1f} | {row.final_mean_q:.4g} | "
              f"{row.final_ent_coef:.3g} |" for row in table.itertuples()]  # fmt: skip
    write_text(args.log_folder / "sweep.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return table


if __name__ == "__main__":
    main()
