"""python -m sb3_rlad.benchmark: grid, skipping finished runs, retries, and the aggregated table, on both backends."""

import argparse
import shlex
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import yaml

from sb3_rlad import benchmark
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.zoo.aggregate import read_progress, summary_table, training_minutes
from sb3_rlad.zoo.backends import Display, Evaluated, Event
from sb3_rlad.zoo.runs import PARTIAL_SUFFIX, find_run, list_runs, run_lock

sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
import finetune
import scores

SLUG = "sb3-rlad-pendulum-random-v0"
TINY = {"n_timesteps": 1000, "policy": "MlpPolicy", "batch_size": 64, "policy_kwargs": {"net_arch": [32, 32]}}
TINY_RLAD = {
    **TINY,
    "setting": "paper",
    "detector_kwargs": {"hidden_sizes": [16], "rep_dim": 4},
    "detector_fit_kwargs": {"epochs": 1},
}


@pytest.fixture
def confs(tmp_path: Path) -> Path:
    make_pendulum_dataset(n_steps=2000, seed=0)
    folder = tmp_path / "confs"
    folder.mkdir()
    (folder / "rlad_sac.yml").write_text(yaml.safe_dump({"default": TINY_RLAD}))
    (folder / "sac.yml").write_text(yaml.safe_dump({"default": TINY}))
    return folder


def bench_args(confs: Path, logs: Path, *extra: str) -> list[str]:
    return ["--algos", "rlad_sac,sac", "--datasets", "pendulum", "--seeds", "0-1", "-n", "200", "--eval-freq", "100",
            "--log-interval", "50", "--eval-episodes", "2", "-conf", str(confs), "-f", str(logs), "--max-workers", "2",
            *extra]  # fmt: skip


