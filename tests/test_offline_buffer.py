from pathlib import Path

import gymnasium as gym
import h5py
import minari
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from minari.data_collector import EpisodeBuffer
from stable_baselines3 import SAC

from sb3_rlad import DatasetTransforms, OfflineReplayBuffer, ReferenceScores

PENDULUM_OBS = spaces.Box(-8.0, 8.0, (3,), np.float32)
PENDULUM_ACTIONS = spaces.Box(-2.0, 2.0, (1,), np.float32)


def make_episode(episode_id: int, length: int, terminated: bool, offset: float = 0.0) -> EpisodeBuffer:
    """An episode whose observation t is [offset + t, 10 * episode_id, -t] and reward t + episode_id."""
    steps = np.arange(length + 1, dtype=np.float64)
    observations = np.stack([offset + steps, np.full_like(steps, 10.0 * episode_id), -steps], axis=1)
    terminations = np.zeros(length, dtype=bool)
    truncations = np.zeros(length, dtype=bool)
    (terminations if terminated else truncations)[-1] = True
    return EpisodeBuffer(
        id=episode_id,
        observations=observations,
        actions=np.linspace(-1.0, 1.0, length, dtype=np.float32).reshape(length, 1),
        rewards=list(np.arange(length, dtype=np.float64) + episode_id),
        terminations=list(terminations),
        truncations=list(truncations),
    )


def write_dataset(dataset_id: str, episodes: list[EpisodeBuffer], **kwargs) -> minari.MinariDataset:
    kwargs.setdefault("env", "Pendulum-v1")
    kwargs.setdefault("ref_min_score", -1000.0)
    kwargs.setdefault("ref_max_score", -100.0)
    return minari.create_dataset_from_buffers(dataset_id, episodes, algorithm_name="hand-made", **kwargs)


@pytest.fixture
def two_episode_dataset() -> minari.MinariDataset:
    """Episode 0 terminates after 3 steps, episode 1 is truncated after 4."""
    return write_dataset("test/pendulum/hand-v0", [make_episode(0, 3, terminated=True), make_episode(1, 4, terminated=False)])


def write_d4rl_file(path: Path, with_next_observations: bool, **overrides: np.ndarray) -> dict[str, np.ndarray]:
    """Two episodes of Hopper-shaped data: rows 0-2 end in a terminal, rows 3-5 in a timeout."""
    observations = np.arange(6 * 11, dtype=np.float32).reshape(6, 11)
    arrays = {
        "observations": observations,
        "actions": np.full((6, 3), 0.5, dtype=np.float32),
        "rewards": np.arange(6, dtype=np.float32),
        "terminals": np.array([0, 0, 1, 0, 0, 0], dtype=bool),
        "timeouts": np.array([0, 0, 0, 0, 0, 1], dtype=bool),
    }
    if with_next_observations:
        arrays["next_observations"] = observations + 1000.0
    arrays.update(overrides)
    with h5py.File(path, "w") as file:
        for key, value in arrays.items():
            file.create_dataset(key, data=value)
    return arrays


