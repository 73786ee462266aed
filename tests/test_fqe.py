"""Fitted Q evaluation: sb3_rlad.ope.FQE against closed-form values, and python -m sb3_rlad.analysis fqe."""

import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch as th
import yaml

from sb3_rlad import BC, OfflineReplayBuffer, ReferenceScores, train
from sb3_rlad.analysis.__main__ import main
from sb3_rlad.common.env_util import make_env
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.datasets.writing import DatasetInfo, collect_random_episodes, write_episodes
from sb3_rlad.ope import FQE

from helpers import ACTION_SPACE, BEHAVIOUR, BEST, OBS_SPACE, make

# Settings that fit the toy problems' Q-functions in a few hundred steps
QUICK: dict[str, Any] = {"learning_rate": 1e-3, "batch_size": 128, "net_arch": (64, 64), "target_update_interval": 25}
SLUG = "sb3-rlad-pendulum-random-v0"


def reward(observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The bandit's reward, ``-(a - s @ BEST)^2``."""
    return -((actions - observations @ BEST) ** 2).sum(axis=1)


def toy_dataset(terminal: bool, n: int = 1000, **transforms: Any) -> OfflineReplayBuffer:
    """
    One-step episodes of the bandit, actions ``s @ BEHAVIOUR`` + noise; each transition terminates (a one-step
    problem) or is truncated by a time limit, and then bootstraps from ``s' = s`` for ever:
    ``V^pi(s) = r(s, pi(s)) / (1 - gamma)``. The reference scores make the normalized score ``100 (1 + R)``.
    """
    rng = np.random.default_rng(0)
    observations = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    actions = np.clip(observations @ BEHAVIOUR + 0.5 * rng.normal(size=(n, 1)), -1, 1).astype(np.float32)
    return OfflineReplayBuffer.from_arrays(
        observations=observations, actions=actions, rewards=reward(observations, actions),
        next_observations=observations, terminations=np.full(n, terminal), truncations=np.full(n, not terminal),
        observation_space=OBS_SPACE, action_space=ACTION_SPACE, reference_scores=ReferenceScores(-1.0, 0.0, "toy"),
        device="cpu", **transforms,
    )  # fmt: skip


def linear_policy(dataset: OfflineReplayBuffer, weights: np.ndarray) -> BC:
    """A BC model whose policy is ``tanh(s @ weights)`` on the observations it was trained on."""
    model = make(BC, dataset, policy_kwargs={"net_arch": []})
    layer = model.policy.actor.mu[0]
    with th.no_grad():
        layer.weight.copy_(th.as_tensor(weights.T))
        layer.bias.zero_()
    return model


@pytest.mark.parametrize(("terminal", "gamma"), [(True, 0.0), (False, 0.5)])
def test_fqe_converges_to_the_true_value_and_ranks_the_better_policy_first(terminal: bool, gamma: float) -> None:
    dataset = toy_dataset(terminal)
    observations = dataset.observations.numpy()
    estimates = {}
    for name, weights in (("good", BEST), ("bad", BEHAVIOUR)):
        fqe = FQE(linear_policy(dataset, weights), dataset, gamma=gamma, seed=0, **QUICK).fit(600)
        mean_reward = reward(observations, np.tanh(observations @ weights)).mean()
        estimates[name] = fqe.estimate_return()
        assert estimates[name] == pytest.approx(mean_reward / (1 - gamma), abs=0.05)
        # The episodes are one step long, their reward constant over it: the normalized estimate is their true score
        assert fqe.estimate_normalized_score() == pytest.approx(100 * (1 + mean_reward), abs=2.5)
    assert estimates["good"] > estimates["bad"] + 0.3


def test_the_policy_sees_what_predict_gives_it_whatever_the_dataset_transforms() -> None:
    """A model trained on standardized observations, evaluated on the raw dataset and on a transformed one."""
    model = linear_policy(toy_dataset(True, normalize_observations=True), BEHAVIOUR)
    raw = toy_dataset(True)
    transformed = toy_dataset(True, normalize_observations=True, reward_scale=10.0, reward_bias=1.0)
    expected = model.policy.scale_action(model.predict(raw.observations.numpy(), deterministic=True)[0])
    estimates = []
    for dataset in (raw, transformed):
        fqe = FQE(model, dataset, seed=0, **QUICK)
        np.testing.assert_allclose(fqe.policy_actions(dataset.observations).numpy(), expected, atol=1e-5)
        estimates.append(fqe.fit(100).estimate_return())
    # The same inputs and the rewards in the environment's units: the same fit
    assert estimates[1] == pytest.approx(estimates[0], abs=1e-3)


@pytest.mark.parametrize(
    ("observation_space", "action_space", "message"),
    [
        (gym.spaces.Box(-1.0, 1.0, (3,), np.float32), ACTION_SPACE, r"observations of shape \(2,\).*of shape \(3,\)"),
        (OBS_SPACE, gym.spaces.Box(-2.0, 2.0, (1,), np.float32), r"low \[-1.0\] and high \[1.0\].*low \[-2.0\]"),
    ],
)
def test_a_dataset_of_another_env_is_refused_naming_both(
    observation_space: gym.spaces.Box, action_space: gym.spaces.Box, message: str
) -> None:
    n, size = 10, observation_space.shape[0]
    other = OfflineReplayBuffer.from_arrays(
        observations=np.zeros((n, size), np.float32), actions=np.tile(action_space.high, (n, 1)), rewards=np.zeros(n),
        next_observations=np.zeros((n, size), np.float32), terminations=np.ones(n, bool), truncations=np.zeros(n, bool),
        observation_space=observation_space, action_space=action_space, device="cpu",
    )  # fmt: skip
    with pytest.raises(ValueError, match=f"FQE: the BC has .*{message}") as error:
        FQE(linear_policy(toy_dataset(True, n=100), BEST), other)
    assert "\n" not in str(error.value) and "dataset arrays" in str(error.value)


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ({"gamma": 1.0}, r"gamma must be a number in \[0, 1\)"),
        ({"learning_rate": 0.0}, "learning_rate must be a positive number"),
        ({"tau": 0.0}, r"tau must be a number in \(0, 1\]"),
        ({"target_reduction": "max"}, "target_reduction must be 'min' or 'mean'"),
        ({"n_critics": 0}, "n_critics must be a whole number >= 1"),
        ({"net_arch": [64, 0]}, "net_arch must hold whole numbers >= 1"),
    ],
)
def test_bad_settings_are_refused(setting: dict[str, Any], message: str) -> None:
    dataset = toy_dataset(True, n=100)
    with pytest.raises(ValueError, match=message):
        FQE(linear_policy(dataset, BEST), dataset, **setting)