def test_grid_parsing() -> None:
    assert benchmark.parse_seeds("0-2,7") == [0, 1, 2, 7]
    assert len(benchmark.parse_datasets("paper")) == 17
    assert benchmark.parse_datasets("pendulum,mini-d4rl/hopper/medium-v0") == [
        PENDULUM_DATASET_ID,
        "mini-d4rl/hopper/medium-v0",
    ]
    assert benchmark.union("sac,bc,iql", "cql,bc") == "sac,bc,iql,cql"
    assert benchmark.seed_union("0-2", "4,1-3") == "0,1,2,3,4"


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--seeds", "2-0"], "'2-0' is neither a seed"),  # an empty range used to plan no run and say nothing
        (["--seeds", "0,a"], "'a' is neither a seed"),  # a traceback before
        (["--max-workers", "0"], "--max-workers must be a whole number >= 1, got 0"),  # the executor's traceback before
        (["--eval-episodes", "0"], "--eval-episodes must be a positive number of episodes, got 0"),  # failed per run
    ],
)
def test_a_grid_that_cannot_run_is_refused_before_it_plans(
    extra: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        benchmark.main(["--algos", "sac", "--datasets", "pendulum", "-f", str(tmp_path), *extra])
    assert exit_info.value.code == 2 and message in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def hand_summary(logs: Path) -> dict[tuple[str, str, str], tuple[float, float]]:
    """(algo, dataset, metric) -> (mean, std over seeds), straight from the runs' evaluations.npz."""
    expected = {}
    per_seed: dict[str, dict[str, list[float]]] = {}
    for algo in sorted(path.name for path in logs.iterdir() if path.name != "benchmark"):
        folders = list_runs(logs / algo, SLUG)
        assert len(folders) == 2
        curves = [np.load(folder / "evaluations.npz")["normalized_scores"].mean(axis=1) for folder in folders]
        per_seed[algo] = {"last": [curve[-1] for curve in curves], "best": [curve.max() for curve in curves]}
        for metric, values in per_seed[algo].items():
            mean_std = (float(np.mean(values)), float(np.std(values)))
            expected[(algo, PENDULUM_DATASET_ID, metric)] = expected[(algo, "average", metric)] = mean_std
    return expected


def assert_summary_equals_hand_computation(
    summary: pd.DataFrame, logs: Path
) -> dict[tuple[str, str, str], tuple[float, float]]:
    """:return: The hand computation of the runs in ``logs``, after checking ``summary`` against it"""
    expected = hand_summary(logs)
    assert len(summary) == len(expected) == 4 * summary["algo"].nunique()
    for row in summary.itertuples():
        mean, std = expected[(row.algo, row.dataset, row.metric)]
        assert row.mean == pytest.approx(mean) and row.std == pytest.approx(std) and row.n_seeds == 2
    return expected


def test_the_average_row_covers_only_seeds_that_ran_every_dataset() -> None:
    """An algo's average over fewer datasets than the table's would sit beside full averages as if comparable."""
    runs = pd.DataFrame(
        [
            {"algo": "a", "dataset": "x", "seed": 0, "last": 10.0, "best": 20.0},
            {"algo": "a", "dataset": "y", "seed": 0, "last": 30.0, "best": 40.0},
            {"algo": "a", "dataset": "x", "seed": 1, "last": 50.0, "best": 60.0},  # seed 1 has not run y yet
            {"algo": "b", "dataset": "x", "seed": 0, "last": 70.0, "best": 80.0},  # b has run x only
        ]
    )
    summary = summary_table(runs).set_index(["algo", "dataset", "metric"])
    assert summary.loc[("a", "average", "last"), "mean"] == 20.0 and summary.loc[("a", "average", "last"), "n_seeds"] == 1
    assert summary.loc[("a", "x", "last"), "mean"] == 30.0 and summary.loc[("a", "x", "last"), "n_seeds"] == 2
    assert ("b", "average", "last") not in summary.index and ("b", "x", "best") in summary.index


def test_the_training_time_of_a_resumed_run_adds_its_segments(tmp_path: Path) -> None:
    """SB3's elapsed time restarts at every learn() call, so the last value alone undercounts a resumed run."""
    progress = pd.DataFrame(
        {  # 600 s to step 2000, stopped; resumed from a checkpoint: 90 s more; the NaN rows are evaluation dumps
            "time/total_timesteps": [1000, 1000, 2000, 2000, 1000, 2000, 3000],
            "time/time_elapsed": [290.0, np.nan, 600.0, np.nan, 30.0, 60.0, 90.0],
        }
    )
    progress.to_csv(tmp_path / "progress.csv", index=False)
    assert training_minutes(read_progress(tmp_path)) == pytest.approx((600 + 90) / 60)
    assert np.isnan(training_minutes(read_progress(tmp_path / "missing")))


def test_local_benchmark_table_equals_a_hand_computation(confs: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    logs = tmp_path / "logs"
    summary = benchmark.main(bench_args(confs, logs))
    expected = assert_summary_equals_hand_computation(summary, logs)
    output = logs / "benchmark"
    pd.testing.assert_frame_equal(pd.read_csv(output / "summary.csv"), summary, check_dtype=False)
    assert sorted(pd.read_csv(output / "runs.csv")["seed"]) == [0, 0, 1, 1]
    mean, std = expected[("sac", "average", "best")]
    assert f"{mean:.1f} ± {std:.1f}" in (output / "summary.md").read_text()
    # The markdown tables end with the command that made them
    made_by = f"Made by `python -m sb3_rlad.benchmark {shlex.join(bench_args(confs, logs))}` with sb3-rlad"
    for table in ("summary.md", "diagnostics.md"):
        assert (output / table).read_text().splitlines()[-1].startswith(made_by)
    assert (output / "learning_curves.png").read_bytes().startswith(b"\x89PNG")
    assert (output / "diagnostics.png").read_bytes().startswith(b"\x89PNG")
    # The diagnostics are each run's last logged mean Q and entropy coefficient
    runs = pd.read_csv(output / "runs.csv")
    for run in runs.itertuples():
        progress = pd.read_csv(logs / run.folder / "progress.csv")  # relative to the grid's log folder
        assert run.final_mean_q == pytest.approx(progress["train/mean_q"].dropna().iloc[-1])
        assert run.final_ent_coef == pytest.approx(progress["train/ent_coef"].dropna().iloc[-1])
        assert run.train_minutes == pytest.approx(progress["time/time_elapsed"].max() / 60)  # one segment each
    assert f"| {runs['final_mean_q'][runs['algo'] == 'sac'].mean():.4g} |" in (output / "diagnostics.md").read_text()

    capsys.readouterr()
    again = benchmark.main(bench_args(confs, logs))  # everything is finished: nothing runs
    assert "4 already finished, 0 to do" in capsys.readouterr().out
    pd.testing.assert_frame_equal(again, summary)
    assert len(list_runs(logs / "sac", SLUG)) == 2

    # A wider grid aggregated without running: the table of the finished runs, the missing seed left out; its files
    # in a folder of their own, the grid's table left as it was
    grid_table = (output / "summary.md").read_text().splitlines()[:-1]
    own = logs.parent / "three_seeds"
    partial = benchmark.main([*bench_args(confs, logs), "--seeds", "0-2", "--aggregate-only", "-o", str(own)])
    assert "6 runs: 4 finished, 2 left out (--aggregate-only)" in capsys.readouterr().out
    pd.testing.assert_frame_equal(partial, summary)
    assert len(list_runs(logs / "sac", SLUG)) == 2
    assert (own / "summary.md").read_text().splitlines()[:-1] == grid_table and (own / "diagnostics.png").is_file()
    pd.testing.assert_frame_equal(pd.read_csv(own / "runs.csv"), pd.read_csv(output / "runs.csv"))

    # Into a reader that goes after the first line (``| head -1``): the run still to do is done, the tables written
    (output / "summary.csv").unlink()
    argv = [sys.executable, "-m", "sb3_rlad.benchmark", *bench_args(confs, logs), "--algos", "sac", "--seeds", "0-2"]
    with subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL) as process:
        assert process.stdout is not None
        assert process.stdout.readline().startswith(b"3 runs: 2 already finished, 1 to do")
        process.stdout.close()
        assert process.wait(timeout=300) == 0
    assert len(list_runs(logs / "sac", SLUG)) == 3
    written = pd.read_csv(output / "summary.csv")
    assert set(written["algo"]) == {"sac"} and set(written["n_seeds"]) == {3}


def test_ray_benchmark_table_equals_a_hand_computation(
    confs: Path, tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    ray = pytest.importorskip("ray")
    psutil = pytest.importorskip("psutil")  # a dependency of Ray
    shown: list[Event] = []
    show = Display.show

    def recording_show(display: Display, event: Event) -> None:
        shown.append(event)
        show(display, event)

    monkeypatch.setattr(Display, "show", recording_show)  # the driver's display gets the Ray tasks' live events
    logs = tmp_path / "logs"
    # Two runs on a local Ray of 2 CPUs (--max-workers 2), the local backend's grid less its RLAD algorithm
    summary = benchmark.main([*bench_args(confs, logs, "--backend", "ray"), "--algos", "sac"])
    assert "2 runs: 0 already finished, 2 to do on the ray backend" in capsys.readouterr().out
    assert_summary_equals_hand_computation(summary, logs)
    output = logs / "benchmark"
    pd.testing.assert_frame_equal(pd.read_csv(output / "summary.csv"), summary, check_dtype=False)
    assert sorted(pd.read_csv(output / "runs.csv")["seed"]) == [0, 1]
    assert len(list((output / "logs").glob("*.log"))) == 2
    evaluations = {(event.job.algo, event.job.seed, event.step) for event in shown if isinstance(event, Evaluated)}
    assert evaluations == {("sac", seed, step) for seed in (0, 1) for step in (100, 200)}
    assert not ray.is_initialized()
    _, alive = psutil.wait_procs(psutil.Process().children(recursive=True), timeout=10)
    assert alive == []  # the local Ray stopped, with all its workers


def test_ray_address_needs_the_ray_backend(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        benchmark.main(["--ray-address", "auto"])
    assert "--ray-address needs --backend ray" in capsys.readouterr().err


def test_a_crashing_run_is_retried_once_and_reported(confs: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    logs = tmp_path / "logs"
    with pytest.raises(SystemExit) as exit_info:
        benchmark.main(["--algos", "sac", "--datasets", "missing/dataset-v0", "--seeds", "0", "-n", "10", "-conf",
                        str(confs), "-f", str(logs)])  # fmt: skip
    assert exit_info.value.code == 1
    assert "FAILED: sac missing/dataset-v0 seed 0" in capsys.readouterr().out
    log = (logs / "benchmark" / "logs" / "sac_missing-dataset-v0_seed0.log").read_text()
    assert log.count("Minari dataset 'missing/dataset-v0' is not in the local Minari root") == 2
    assert not (logs / "sac").exists()  # no run folder, not even a partial one


def test_a_finished_run_with_other_evaluation_settings_is_not_reused(tmp_path: Path) -> None:
    hyperparams = {"n_timesteps": 200, "seed": 0}
    folder = tmp_path / "sac" / f"{SLUG}_1"
    folder.mkdir(parents=True)
    (folder / "config.yml").write_text(yaml.safe_dump(hyperparams))
    (folder / "args.yml").write_text(yaml.safe_dump({"eval_freq": 100, "eval_episodes": 2, "seed": 0}))
    assert find_run(tmp_path / "sac", SLUG, hyperparams, arguments={"eval_freq": 100, "eval_episodes": 2}) == folder
    assert find_run(tmp_path / "sac", SLUG, hyperparams, arguments={"eval_freq": 100, "eval_episodes": 10}) is None
    assert find_run(tmp_path / "sac", SLUG, {**hyperparams, "seed": 1}) is None
    # Run files that hold no mapping (a crash, a stranger's folder) are other runs, not an AttributeError
    (folder / "args.yml").write_text("- eval_freq\n- 100\n")
    assert find_run(tmp_path / "sac", SLUG, hyperparams, arguments={"eval_freq": 100}) is None
    assert find_run(tmp_path / "sac", SLUG, hyperparams) == folder
    (folder / "config.yml").write_text("just text\n")
    assert find_run(tmp_path / "sac", SLUG, hyperparams) is None


def test_a_run_another_invocation_finished_or_is_running_is_not_run_again(
    confs: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    logs = tmp_path / "logs"
    argv = [*bench_args(confs, logs), "--algos", "sac", "--seeds", "0"]
    args = benchmark.make_parser().parse_args(argv)
    stale_jobs, finished = benchmark.plan(args)
    assert len(stale_jobs) == 1 and finished == []
    benchmark.main(argv)  # another invocation runs it meanwhile
    (folder,) = list_runs(logs / "sac", SLUG)
    log = logs / "benchmark" / "logs" / stale_jobs[0].log_name
    log.unlink()
    with Display(len(stale_jobs), 0) as display:
        (outcome,) = benchmark.execute(args, stale_jobs, display)
    assert outcome.folder == folder and outcome.attempts == 0
    assert list_runs(logs / "sac", SLUG) == [folder] and list_runs(logs / "sac", SLUG, partial=True) == []
    assert not log.exists()  # no train process was started

    # The same run still in progress in another invocation (its partial folder locked): waited for, not duplicated
    monkeypatch.setattr(benchmark, "RUNNING_POLL_SECONDS", 0.05)
    partial = folder.rename(folder.with_name(folder.name + PARTIAL_SUFFIX))
    finished_at, locked = [], threading.Event()

    def other_invocation() -> None:
        with run_lock(partial):
            locked.set()
            time.sleep(1.0)
            finished_at.append(time.monotonic())
            partial.rename(folder)

    thread = threading.Thread(target=other_invocation)
    thread.start()
    assert locked.wait(timeout=60)
    with Display(len(stale_jobs), 0) as display:
        (outcome,) = benchmark.execute(args, stale_jobs, display)
    done_at = time.monotonic()
    thread.join()
    assert outcome.folder == folder and outcome.attempts == 0 and done_at >= finished_at[0]
    assert list_runs(logs / "sac", SLUG) == [folder] and not log.exists()

    # The run ends right after a look that found no finished folder: found finished all the same, not run again
    (stale_job,) = stale_jobs
    partial = folder.rename(folder.with_name(folder.name + PARTIAL_SUFFIX))
    look_for_finished = benchmark.find_run

    def run_ends_after_the_look(*args: Any, **kwargs: Any) -> Path | None:
        found = look_for_finished(*args, **kwargs)
        if partial.exists():
            partial.rename(folder)
        return found

    monkeypatch.setattr(benchmark, "find_run", run_ends_after_the_look)
    with run_lock(partial):
        assert benchmark.finished_run(stale_job) == folder
    monkeypatch.setattr(benchmark, "find_run", look_for_finished)

    class NoWait:
        @staticmethod
        def sleep(seconds: float) -> None:
            raise AssertionError("waited for the run")

    # Running with other evaluation settings: another run, not waited for; just started (no run files yet): waited for
    monkeypatch.setattr(benchmark, "time", NoWait)
    partial = folder.rename(folder.with_name(folder.name + PARTIAL_SUFFIX))
    arguments = yaml.safe_load((partial / "args.yml").read_text())
    (partial / "args.yml").write_text(yaml.safe_dump({**arguments, "eval_episodes": arguments["eval_episodes"] + 1}))
    with run_lock(partial):
        assert benchmark.finished_run(stale_job) is None
        (partial / "config.yml").unlink()
        with pytest.raises(AssertionError, match="waited for the run"):
            benchmark.finished_run(stale_job)


def test_the_score_script_rewrites_the_whole_grids_table_after_every_seed(monkeypatch: pytest.MonkeyPatch) -> None:
    """A run of some rows and seeds (here CQL, seeds 1-2) leaves a table of every finished run, not of its own only."""
    calls: list[dict[str, str | bool]] = []

    def record(argv: list[str]) -> None:
        args = benchmark.make_parser().parse_args(argv)
        calls.append({"algos": args.algos, "seeds": args.seeds, "datasets": args.datasets, "table": args.aggregate_only})

    monkeypatch.setattr(scores, "DATASETS", f"{PENDULUM_DATASET_ID},mini-d4rl/hopper/medium-v0")
    monkeypatch.setattr(benchmark, "main", record)
    scores.main(["--algos", "cql,sac", "--seeds", "1-2", "--datasets", "mini-d4rl/hopper/medium-v0"])
    grid = {"algos": f"{scores.ALGOS},cql", "seeds": "0,1,2", "datasets": scores.DATASETS, "table": True}
    assert calls == [
        {"algos": "cql,sac", "seeds": "1", "datasets": "mini-d4rl/hopper/medium-v0", "table": False},
        grid,
        {"algos": "cql,sac", "seeds": "2", "datasets": "mini-d4rl/hopper/medium-v0", "table": False},
        grid,
    ]
    # More seeds of some rows, then the table alone: CQL's row stays in it, the extra seeds join it, nothing runs
    calls.clear()
    scores.main(["--algos", "bc", "--seeds", "3", "--datasets", "mini-d4rl/hopper/medium-v0"])
    assert calls[1] == {**grid, "seeds": "0,1,2,3"}
    calls.clear()
    scores.main(["--aggregate-only"])
    assert calls == [grid]


def test_the_finetune_script_tables_cover_the_default_datasets_and_seeds(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """
    Fine-tuning one more dataset (walker2d, seed 3) keeps the other datasets' and seeds' runs in the tables, and
    those of a dataset an earlier invocation ran (halfcheetah-medium), but not of one whose only run is unfinished.
    """
    for dataset, folder_name in [
        ("mini-d4rl/halfcheetah/medium-v0", "mini-d4rl-halfcheetah-medium-v0_1"),
        ("mini-d4rl/hopper/expert-v0", f"mini-d4rl-hopper-expert-v0_1{PARTIAL_SUFFIX}"),
    ]:
        run_folder = tmp_path / "offline_then_online" / "rlad_sac" / folder_name
        run_folder.mkdir(parents=True)
        (run_folder / "args.yml").write_text(yaml.safe_dump({"env": dataset, "seed": 0}))
    stray = tmp_path / "scratch" / "sac" / "mini-d4rl-hopper-expert-v0_1"  # an args.yml that is not a mapping
    stray.mkdir(parents=True)
    (stray / "args.yml").write_text("- mini-d4rl/hopper/expert-v0\n")
    ran: list[tuple[str, str, str]] = []
    planned: list[tuple[str, str]] = []

    def run(argv: list[str]) -> None:
        args = benchmark.make_parser().parse_args(argv)
        ran.append((args.algos, args.datasets, args.seeds))

    def plan(args: argparse.Namespace) -> tuple[list[benchmark.Job], list[tuple[str, str, int, Path]]]:
        planned.append((args.datasets, args.seeds))
        return [], []

    monkeypatch.setattr(benchmark, "main", run)
    monkeypatch.setattr(benchmark, "plan", plan)
    with pytest.raises(SystemExit):  # nothing finished: "No finished run"
        finetune.main(
            ["--datasets", "mini-d4rl/walker2d/medium-v0", "--rows", "rlad_sac", "--seeds", "3", "-f", str(tmp_path)]
        )
    assert ran == [("rlad_sac", "mini-d4rl/walker2d/medium-v0", "3")]
    table_datasets = f"{finetune.DATASETS},mini-d4rl/halfcheetah/medium-v0"
    assert planned == [(table_datasets, "0,1,2,3")] * 2  # the offline-then-online grid and the scratch grid
