"""Bad input and hostile files: each is refused with a message that names what to change."""

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sb3_rlad import OfflineReplayBuffer, train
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
