"""
The score table: does RLAD work? The recommended RLAD setting, the RLAD paper's weights-only RLADSAC, the SPOT
and SAC-RND configurations, offline SAC and the baselines, at one budget and one evaluation protocol.

Usage::

    MINARI_DATASETS_PATH=/path/to/datasets python benchmarks/scores.py [--seeds 0-2] [-n 30000] \\
        [--algos rlad_sac,rlad_sac_paper,...] [--datasets ...] [--max-workers 2]

A thin caller of ``python -m sb3_rlad.benchmark``: every run is ``python -m sb3_rlad.train`` with the algorithm's
``zoo_configs/<algo>.yml`` entry, D4RL's protocol (an evaluation every 5,000 gradient steps, 10 deterministic
episodes, normalized score x100; ``last`` = the final evaluation, ``best`` = the best one), one torch thread per
run. Finished runs are skipped and interrupted ones resume from their last checkpoint (one every 10,000 steps), so
the script can be stopped and started again; the seeds run one after the other, so that a partial grid covers every
row. The table, the diagnostics (final mean Q and entropy coefficient of every run) and the figures are written
to ``<log folder>/benchmark/`` (``benchmarks/results/grid/benchmark/`` by default) after every seed; they cover
every finished run of the table's rows (the default ones and CQL, which is slow and runs only when asked: ``--algos
cql``), of the default datasets and seeds and of those given, not only the runs of this invocation.
``--aggregate-only`` writes them without starting a run.
"""

import argparse
import contextlib
from collections.abc import Sequence
from pathlib import Path

from sb3_rlad import benchmark

RESULTS = Path(__file__).parent / "results" / "grid"
ALGOS = "rlad_sac,rlad_sac_paper,spot,sac_rnd,sac,bc,td3_bc,iql"
TABLE_ALGOS = f"{ALGOS},cql"
DEFAULT_SEEDS = "0-2"
# The D4RL-protocol datasets: hopper, halfcheetah and walker2d (which has no expert data, so no medium-expert)
DATASETS = ",".join(
    f"mini-d4rl/{env}/{level}-v0"
    for env in ("hopper", "halfcheetah", "walker2d")
    for level in ("medium", "medium-replay", "medium-expert")
    if (env, level) != ("walker2d", "medium-expert")
)


def main(argv: Sequence[str] | None = None) -> None:
    """
    :param argv: Command-line arguments (default: ``sys.argv[1:]``)
    """
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", default=ALGOS, help=f"comma-separated zoo algorithms (default {ALGOS})")
    parser.add_argument("--datasets", default=DATASETS, help="comma-separated dataset ids or sb3_rlad.benchmark presets")
    parser.add_argument(
        "--seeds",
        type=benchmark.seeds_argument,
        default=DEFAULT_SEEDS,
        help=f"seeds, run one after the other (default {DEFAULT_SEEDS})",
    )
    parser.add_argument("-n", "--n-timesteps", type=int, default=30_000, help="gradient steps per run (default 30,000)")
    parser.add_argument("--max-workers", type=int, default=2, help="runs at a time (default 2)")
    parser.add_argument("-f", "--log-folder", type=Path, default=RESULTS, help=f"log folder (default {RESULTS})")
    parser.add_argument("--aggregate-only", action="store_true", help="start no run: write the table of the finished ones")
    args = parser.parse_args(argv)
    shared = ["-n", str(args.n_timesteps), "-f", str(args.log_folder), "--max-workers", str(args.max_workers),
              "--eval-freq", "5000", "--eval-episodes", "10", "--save-freq", "10000"]  # fmt: skip
    # The table covers the whole grid (the default rows, datasets and seeds, and those given), whichever part this
    # invocation runs: it is rewritten after every seed, so an interrupted grid leaves a table of all finished runs
    datasets = benchmark.union(DATASETS, ",".join(benchmark.parse_datasets(args.datasets)))
    table = ["--algos", benchmark.union(TABLE_ALGOS, args.algos), "--datasets", datasets,
             "--seeds", benchmark.seed_union(DEFAULT_SEEDS, args.seeds), "--aggregate-only"]  # fmt: skip
    if args.aggregate_only:
        benchmark.main([*shared, *table])
        return
    for seed in benchmark.parse_seeds(args.seeds):
        # A run that failed (a DivergenceError stops a run) is named by the runner, which then exits; the seeds go on
        with contextlib.suppress(SystemExit):
            benchmark.main([*shared, "--algos", args.algos, "--datasets", args.datasets, "--seeds", str(seed)])
        benchmark.main([*shared, *table])


if __name__ == "__main__":
    main()
