"""Bad datasets are refused at load, naming the file, field and row at fault; generated with Hypothesis."""

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sb3_rlad import OfflineReplayBuffer
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset

from helpers import ACTION_SPACE, OBS_SPACE

N_ROWS = 16
FIELDS = ("observations", "next_observations", "actions", "rewards")
SETTINGS = settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


def _arrays(seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "observations": rng.uniform(-1, 1, (N_ROWS, 2)),
        "next_observations": rng.uniform(-1, 1, (N_ROWS, 2)),
        "actions": rng.uniform(-1, 1, (N_ROWS, 1)),
        "rewards": rng.normal(size=N_ROWS),
        "terminations": np.zeros(N_ROWS, bool),
        "truncations": np.zeros(N_ROWS, bool),
    }


def _from_arrays(**arrays: Any) -> OfflineReplayBuffer:
    return OfflineReplayBuffer.from_arrays(**arrays, observation_space=OBS_SPACE, action_space=ACTION_SPACE, device="cpu")


@SETTINGS
@given(
    field=st.sampled_from(FIELDS),
    row=st.integers(0, N_ROWS - 1),
    value=st.one_of(
        st.sampled_from([np.nan, np.inf, -np.inf]),
        st.floats(min_value=3.5e38, max_value=1e308),
        st.floats(min_value=-1e308, max_value=-3.5e38),
    ),
)
def test_a_value_that_is_not_a_finite_float32_is_refused_by_field_and_row(field: str, row: int, value: float) -> None:
    arrays = _arrays()
    arrays[field][row] = value
    with pytest.raises(ValueError, match=rf"arrays: '{field}' holds .* at row {row}$"):
        _from_arrays(**arrays)


@SETTINGS
@given(field=st.sampled_from(("terminations", "truncations")), row=st.integers(0, N_ROWS - 1),
       value=st.one_of(st.just(np.nan), st.floats(allow_nan=False).filter(lambda v: v not in (0.0, 1.0))))  # fmt: skip
def test_a_flag_that_is_not_0_or_1_is_refused_instead_of_becoming_true(field: str, row: int, value: float) -> None:
    arrays = _arrays()
    flags = np.zeros(N_ROWS)
    flags[row] = value
    arrays[field] = flags
    with pytest.raises(ValueError, match=rf"arrays: '{field}' holds .* at row {row}; flags must be 0/1"):
        _from_arrays(**arrays)


@pytest.mark.parametrize("rewards", [[None] * N_ROWS, ["1.0"] * N_ROWS], ids=["none", "strings"])
def test_rewards_that_are_not_numbers_are_refused(rewards: list[Any]) -> None:
    with pytest.raises(ValueError, match=r"arrays: 'rewards' has dtype (object|<U3), expected numbers"):
        _from_arrays(**{**_arrays(), "rewards": np.asarray(rewards)})


@SETTINGS
@given(obs_dim=st.integers(1, 4), action_dim=st.integers(1, 3), rows=st.integers(1, 6), extra=st.integers(1, 3))
def test_a_field_of_the_wrong_shape_is_refused_with_both_shapes(obs_dim: int, action_dim: int, rows: int, extra: int) -> None:
    observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
    action_space = gym.spaces.Box(-1, 1, (action_dim,), np.float32)
    arrays = {
        "observations": np.zeros((rows, obs_dim)),
        "next_observations": np.zeros((rows, obs_dim)),
        "actions": np.zeros((rows, action_dim + extra)),
        "rewards": np.zeros(rows),
        "terminations": np.zeros(rows, bool),
        "truncations": np.zeros(rows, bool),
    }
    expected = rf"'actions' has shape \({rows}, {action_dim + extra}\), expected \({rows}, {action_dim}\)"
    with pytest.raises(ValueError, match=expected):
        OfflineReplayBuffer.from_arrays(**arrays, observation_space=observation_space, action_space=action_space)


def test_a_huge_observation_cannot_make_normalized_observations_nan() -> None:
    arrays = _arrays()
    arrays["observations"][3, 1] = 1e300
    with pytest.raises(ValueError, match=r"'observations' holds 1e\+300, beyond float32's range .* at row 3"):
        _from_arrays(**arrays, normalize_observations=True)


