"""
The penalty sweep behind the recommended RLAD setting: the actor and target penalty strengths, the entropy
coefficient, the detector and the host, each setting as ``-params`` overrides of a zoo algorithm.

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

from sb3_rlad import benchmark
from sb3_rlad.common.files import write_text

RESULTS = Path(__file__).parent / "results" / "penalty_sweep"
# The score is ActionDensity's on atanh(a) unless a setting names another detector; no loss weights
DENSITY = ["detector:action_density", "detector_kwargs:dict(atanh_actions=True)", "weight_fn:none"]
# Observations standardized with the dataset's mean and std (TD3+BC's transform)
NORMALIZED = "dataset_kwargs:dict(normalize_observations=True)"
# ActionDensity with one component in place of its mixture
UNIMODAL = "detector_kwargs:dict(atanh_actions=True, n_components=1)"
# The recommended setting of the hopper entries, which the settings below it vary one value at a time
HOPPER_RECOMMENDED = [*DENSITY, "actor_penalty:1", "target_penalty:0", "ent_coef:0.05", NORMALIZED]
# The recommended setting of the other entries
RECOMMENDED = [*DENSITY, "actor_penalty:0.1", "target_penalty:0", "ent_coef:0.05", NORMALIZED]
# The penalty on CQL, which keeps its own observation standardization (its zoo default)
CQL_PENALTY = [*DENSITY, "actor_penalty:0.1", "target_penalty:0"]
# ReBRAC's recipe around the RLAD terms: LayerNorm critics, 3x256 networks, batch 1024, learning rate 1e-3
REBRAC_RECIPE = ["policy:LayerNormMlpPolicy", "policy_kwargs:dict(net_arch=[256, 256, 256])", "batch_size:1024",
                 "learning_rate:0.001"]  # fmt: skip
SETTINGS: dict[str, tuple[str, list[str]]] = {
    "sac_actor0.1_ent0.05": ("rlad_sac", [*DENSITY, "actor_penalty:0.1", "target_penalty:0", "ent_coef:0.05"]),
    "sac_actor0.3_ent0.05": ("rlad_sac", [*DENSITY, "actor_penalty:0.3", "target_penalty:0", "ent_coef:0.05"]),
    "sac_actor1_ent0.05": ("rlad_sac", [*DENSITY, "actor_penalty:1", "target_penalty:0", "ent_coef:0.05"]),
    "sac_actor0.1_ent0.05_normalized": ("rlad_sac", RECOMMENDED),
    "sac_actor0.3_ent0.05_normalized": (
        "rlad_sac",
        [*DENSITY, "actor_penalty:0.3", "target_penalty:0", "ent_coef:0.05", NORMALIZED],
    ),
    "sac_actor1_ent0.05_normalized": ("rlad_sac", HOPPER_RECOMMENDED),
    "sac_actor3_ent0.05_normalized": (
        "rlad_sac",
        [*DENSITY, "actor_penalty:3", "target_penalty:0", "ent_coef:0.05", NORMALIZED],
    ),
    # hopper-medium-expert's two behaviours are within 8% of each other in discounted return at gamma = 0.99
    "sac_actor1_ent0.05_normalized_gamma0.995": ("rlad_sac", [*HOPPER_RECOMMENDED, "gamma:0.995"]),
    # A min over ten critics (SAC-N's pessimism) where the data covers states thinly
    "sac_actor1_ent0.05_normalized_critics10": (
        "rlad_sac",
        [*HOPPER_RECOMMENDED, "policy_kwargs:dict(net_arch=[256, 256], n_critics=10)"],
    ),
    "sac_actor0.1_ent0.05_normalized_critics10": (
        "rlad_sac",
        [*RECOMMENDED, "policy_kwargs:dict(net_arch=[256, 256], n_critics=10)"],
    ),
    # Four times the batch: a steadier actor gradient between evaluations
    "sac_actor1_ent0.05_normalized_batch1024": ("rlad_sac", [*HOPPER_RECOMMENDED, "batch_size:1024"]),
    # rl-zoo's linear learning-rate decay to 0 over the run: calmer late updates where the last score swings
    "sac_actor1_ent0.05_normalized_lin": ("rlad_sac", [*HOPPER_RECOMMENDED, "learning_rate:lin_3e-4"]),
    "sac_actor0.1_ent0.05_normalized_lin": ("rlad_sac", [*RECOMMENDED, "learning_rate:lin_3e-4"]),
    # A single-Gaussian behaviour density, whose mode is the data's mean action (what BC fits), in place of the mixture
    "sac_actor1_ent0.05_normalized_unimodal": ("rlad_sac", [*HOPPER_RECOMMENDED, UNIMODAL]),
    "sac_actor0.1_ent0.05_normalized_unimodal": ("rlad_sac", [*RECOMMENDED, UNIMODAL]),
    # The density of the best half of the episodes by return: the pull towards the better behaviour of a mixture
    "sac_actor1_ent0.05_normalized_best0.5": ("rlad_sac", [*HOPPER_RECOMMENDED, "detector_best_episodes:0.5"]),
    "sac_actor0.1_ent0.05_normalized_best0.5": ("rlad_sac", [*RECOMMENDED, "detector_best_episodes:0.5"]),
    # A smaller fixed entropy coefficient: alpha log pi of a policy held narrow by the penalty is about half of
    # walker2d's reward per step at 0.05, and it enters every bootstrapped value
    "sac_actor0.1_ent0.01_normalized": (
        "rlad_sac",
        [*DENSITY, "actor_penalty:0.1", "target_penalty:0", "ent_coef:0.01", NORMALIZED],
    ),
    # A strong pull to the behaviour density with little entropy in the targets: on walker2d-medium the density's own
    # mode, used as a policy, scores like BC, and its critic ranks actions no better than chance
    "sac_actor1_ent0.01_normalized": (
        "rlad_sac",
        [*DENSITY, "actor_penalty:1", "target_penalty:0", "ent_coef:0.01", NORMALIZED],
    ),
    # The strong pull with little entropy on the density of the best half of the episodes
    "sac_actor1_ent0.01_normalized_best0.5": (
        "rlad_sac",
        [*DENSITY, "actor_penalty:1", "target_penalty:0", "ent_coef:0.01", NORMALIZED, "detector_best_episodes:0.5"],
    ),
    # The behaviour density fitted until its validation likelihood stops improving (at most 100 epochs) instead of
    # its default budget of about 5,000 gradient steps
    "sac_actor0.1_ent0.05_normalized_fit100": ("rlad_sac", [*RECOMMENDED, "detector_fit_kwargs:dict(epochs=100)"]),
    "sac_actor0.1_floor0_ent0.05_normalized": (
        "rlad_sac",
        [*DENSITY, "actor_penalty:0.1", "actor_penalty_floor:0", "target_penalty:0", "ent_coef:0.05", NORMALIZED],
    ),
    "sac_actor0.1_target0.1_ent0.05_normalized": (
        "rlad_sac",
        [*DENSITY, "actor_penalty:0.1", "target_penalty:0.1", "ent_coef:0.05", NORMALIZED],
    ),
    "sac_actor0.1_target0.1_ent0.05": ("rlad_sac", [*DENSITY, "actor_penalty:0.1", "target_penalty:0.1", "ent_coef:0.05"]),
    "sac_actor1_ent_auto": ("rlad_sac", [*DENSITY, "actor_penalty:1", "target_penalty:0", "ent_coef:auto"]),
    "sac_actor1_target0.3_ent0.05": ("rlad_sac", [*DENSITY, "actor_penalty:1", "target_penalty:0.3", "ent_coef:0.05"]),
    # CQL's own entropy tuning kept
    # The recommended setting (the plain constructor's) on ReBRAC's recipe, and with the score inside the target too
    "sac_rebrac_recipe": ("rlad_sac", REBRAC_RECIPE),
    "td3_rebrac_recipe": ("rlad_td3", REBRAC_RECIPE),
    "td3_rebrac_recipe_target0.1": ("rlad_td3", [*REBRAC_RECIPE, "target_penalty:0.1"]),
    "cql_actor0.1": ("rlad_cql", [*CQL_PENALTY, "compile_update:True"]),
    # CQL's learned coefficient rose at its optimizer's largest rate with the penalty on: fixed as on SAC
    "cql_actor0.1_ent0.05": ("rlad_cql", [*CQL_PENALTY, "ent_coef:0.05", "compile_update:True"]),
    "td3_actor0.03": ("rlad_td3", [*DENSITY, "actor_penalty:0.03", "target_penalty:0"]),
    "td3_actor0.1": ("rlad_td3", [*DENSITY, "actor_penalty:0.1", "target_penalty:0"]),
    # The recommended setting's penalty and standardized observations on the deterministic host (no entropy term)
    "td3_actor0.1_normalized": ("rlad_td3", [*DENSITY, "actor_penalty:0.1", "target_penalty:0", NORMALIZED]),
    "td3_actor1_normalized": ("rlad_td3", [*DENSITY, "actor_penalty:1", "target_penalty:0", NORMALIZED]),
    "td3_actor0.3": ("rlad_td3", [*DENSITY, "actor_penalty:0.3", "target_penalty:0"]),
    "td3_actor1": ("rlad_td3", [*DENSITY, "actor_penalty:1", "target_penalty:0"]),
    "td3_actor0.1_target0.03": ("rlad_td3", [*DENSITY, "actor_penalty:0.1", "target_penalty:0.03"]),
    "td3_vae_actor0.1": (
        "rlad_td3",
        ["detector:vae", "detector_kwargs:dict(atanh_actions=True, n_samples=1)", "weight_fn:none", "actor_penalty:0.1"],
    ),
    "td3_rnd_actor0.1": (
        "rlad_td3",
        ["detector:rnd", "detector_kwargs:dict(atanh_actions=True)", "weight_fn:none", "actor_penalty:0.1"],
    ),
}
DATASETS = "mini-d4rl/hopper/medium-v0,mini-d4rl/halfcheetah/medium-replay-v0"


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    """
    :param argv: Command-line arguments (default: ``sys.argv[1:]``)
    :return: One row per setting and dataset
    """
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--settings", default=",".join(SETTINGS), help="comma-separated names of SETTINGS")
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