def test_fit_and_horizon_take_whole_numbers_of_steps() -> None:
    dataset = toy_dataset(True, n=100)
    fqe = FQE(linear_policy(dataset, BEST), dataset)
    with pytest.raises(ValueError, match="n_steps must be a whole number of gradient steps >= 1, got 0"):
        fqe.fit(0)
    with pytest.raises(ValueError, match="horizon must be a whole number of steps >= 1, got 0"):
        fqe.estimate_normalized_score(horizon=0)


def train_run(algo: str, logs: Path, conf: Path) -> Path:
    """A finished run of 200 gradient steps: evaluations and checkpoints at steps 100 and 200."""
    return train.main(["--algo", algo, "--env", PENDULUM_DATASET_ID, "-n", "200", "--eval-freq", "100",
                       "--eval-episodes", "1", "--save-freq", "100", "-f", str(logs), "--seed", "0", "-conf", str(conf),
                       "--verbose", "0"])  # fmt: skip


def test_the_command_line_ranks_the_checkpoints_of_runs(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    make_pendulum_dataset(n_steps=2000, seed=0)
    conf = tmp_path / "tiny.yml"
    conf.write_text(yaml.safe_dump({"default": {"n_timesteps": 200, "policy": "MlpPolicy", "batch_size": 64,
                                                "policy_kwargs": "dict(net_arch=[32, 32])"}}))  # fmt: skip
    logs, output = tmp_path / "logs", tmp_path / "out" / "fqe.csv"
    folders = [train_run(algo, logs, conf) for algo in ("bc", "td3_bc")]  # TD3+BC standardizes its observations
    command = ["fqe", "-f", str(logs), "--env", PENDULUM_DATASET_ID, "--n-steps", "20", "-o", str(output)]
    assert main([*command, "--algo", "bc", "td3_bc", "--checkpoints"]) == 0
    table = pd.read_csv(output)
    assert list(table.columns) == ["algo", "run", "step", "fqe_value", "fqe_score", "score"]
    assert table[["algo", "step"]].values.tolist() == [["bc", 100], ["bc", 200], ["td3_bc", 100], ["td3_bc", 200]]
    assert (table["run"] == f"{SLUG}_1").all() and np.isfinite(table[["fqe_value", "fqe_score"]]).all().all()
    for folder, rows in zip(folders, (table[:2], table[2:]), strict=True):
        with np.load(folder / "evaluations.npz") as evaluations:
            np.testing.assert_allclose(rows["score"], evaluations["normalized_scores"].mean(axis=1))
    markdown = output.with_suffix(".md").read_text()
    rho = table[["fqe_value", "score"]].corr(method="spearman").iloc[0, 1]
    assert f"evaluated score over the 4 evaluated policies: {rho:.3f}." in markdown
    assert "within 5 points of the best: " in markdown and f"python -m sb3_rlad.analysis {' '.join(command)}" in markdown
    assert markdown.splitlines()[2].startswith(f"| bc | {SLUG}_1 | 100 | ") and capsys.readouterr().out.count("\n") > 4

    assert main([*command, "--algo", "td3_bc", "--exp-id", "1"]) == 0  # the final model of one run
    assert pd.read_csv(output)[["algo", "step"]].values.tolist() == [["td3_bc", 200]]

    info = DatasetInfo("MountainCarContinuous-v0", -100.0, 90.0, "uniform random policy", "another env")
    write_episodes(
        "test/mountaincar/random-v0", collect_random_episodes(make_env("MountainCarContinuous-v0"), 1, 0), info, False
    )
    capsys.readouterr()
    assert main([*command, "--algo", "bc", "--dataset", "test/mountaincar/random-v0"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and error.startswith("error: FQE: the BC has observations of shape (3,)")
    assert "dataset test/mountaincar/random-v0 has observations of shape (2,)" in error


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--n-steps", "0"], "error: --n-steps must be a whole number of gradient steps >= 1, got 0"),
        ([], f"error: No finished run of bc on {PENDULUM_DATASET_ID} in "),
        (["-o", "fqe.md"], "error: -o/--output must be a .csv file"),
        (["--env", "../pendulum"], "error: The dataset id '../pendulum' points outside the Minari root"),
    ],
)
def test_bad_command_lines_exit_2_with_one_line(
    arguments: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    command = ["fqe", "-f", str(tmp_path), "--algo", "bc", "--env", PENDULUM_DATASET_ID, "-o", str(tmp_path / "fqe.csv")]
    assert main([*command, *arguments]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and error.startswith(message), error
    assert not list(tmp_path.glob("fqe.*"))


def test_the_help_answers_without_importing_torch() -> None:
    code = (
        "import contextlib, io, sys\n"
        "from sb3_rlad.analysis.__main__ import main\n"
        "with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):\n"
        "    main(['fqe', '--help'])\n"
        "print(sorted({name.split('.')[0] for name in sys.modules} & {'torch', 'stable_baselines3', 'minari'}))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"