class TestMinari:
    def test_transitions_never_cross_episode_boundaries(self, two_episode_dataset: minari.MinariDataset) -> None:
        buffer = OfflineReplayBuffer.from_minari("test/pendulum/hand-v0", device="cpu")
        assert buffer.size() == 7
        obs, next_obs = buffer.observations.numpy(), buffer.next_observations.numpy()
        # Episode 0: steps 0..2; episode 1: steps 0..3, each next observation is the same episode's step + 1.
        expected_steps = np.array([0, 1, 2, 0, 1, 2, 3], dtype=np.float32)
        np.testing.assert_array_equal(obs[:, 0], expected_steps)
        np.testing.assert_array_equal(next_obs[:, 0], expected_steps + 1)
        np.testing.assert_array_equal(next_obs[:, 1], obs[:, 1])
        np.testing.assert_array_equal(obs[:, 1], [0, 0, 0, 10, 10, 10, 10])

    def test_dones_are_terminations_only(self, two_episode_dataset: minari.MinariDataset) -> None:
        buffer = OfflineReplayBuffer.from_minari(two_episode_dataset, device="cpu")
        np.testing.assert_array_equal(buffer.dones.numpy().ravel(), [0, 0, 1, 0, 0, 0, 0])
        # The truncated episode's last transition is kept with its true next observation (step 4).
        np.testing.assert_array_equal(buffer.next_observations[-1].numpy(), [4.0, 10.0, -4.0])

    def test_statistics(self, two_episode_dataset: minari.MinariDataset) -> None:
        buffer = OfflineReplayBuffer.from_minari(two_episode_dataset, device="cpu")
        stats = buffer.stats
        assert (stats.n_episodes, stats.n_terminations, stats.n_truncations) == (2, 1, 1)
        np.testing.assert_allclose(stats.episode_returns, [0 + 1 + 2, 1 + 2 + 3 + 4])
        np.testing.assert_array_equal(stats.episode_lengths, [3, 4])
        obs = buffer.observations.numpy()
        np.testing.assert_allclose(stats.obs_mean, obs.mean(axis=0), rtol=1e-6)
        np.testing.assert_allclose(stats.obs_std, obs.std(axis=0), rtol=1e-6)
        assert stats.reward_max == 4.0 and stats.reward_min == 0.0
        np.testing.assert_allclose(stats.action_min, [-1.0])
        np.testing.assert_allclose(stats.action_max, [1.0])

    def test_reference_scores_and_env(self, two_episode_dataset: minari.MinariDataset) -> None:
        buffer = OfflineReplayBuffer.from_minari(two_episode_dataset, device="cpu")
        assert buffer.env_id == "Pendulum-v1"
        assert buffer.reference_scores is not None
        assert buffer.reference_scores[:2] == (-1000.0, -100.0)
        assert buffer.normalized_score(-100.0) == pytest.approx(100.0)
        np.testing.assert_allclose(buffer.normalized_score(np.array([-1000.0, -550.0])), [0.0, 50.0])
        assert "Pendulum-v1" in buffer.describe()

    def test_no_reference_scores_is_a_clear_error(self) -> None:
        write_dataset("test/pendulum/noref-v0", [make_episode(0, 3, True)], ref_min_score=None, ref_max_score=None)
        buffer = OfflineReplayBuffer.from_minari("test/pendulum/noref-v0", device="cpu")
        assert buffer.reference_scores is None
        with pytest.raises(ValueError, match="no reference scores"):
            buffer.normalized_score(1.0)

    def test_concatenation(self, two_episode_dataset: minari.MinariDataset) -> None:
        write_dataset("test/pendulum/other-v0", [make_episode(0, 2, terminated=True, offset=100.0)])
        buffer = OfflineReplayBuffer.from_minari(["test/pendulum/hand-v0", "test/pendulum/other-v0"], device="cpu")
        assert buffer.size() == 9
        assert buffer.stats.n_episodes == 3
        np.testing.assert_array_equal(buffer.observations[-2:, 0].numpy(), [100.0, 101.0])
        np.testing.assert_array_equal(buffer.dones.numpy().ravel(), [0, 0, 1, 0, 0, 0, 0, 0, 1])
        assert "test/pendulum/hand-v0 + test/pendulum/other-v0" in buffer.describe()

    def test_unknown_id_lists_local_datasets_and_how_to_download(
        self, two_episode_dataset: minari.MinariDataset, minari_root: Path
    ) -> None:
        with pytest.raises(FileNotFoundError) as error:
            OfflineReplayBuffer.from_minari("mujoco/hopper/medium-v0")
        message = str(error.value)
        assert "test/pendulum/hand-v0" in message
        assert str(minari_root) in message
        assert "minari download mujoco/hopper/medium-v0" in message

    def test_download_respects_hf_hub_offline(self) -> None:
        with pytest.raises(FileNotFoundError, match="HF_HUB_OFFLINE"):
            OfflineReplayBuffer.from_minari("mujoco/hopper/medium-v0", download=True)

    def test_concatenating_different_spaces_is_refused(self, two_episode_dataset: minari.MinariDataset) -> None:
        episode = make_episode(0, 3, True)
        wide = EpisodeBuffer(
            id=0,
            observations=np.hstack([episode.observations, episode.observations]),
            actions=episode.actions,
            rewards=episode.rewards,
            terminations=episode.terminations,
            truncations=episode.truncations,
        )
        write_dataset("test/wide/hand-v0", [wide], env=None, observation_space=spaces.Box(-1, 1, (6,)),
                      action_space=PENDULUM_ACTIONS)  # fmt: skip
        with pytest.raises(ValueError, match=r"test/pendulum/hand-v0 \(observations \(3,\)\).*\(observations \(6,\)\)"):
            OfflineReplayBuffer.from_minari(["test/pendulum/hand-v0", "test/wide/hand-v0"])

    def test_nan_is_refused_with_its_place(self) -> None:
        episode = make_episode(0, 3, True)
        observations = episode.observations.copy()
        observations[2, 1] = np.nan
        bad = EpisodeBuffer(id=0, observations=observations, actions=episode.actions, rewards=episode.rewards,
                            terminations=episode.terminations, truncations=episode.truncations)  # fmt: skip
        write_dataset("test/pendulum/nan-v0", [bad])
        with pytest.raises(ValueError, match=r"nan-v0 episode 0: 'observations' holds NaN or inf at row 2"):
            OfflineReplayBuffer.from_minari("test/pendulum/nan-v0")

    def test_dict_observations_are_flattened(self) -> None:
        obs_space = spaces.Dict({"position": spaces.Box(-10, 10, (2,)), "goal": spaces.Box(-10, 10, (1,))})
        length = 3
        episode = EpisodeBuffer(
            id=0,
            observations={
                "position": np.arange(2 * (length + 1), dtype=np.float32).reshape(length + 1, 2),
                "goal": np.full((length + 1, 1), 7.0, dtype=np.float32),
            },
            actions=np.zeros((length, 1), dtype=np.float32),
            rewards=[0.0] * length,
            terminations=[False] * length,
            truncations=[False, False, True],
        )
        write_dataset("test/dict/hand-v0", [episode], env=None, observation_space=obs_space, action_space=PENDULUM_ACTIONS)
        buffer = OfflineReplayBuffer.from_minari("test/dict/hand-v0", device="cpu")
        assert buffer.observation_space.shape == (3,)
        # gymnasium sorts Dict keys: goal first, then position, as FlattenObservation does.
        np.testing.assert_array_equal(buffer.observations[1].numpy(), [7.0, 2.0, 3.0])
        np.testing.assert_array_equal(
            buffer.observations[1].numpy(), spaces.flatten(obs_space, {"position": np.array([2.0, 3.0]), "goal": [7.0]})
        )

    def test_image_observations_are_refused(self) -> None:
        image_space = spaces.Box(0, 255, (8, 8, 3), np.uint8)
        with pytest.raises(ValueError, match=r"observation space .* is not supported"):
            OfflineReplayBuffer.from_arrays(
                observations=np.zeros((2, 8, 8, 3), np.uint8),
                next_observations=np.zeros((2, 8, 8, 3), np.uint8),
                actions=np.zeros((2, 1)),
                rewards=np.zeros(2),
                terminations=np.zeros(2),
                truncations=np.ones(2),
                observation_space=image_space,
                action_space=PENDULUM_ACTIONS,
            )


