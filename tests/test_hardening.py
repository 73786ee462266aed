"""Bad input and hostile files: each is refused with a message that names what to change."""

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import test_zoo_cli
from test_zoo_cli import SLUG, train_args

from sb3_rlad import OfflineReplayBuffer, evaluate, train
from sb3_rlad.common.overrides import ConfigError
from sb3_rlad.datasets import PENDULUM_DATASET_ID
from sb3_rlad.rlad_sac import RLADSAC
from sb3_rlad.zoo import experiment
from sb3_rlad.zoo.config import resolve_hyperparams

from helpers import ACTION_SPACE, OBS_SPACE, Bandit, bandit_dataset, small_net


def test_a_file_named_like_a_detector_does_not_replace_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "deep_svdd").write_text("not a detector")
    model = RLADSAC("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5, n=100), device="cpu", policy_kwargs=small_net())
    assert model.detector_name == "deep_svdd" and model.detector is None


def test_a_dataset_without_an_env_says_how_to_give_one() -> None:
    with pytest.raises(ValueError, match=r"names no environment: pass the model an env= \(an environment or its id\)"):
        RLADSAC("MlpPolicy", dataset=bandit_dataset(noise=0.5, n=100), device="cpu")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"normalize_observations": True, "obs_epsilon": 0.0}, "obs_epsilon must be positive"),
        ({"reward_scale": float("nan")}, "reward_scale must be a finite number, got nan"),
        ({"reward_bias": float("inf")}, "reward_bias must be a finite number, got inf"),
    ],
)
def test_dataset_transforms_refuse_numbers_that_make_nan(kwargs: dict[str, Any], message: str) -> None:
    dataset = bandit_dataset(noise=0.5, n=100)
    with pytest.raises(ValueError, match=message):
        OfflineReplayBuffer.from_arrays(
            observations=dataset.observations.numpy(), actions=dataset.actions.numpy(),
            rewards=dataset.rewards.numpy().ravel(), next_observations=dataset.next_observations.numpy(),
            terminations=np.ones(100, bool), truncations=np.zeros(100, bool), observation_space=OBS_SPACE,
            action_space=ACTION_SPACE, device="cpu", **kwargs,
        )  # fmt: skip


def test_a_batch_size_below_one_is_refused() -> None:
    with pytest.raises(ValueError, match="batch_size must be a whole number >= 1, got 0"):
        RLADSAC("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5, n=100), device="cpu", batch_size=0)


@pytest.mark.parametrize("n_timesteps", ["0", "-5"])
def test_a_run_of_no_gradient_steps_is_refused(n_timesteps: str) -> None:
    args = train.make_parser().parse_args(["--algo", "rlad_sac", "--env", PENDULUM_DATASET_ID, "-n", n_timesteps])
    with pytest.raises(
        ConfigError, match=rf"-n/--n-timesteps must be a positive number of gradient steps .*got {n_timesteps}"
    ):
        experiment.run_hyperparams(args)
    with pytest.raises(ConfigError, match=r"'n_timesteps' of rlad_sac on .* must be a positive number of gradient steps"):
        resolve_hyperparams("rlad_sac", PENDULUM_DATASET_ID, None, {"n_timesteps": int(n_timesteps)})


def test_actions_outside_the_action_space_are_refused() -> None:
    dataset = bandit_dataset(noise=0.5, n=100)
    actions = dataset.actions.numpy().copy()
    actions[7, 0] = 2.96
    with pytest.raises(
        ValueError,
        match=r"Dataset arrays: 1 actions lie outside the action space \[-1, 1\], the first at row 7, column 0: 2.96",
    ):
        OfflineReplayBuffer.from_arrays(
            observations=dataset.observations.numpy(), actions=actions, rewards=dataset.rewards.numpy().ravel(),
            next_observations=dataset.next_observations.numpy(), terminations=np.ones(100, bool),
            truncations=np.zeros(100, bool), observation_space=OBS_SPACE, action_space=ACTION_SPACE, device="cpu",
        )  # fmt: skip


# The command-line tools, on the tiny Pendulum runs of test_zoo_cli.py

conf = test_zoo_cli.conf  # the fixture: a tiny hyperparameter file for the Pendulum dataset


def refusal(main: Callable[[list[str]], Any], argv: list[str], capsys: pytest.CaptureFixture) -> str:
    """:return: The message of a command that is refused with exit code 2, one line without a traceback"""
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    message = capsys.readouterr().err
    assert message.count("\n") == 1, message
    return message


# Files and arguments the command-line tools refuse: one line naming what is wrong, exit code 2


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        (
            'default:\n  policy: !!python/object/apply:os.system ["true"]\n',
            r"holds a tag that is not read \(plain YAML only\): could not determine a constructor for the tag "
            r"'tag:yaml.org,2002:python/object/apply:os.system' \(line 2, column 11\)",
        ),
        ("default: {n_timesteps: 1\n", r"is not valid YAML: expected ',' or '}', but got '<stream end>' \(line 2, column 1\)"),
    ],
)
def test_an_unreadable_hyperparameter_file_is_named(
    text: str, problem: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    path = tmp_path / "bad.yml"
    path.write_text(text)
    message = refusal(train.main, ["--algo", "rlad_sac", "-conf", str(path), "-f", str(tmp_path)], capsys)
    assert re.fullmatch(rf"python -m sb3_rlad.train: error: {re.escape(str(path))} {problem}\n", message)


def test_a_missing_dataset_is_named_without_a_traceback(conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    message = refusal(train.main, train_args(conf, tmp_path, "--env", "nowhere/hopper/none-v0"), capsys)
    assert message.startswith(
        "python -m sb3_rlad.train: error: Minari dataset 'nowhere/hopper/none-v0' is not in the local Minari root"
    )
    assert not (tmp_path / "rlad_sac").exists()


def test_evaluate_refuses_a_run_folder_without_its_config(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder = tmp_path / "rlad_sac" / f"{SLUG}_1"
    folder.mkdir(parents=True)
    (folder / f"{SLUG}.zip").write_bytes(b"")
    message = refusal(evaluate.main, ["-f", str(tmp_path), "--algo", "rlad_sac", "--env", PENDULUM_DATASET_ID], capsys)
    assert message == (
        f"python -m sb3_rlad.evaluate: error: The run folder {folder} has no config.yml, which names its dataset and "
        "transforms\n"
    )


@pytest.mark.parametrize("n_episodes", ["0", "-3"])
def test_evaluate_refuses_no_episodes(n_episodes: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    message = refusal(evaluate.main, ["-f", str(tmp_path), "-n", n_episodes], capsys)
    assert (
        message
        == f"python -m sb3_rlad.evaluate: error: -n/--n-episodes must be a positive number of episodes, got {n_episodes}\n"
    )
