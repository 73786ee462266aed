"""python -m sb3_rlad.train --optimize: Optuna trials as run folders, pruning, the best entry, resuming a study."""

import time
from pathlib import Path
from typing import Any

import optuna
import pytest
import yaml
from stable_baselines3.common.callbacks import EvalCallback

from sb3_rlad import train
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.zoo import search
from sb3_rlad.zoo.config import load_yaml

TINY = {"n_timesteps": 100, "policy": "MlpPolicy", "batch_size": 32, "policy_kwargs": "dict(net_arch=[16, 16])"}


@pytest.fixture
def conf(tmp_path: Path) -> Path:
    """A tiny TD3BC entry for a small Pendulum dataset (built here)."""
    make_pendulum_dataset(n_steps=1000, seed=0)
    path = tmp_path / "tiny.yml"
    path.write_text(yaml.safe_dump({"default": TINY}))
    return path


def search_args(conf: Path, logs: Path, *extra: str) -> list[str]:
    return ["--algo", "td3_bc", "--env", PENDULUM_DATASET_ID, "--eval-freq", "50", "--eval-episodes", "1", "-f", str(logs),
            "--seed", "0", "-conf", str(conf), "--verbose", "0", "--optimize", "--n-startup-trials", "1",
            "--storage", str(logs / "study.db"), *extra]  # fmt: skip


def study(logs: Path) -> optuna.Study:
    return optuna.load_study(study_name=f"td3_bc-{PENDULUM_DATASET_ID}", storage=f"sqlite:///{logs / 'study.db'}")


def test_trials_are_run_folders_and_the_best_is_a_zoo_entry(
    conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    logs = tmp_path / "logs"
    best = train.main(search_args(conf, logs, "--n-trials", "3", "--pruner", "none"))
    trials = study(logs).trials
    assert [trial.state for trial in trials] == [optuna.trial.TrialState.COMPLETE] * 3
    for trial in trials:  # each trial's run folder trained with the trial's values and records them
        config = load_yaml(Path(trial.user_attrs["run_folder"]) / "config.yml")
        assert {key: config[key] for key in trial.params} == trial.params
        assert set(trial.params) == set(search.search_space("td3_bc"))
    best_trial = study(logs).best_trial
    assert best == Path(best_trial.user_attrs["run_folder"])
    printed = yaml.safe_load(capsys.readouterr().out.split("# Best of 3 trials", 1)[1].split("\n", 1)[1])
    assert printed == {PENDULUM_DATASET_ID: {**TINY, **best_trial.params}}


def test_a_killed_trial_is_tried_again_with_its_values(conf: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(search, "HEARTBEAT_INTERVAL", 1)
    monkeypatch.setattr(search, "GRACE_PERIOD", 1)
    logs = tmp_path / "logs"
    logs.mkdir()
    storage = search.storage(str(logs / "study.db"))
    killed = optuna.create_study(storage=storage, study_name=f"td3_bc-{PENDULUM_DATASET_ID}", direction="maximize").ask()
    values = search.suggest(killed, search.search_space("td3_bc"))
    assert storage is not None
    storage.record_heartbeat(killed._trial_id)  # the trial's process then died: its heartbeat stops
    time.sleep(2)
    train.main(search_args(conf, logs, "--n-trials", "2", "--pruner", "none"))
    trials = study(logs).trials
    assert trials[0].state == optuna.trial.TrialState.FAIL
    finished = [trial for trial in trials if trial.state == optuna.trial.TrialState.COMPLETE]
    assert len(finished) == 2 and finished[0].params == values


class FakeTrial:
    def __init__(self, prune: bool):
        self.prune = prune
        self.reports: list[tuple[float, int]] = []

    def report(self, value: float, step: int) -> None:
        self.reports.append((value, step))

    def should_prune(self) -> bool:
        return self.prune


@pytest.mark.parametrize("prune", [False, True])
def test_each_evaluation_is_reported_and_a_pruned_trial_stops(prune: bool) -> None:
    trial = FakeTrial(prune)
    callback = search.TrialPruningCallback(trial)  # type: ignore[arg-type]
    parent: Any = EvalCallback.__new__(EvalCallback)
    parent.last_mean_reward, parent.num_timesteps = -500.0, 300
    callback.parent = parent
    assert callback._on_step() is not prune and callback.pruned is prune
    assert trial.reports == [(-500.0, 300)]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--n-trials", "0"], "--n-trials must be >= 1, got 0"),
        (["--n-jobs", "0"], "--n-jobs must be >= 1, got 0"),
        (["--storage", "postgresql://host/db"], "--storage must be sqlite:///PATH or a file path, got 'postgresql://host/db'"),
    ],
)
def test_bad_search_flags_are_one_line_and_exit_2(
    conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str
) -> None:
    arguments = search_args(conf, tmp_path / "logs")
    arguments = arguments[: arguments.index("--storage")] + extra
    with pytest.raises(SystemExit) as exit_info:
        train.main(arguments)
    err = capsys.readouterr().err.strip()
    assert exit_info.value.code == 2 and err.splitlines() == [f"python -m sb3_rlad.train: error: {message}"]
    assert not (tmp_path / "logs" / "td3_bc").exists()


def test_a_malformed_range_is_named(tmp_path: Path) -> None:
    path = tmp_path / "spaces.yml"
    path.write_text(yaml.safe_dump({"td3_bc": {"alpha": {"low": 2.0, "high": 1.0}}}))
    with pytest.raises(search.ConfigError, match="the range of td3_bc's alpha"):
        search.search_space("td3_bc", path)
    with pytest.raises(search.ConfigError, match="has no search space for bc"):
        search.search_space("bc", path)


def test_without_the_environment_the_trials_are_ranked_by_fqe(conf: Path, tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    arguments = search_args(conf, logs, "--n-trials", "2", "--objective", "fqe", "--fqe-steps", "50")
    train.main([*arguments[: arguments.index("--eval-freq")], "--eval-freq", "0", *arguments[arguments.index("-f") :]])
    trials = study(logs).trials
    assert [trial.state for trial in trials] == [optuna.trial.TrialState.COMPLETE] * 2
    assert all(not (Path(trial.user_attrs["run_folder"]) / "evaluations.npz").exists() for trial in trials)
    assert len({trial.value for trial in trials}) == 2