class TestD4RLHDF5:
    def test_with_next_observations_keeps_every_row(self, tmp_path: Path) -> None:
        path = tmp_path / "hopper_medium-v2.hdf5"
        arrays = write_d4rl_file(path, with_next_observations=True)
        buffer = OfflineReplayBuffer.from_d4rl_hdf5(path, device="cpu")
        assert buffer.size() == 6
        np.testing.assert_array_equal(buffer.next_observations.numpy(), arrays["next_observations"])
        np.testing.assert_array_equal(buffer.dones.numpy().ravel(), [0, 0, 1, 0, 0, 0])
        assert buffer.env_id == "Hopper-v5"
        assert buffer.reference_scores is not None
        assert buffer.reference_scores[:2] == (-20.272305, 3234.3)
        assert buffer.stats.n_episodes == 2 and buffer.stats.n_truncations == 1
        np.testing.assert_allclose(buffer.stats.episode_returns, [0 + 1 + 2, 3 + 4 + 5])

    def test_without_next_observations(self, tmp_path: Path) -> None:
        path = tmp_path / "hopper_medium-v2.hdf5"
        arrays = write_d4rl_file(path, with_next_observations=False)
        buffer = OfflineReplayBuffer.from_d4rl_hdf5(path, device="cpu")
        obs = arrays["observations"]
        # The timed-out row 5 has no successor and is dropped; terminal row 2 bootstraps from nothing.
        assert buffer.size() == 5
        np.testing.assert_array_equal(buffer.observations.numpy(), obs[:5])
        np.testing.assert_array_equal(buffer.next_observations.numpy(), [obs[1], obs[2], obs[2], obs[4], obs[5]])
        np.testing.assert_array_equal(buffer.dones.numpy().ravel(), [0, 0, 1, 0, 0])

    def test_concatenated_files(self, tmp_path: Path) -> None:
        write_d4rl_file(tmp_path / "hopper_medium-v2.hdf5", with_next_observations=True)
        write_d4rl_file(tmp_path / "hopper_expert-v2.hdf5", with_next_observations=True)
        buffer = OfflineReplayBuffer.from_d4rl_hdf5([tmp_path / "hopper_medium-v2.hdf5", tmp_path / "hopper_expert-v2.hdf5"])
        assert buffer.size() == 12 and buffer.stats.n_episodes == 4

    def test_missing_key(self, tmp_path: Path) -> None:
        path = tmp_path / "hopper_medium-v2.hdf5"
        with h5py.File(path, "w") as file:
            file.create_dataset("observations", data=np.zeros((3, 11)))
            file.create_dataset("actions", data=np.zeros((3, 3)))
        with pytest.raises(ValueError, match="lacks rewards, terminals, timeouts"):
            OfflineReplayBuffer.from_d4rl_hdf5(path)

    def test_length_mismatch(self, tmp_path: Path) -> None:
        path = tmp_path / "hopper_medium-v2.hdf5"
        write_d4rl_file(path, with_next_observations=False, rewards=np.zeros(5, np.float32))
        with pytest.raises(ValueError, match="'rewards' has 5 rows but 'observations' has 6"):
            OfflineReplayBuffer.from_d4rl_hdf5(path)

    def test_inf_is_refused(self, tmp_path: Path) -> None:
        path = tmp_path / "hopper_medium-v2.hdf5"
        write_d4rl_file(path, with_next_observations=True, rewards=np.array([0, 1, np.inf, 3, 4, 5], np.float32))
        with pytest.raises(ValueError, match="'rewards' holds NaN or inf at row 2"):
            OfflineReplayBuffer.from_d4rl_hdf5(path)

    def test_truncated_file(self, tmp_path: Path) -> None:
        path = tmp_path / "hopper_medium-v2.hdf5"
        write_d4rl_file(path, with_next_observations=True)
        content = path.read_bytes()
        path.write_bytes(content[: len(content) // 2])
        with pytest.raises(ValueError, match="truncated or corrupt"):
            OfflineReplayBuffer.from_d4rl_hdf5(path)

    def test_missing_file(self, tmp_path: Path) -> None:
        with pytest.raises(FileNotFoundError, match="does not exist"):
            OfflineReplayBuffer.from_d4rl_hdf5(tmp_path / "nope.hdf5")


def make_array_buffer(n: int = 10, **transforms) -> OfflineReplayBuffer:
    rng = np.random.default_rng(0)
    observations = rng.normal(5.0, 3.0, size=(n, 3))
    truncations = np.zeros(n, dtype=bool)
    truncations[[n // 2 - 1, n - 1][: min(n, 2)]] = True
    return OfflineReplayBuffer.from_arrays(
        observations=observations,
        next_observations=observations + 1.0,
        actions=rng.uniform(-2, 2, size=(n, 1)),
        rewards=np.arange(n, dtype=np.float64),
        terminations=np.zeros(n, dtype=bool),
        truncations=truncations,
        observation_space=PENDULUM_OBS,
        action_space=PENDULUM_ACTIONS,
        env_id="Pendulum-v1",
        device="cpu",
        **transforms,
    )


class TestArraysAndSampling:
    def test_sample_shapes_and_types(self) -> None:
        buffer = make_array_buffer()
        batch = buffer.sample(32)
        assert batch.observations.shape == (32, 3) and batch.next_observations.shape == (32, 3)
        assert batch.actions.shape == (32, 1) and batch.rewards.shape == (32, 1) and batch.dones.shape == (32, 1)
        assert all(tensor.dtype == th.float32 for tensor in batch[:5])
        # Every sampled row is a real transition: next_obs = obs + 1 and the reward identifies the row.
        th.testing.assert_close(batch.next_observations, batch.observations + 1.0)
        rows = batch.rewards.long().ravel()
        th.testing.assert_close(batch.observations, buffer.observations[rows])

    def test_sampling_is_uniform_and_seeded(self) -> None:
        buffer = make_array_buffer(n=10)
        th.manual_seed(3)
        rows = buffer.sample(100_000).rewards.long().ravel()
        counts = th.bincount(rows, minlength=10).numpy()
        # 10,000 expected per row, binomial std ~95: 5 std.
        assert np.all(np.abs(counts - 10_000) < 500), counts
        th.manual_seed(3)
        th.testing.assert_close(buffer.sample(100_000).rewards.long().ravel(), rows)

    def test_memory_is_the_raw_float32_size(self) -> None:
        buffer = make_array_buffer(n=1000)
        raw = 1000 * (3 + 3 + 1 + 1 + 1) * 4
        assert buffer.nbytes <= 1.2 * raw

    def test_read_only(self) -> None:
        with pytest.raises(TypeError, match="read-only"):
            make_array_buffer().add(np.zeros(3), np.zeros(3), np.zeros(1), np.zeros(1), np.zeros(1), [{}])

    def test_empty_dataset(self) -> None:
        with pytest.raises(ValueError, match="holds no transitions"):
            make_array_buffer(n=0)

    def test_shape_mismatch_names_the_field(self) -> None:
        with pytest.raises(ValueError, match=r"'actions' has shape \(4, 2\), expected \(4, 1\)"):
            OfflineReplayBuffer.from_arrays(
                observations=np.zeros((4, 3)),
                next_observations=np.zeros((4, 3)),
                actions=np.zeros((4, 2)),
                rewards=np.zeros(4),
                terminations=np.zeros(4),
                truncations=np.zeros(4),
                observation_space=PENDULUM_OBS,
                action_space=PENDULUM_ACTIONS,
            )

    def test_discrete_actions_are_refused(self) -> None:
        with pytest.raises(ValueError, match="only continuous Box action spaces"):
            OfflineReplayBuffer.from_arrays(
                observations=np.zeros((4, 3)),
                next_observations=np.zeros((4, 3)),
                actions=np.zeros((4, 1)),
                rewards=np.zeros(4),
                terminations=np.zeros(4),
                truncations=np.zeros(4),
                observation_space=PENDULUM_OBS,
                action_space=spaces.Discrete(3),  # type: ignore[arg-type]
            )


class TestTransformsAndEnv:
    def test_observation_normalization(self) -> None:
        raw = make_array_buffer(n=200)
        buffer = make_array_buffer(n=200, normalize_observations=True)
        obs = buffer.observations.numpy()
        np.testing.assert_allclose(obs.mean(axis=0), 0.0, atol=1e-5)
        np.testing.assert_allclose(obs.std(axis=0), raw.stats.obs_std / (raw.stats.obs_std + 1e-3), rtol=1e-5)
        expected_next = (raw.next_observations.numpy() - raw.stats.obs_mean) / (raw.stats.obs_std + 1e-3)
        np.testing.assert_allclose(buffer.next_observations.numpy(), expected_next, rtol=1e-5, atol=1e-6)
        # Statistics describe the raw data.
        np.testing.assert_allclose(buffer.stats.obs_mean, raw.stats.obs_mean)

    def test_reward_transforms(self) -> None:
        buffer = make_array_buffer(n=10, reward_scale=2.0, reward_bias=-1.0)
        np.testing.assert_allclose(buffer.rewards.numpy().ravel(), np.arange(10) * 2.0 - 1.0)
        # Episodes are rows 0-4 (return 10) and 5-9 (return 35): IQL's scale is 1000 / 25.
        iql = make_array_buffer(n=10, reward_scale="return_range")
        assert iql.transforms.reward_scale == pytest.approx(40.0)
        np.testing.assert_allclose(iql.rewards.numpy().ravel(), np.arange(10) * 40.0)

    def test_transforms_round_trip_and_the_env_emits_its_own_observations(self) -> None:
        buffer = make_array_buffer(n=50, normalize_observations=True)
        restored = DatasetTransforms.from_dict(buffer.transforms.to_dict())
        np.testing.assert_array_equal(restored.obs_mean, buffer.transforms.obs_mean)
        obs, _ = buffer.make_env().reset(seed=0)
        raw_obs, _ = gym.make("Pendulum-v1").reset(seed=0)
        np.testing.assert_array_equal(obs, raw_obs)
        # An env observation is standardized in its own precision, then stored in float32
        shifted = buffer.stats.obs_mean[None].astype(np.float64) + 1.0
        mean, std = buffer.transforms.obs_mean, buffer.transforms.obs_std
        assert mean is not None and std is not None
        np.testing.assert_array_equal(buffer.transforms.normalize_obs(shifted), ((shifted - mean) / std).astype(np.float32))

    def test_check_env(self) -> None:
        buffer = make_array_buffer()
        buffer.check_env(gym.make("Pendulum-v1"))
        with pytest.raises(ValueError, match=r"observations of shape \(3,\) but env MountainCarContinuous-v0 has \(2,\)"):
            buffer.check_env(gym.make("MountainCarContinuous-v0"))
        with pytest.raises(
            ValueError,
            match=r"low \[-2.0\] and high \[2.0\] but env Pendulum-v1 has actions .* low \[-1.0\] and high \[1.0\]",
        ):
            buffer.check_env(gym.wrappers.RescaleAction(gym.make("Pendulum-v1"), np.float32(-1.0), np.float32(1.0)))

    def test_reference_scores_argument(self) -> None:
        buffer = OfflineReplayBuffer.from_arrays(
            observations=np.zeros((2, 3)),
            next_observations=np.zeros((2, 3)),
            actions=np.zeros((2, 1)),
            rewards=np.ones(2),
            terminations=np.zeros(2),
            truncations=np.array([False, True]),
            observation_space=PENDULUM_OBS,
            action_space=PENDULUM_ACTIONS,
            reference_scores=ReferenceScores(0.0, 4.0, "test"),
        )
        assert buffer.normalized_score(buffer.stats.episode_returns) == pytest.approx([50.0])


def test_actions_are_stored_as_sb3_scales_them() -> None:
    buffer = make_array_buffer(n=50)
    raw = np.random.default_rng(0)
    raw.normal(5.0, 3.0, size=(50, 3))  # same draws as make_array_buffer, to recover its actions
    raw_actions = raw.uniform(-2, 2, size=(50, 1))
    policy_scaled = SAC("MlpPolicy", "Pendulum-v1", device="cpu").policy.scale_action(raw_actions)
    np.testing.assert_allclose(buffer.actions.numpy(), policy_scaled, atol=1e-6)
    np.testing.assert_allclose(buffer.stats.action_max, raw_actions.max(axis=0), rtol=1e-6)


def test_best_episodes_are_the_rows_of_the_highest_raw_returns() -> None:
    """Episodes of 2, 3 and 1 transitions with returns 3, 1 and 5, ranked on the rewards before their scaling."""
    ends = np.array([False, True, False, False, True, True])
    buffer = OfflineReplayBuffer.from_arrays(
        observations=np.zeros((6, 3)), next_observations=np.zeros((6, 3)), actions=np.zeros((6, 1)),
        rewards=np.array([1.0, 2.0, 0.0, 0.0, 1.0, 5.0]), terminations=ends, truncations=np.zeros(6, bool),
        observation_space=PENDULUM_OBS, action_space=PENDULUM_ACTIONS, device="cpu", reward_scale=-1.0,
    )  # fmt: skip
    assert buffer.best_episodes(1 / 3).tolist() == [5]
    assert buffer.best_episodes(0.1).tolist() == [5]  # at least one episode
    assert buffer.best_episodes(2 / 3).tolist() == [0, 1, 5]
    assert buffer.best_episodes(1.0).tolist() == list(range(6))
    for fraction in (0.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match=r"best episodes must be in \(0, 1\]"):
            buffer.best_episodes(fraction)