# Files


def _write_d4rl(path: Path, **changes: np.ndarray) -> Path:
    arrays = _arrays()
    fields = {
        "observations": arrays["observations"], "actions": arrays["actions"], "rewards": arrays["rewards"],
        "terminals": arrays["terminations"], "timeouts": arrays["truncations"], **changes,
    }  # fmt: skip
    with h5py.File(path, "w") as file:
        for key, value in fields.items():
            file[key] = value
    return path


def test_d4rl_rewards_with_two_columns_are_refused_by_shape(tmp_path: Path) -> None:
    path = _write_d4rl(tmp_path / "hopper_medium-v2.hdf5", rewards=np.zeros((N_ROWS, 2)))
    with pytest.raises(
        ValueError, match=rf"hopper_medium-v2.hdf5: 'rewards' has shape \({N_ROWS}, 2\), expected \({N_ROWS},\)"
    ):
        OfflineReplayBuffer.from_d4rl_hdf5(path, device="cpu")


def test_d4rl_nan_terminal_is_refused(tmp_path: Path) -> None:
    terminals = np.zeros(N_ROWS)
    terminals[5] = np.nan
    path = _write_d4rl(tmp_path / "hopper_medium-v2.hdf5", terminals=terminals)
    with pytest.raises(ValueError, match=r"hopper_medium-v2.hdf5: 'terminals' holds nan at row 5"):
        OfflineReplayBuffer.from_d4rl_hdf5(path, device="cpu")


@SETTINGS
@given(data=st.binary(max_size=2048), keep=st.floats(0.0, 0.95))
def test_a_corrupt_d4rl_file_is_refused_by_name(tmp_path_factory: pytest.TempPathFactory, data: bytes, keep: float) -> None:
    good = _write_d4rl(tmp_path_factory.mktemp("d4rl") / "hopper_medium-v2.hdf5").read_bytes()
    path = tmp_path_factory.mktemp("bad") / "hopper_medium-v2.hdf5"
    path.write_bytes(good[: int(keep * len(good))] + data)
    with pytest.raises(ValueError, match=rf"{path}"):
        OfflineReplayBuffer.from_d4rl_hdf5(path, device="cpu")


@pytest.fixture
def pendulum_files(minari_root: Path) -> tuple[Path, Path]:
    make_pendulum_dataset(n_steps=200, seed=0)
    return next(minari_root.rglob("main_data.hdf5")), next(minari_root.rglob("metadata.json"))


@pytest.mark.parametrize("corruption", ["truncated", "garbage"])
def test_a_corrupt_minari_file_is_refused_with_its_folder(pendulum_files: tuple[Path, Path], corruption: str) -> None:
    data_file, _ = pendulum_files
    content = data_file.read_bytes()
    data_file.write_bytes(content[: len(content) // 2] if corruption == "truncated" else b"garbage" * 100)
    with pytest.raises(
        ValueError, match=rf"Minari dataset '{PENDULUM_DATASET_ID}' in {data_file.parent} \(truncated or corrupt"
    ):
        OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")


def test_a_corrupt_minari_metadata_file_is_named(pendulum_files: tuple[Path, Path]) -> None:
    _, metadata_file = pendulum_files
    metadata_file.write_text('{"total_episodes": ')
    with pytest.raises(ValueError, match=rf"{metadata_file} is not valid JSON"):
        OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")


def test_a_minari_nan_termination_is_refused_by_episode(pendulum_files: tuple[Path, Path]) -> None:
    data_file, metadata_file = pendulum_files
    with h5py.File(data_file, "r+") as file:
        episode = file["episode_0"]
        terminations = np.zeros(len(episode["terminations"]))
        terminations[7] = np.nan
        del episode["terminations"]
        episode["terminations"] = terminations
    assert json.loads(metadata_file.read_text())["total_episodes"] >= 1
    with pytest.raises(ValueError, match=rf"{PENDULUM_DATASET_ID} episode 0: 'terminations' holds nan at row 7"):
        OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")
