import json
import os
from pathlib import Path

import minari
import numpy as np
import pytest
import stable_baselines3

from sb3_rlad import OfflineReplayBuffer
from sb3_rlad.common.reference_scores import ReferenceScores, d4rl_reference_scores
from sb3_rlad.datasets import PENDULUM_DATASET_ID, build_d4rl_datasets, env_short_name, make_pendulum_dataset
from sb3_rlad.datasets.__main__ import main
from sb3_rlad.datasets.d4rl_protocol import medium_target_return, select_medium_checkpoint
from sb3_rlad.datasets.online import LOG_FILE, TRANSITIONS_FILE, OnlineRun, OnlineRunConfig
from sb3_rlad.datasets.writing import episodes_from_transitions

# A tiny D4RL-protocol run on Pendulum-v1 (200-step episodes): three checkpoints, two-episode datasets.
TINY_RUN = dict(online_steps=600, dataset_steps=400, eval_freq=200, eval_episodes=1, learning_starts=100)


def tiny_run_argv(work_dir: Path, **overrides: int) -> list[str]:
    options = {**TINY_RUN, **overrides}
    argv = ["make", "--env", "Pendulum-v1", "--namespace", "tiny", "--work-dir", str(work_dir)]
    for name, value in options.items():
        argv += ["--" + name.replace("_", "-"), str(value)]
    return argv


def episode_arrays(dataset: minari.MinariDataset) -> dict[str, np.ndarray]:
    """Transitions of all episodes, concatenated in order."""
    episodes = list(dataset.iterate_episodes())
    return {
        "observations": np.concatenate([episode.observations[:-1] for episode in episodes]),
        "next_observations": np.concatenate([episode.observations[1:] for episode in episodes]),
        "actions": np.concatenate([episode.actions for episode in episodes]),
        "rewards": np.concatenate([episode.rewards for episode in episodes]),
        "terminations": np.concatenate([episode.terminations for episode in episodes]),
        "truncations": np.concatenate([episode.truncations for episode in episodes]),
    }


def file_stamps(folder: Path) -> dict[str, int]:
    return {str(path): path.stat().st_mtime_ns for path in sorted(folder.rglob("*")) if path.is_file()}


def test_pendulum_dataset(capsys: pytest.CaptureFixture) -> None:
    assert main(["make", "pendulum", "--steps", "1000", "--seed", "3"]) == 0
    assert "sb3-rlad/pendulum/random-v0" in capsys.readouterr().out
    dataset = minari.load_dataset(PENDULUM_DATASET_ID)
    assert (dataset.total_steps, dataset.total_episodes) == (1000, 5)
    for episode in dataset.iterate_episodes():
        assert len(episode) == 200
        assert not episode.terminations.any()
        assert episode.truncations.tolist() == [False] * 199 + [True]
        assert np.all(np.abs(episode.actions) <= 2.0)
    returns = [float(np.sum(episode.rewards)) for episode in dataset.iterate_episodes()]
    metadata = dataset.storage.metadata
    assert metadata["ref_min_score"] == pytest.approx(np.mean(returns))
    assert metadata["ref_max_score"] == -150.0
    buffer = OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID)
    assert buffer.size() == 1000
    assert buffer.reference_scores is not None and buffer.reference_scores.max == -150.0
    assert main(["make", "pendulum", "--steps", "1000"]) == 0  # the quick-start command can be rerun
    assert "already exists" in capsys.readouterr().out


def test_pendulum_seeding() -> None:
    first = episode_arrays(make_pendulum_dataset("test/pendulum/a-v0", n_steps=400, seed=1))
    same = episode_arrays(make_pendulum_dataset("test/pendulum/b-v0", n_steps=400, seed=1))
    other = episode_arrays(make_pendulum_dataset("test/pendulum/c-v0", n_steps=400, seed=2))
    for name in first:
        np.testing.assert_array_equal(first[name], same[name])
    assert not np.array_equal(first["observations"], other["observations"])
    assert not np.array_equal(first["actions"], other["actions"])


def test_existing_dataset_is_kept_unless_overwritten(minari_root: Path) -> None:
    original = episode_arrays(make_pendulum_dataset(n_steps=200, seed=0))
    with pytest.raises(FileExistsError, match="overwrite"):
        make_pendulum_dataset(n_steps=200, seed=1)
    np.testing.assert_array_equal(episode_arrays(minari.load_dataset(PENDULUM_DATASET_ID))["actions"], original["actions"])
    replaced = episode_arrays(make_pendulum_dataset(n_steps=200, seed=1, overwrite=True))
    assert not np.array_equal(replaced["actions"], original["actions"])
    assert list(minari.list_local_datasets()) == [PENDULUM_DATASET_ID]
    assert not [path for path in minari_root.rglob(".*") if path.is_dir()], "temporary folders left behind"


def test_failed_write_leaves_no_partial_dataset(minari_root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    original = episode_arrays(make_pendulum_dataset(n_steps=200, seed=0))

    def fail(*args, **kwargs) -> None:
        raise RuntimeError("disk full")

    with monkeypatch.context() as patch:
        patch.setattr("minari.dataset._storages.hdf5_storage.HDF5Storage.update_episodes", fail)
        with pytest.raises(RuntimeError, match="disk full"):
            make_pendulum_dataset("test/pendulum/new-v0", n_steps=200)
        with pytest.raises(RuntimeError, match="disk full"):
            make_pendulum_dataset(n_steps=200, seed=1, overwrite=True)
    assert list(minari.list_local_datasets()) == [PENDULUM_DATASET_ID]
    np.testing.assert_array_equal(episode_arrays(minari.load_dataset(PENDULUM_DATASET_ID))["actions"], original["actions"])
    assert not [path for path in minari_root.rglob(".*") if path.is_dir()]


def test_episodes_from_transitions() -> None:
    n_steps = 7
    observations = np.arange(n_steps, dtype=np.float64).reshape(n_steps, 1)
    next_observations = observations + 0.5
    terminations = np.array([0, 1, 0, 0, 0, 0, 0], dtype=bool)
    truncations = np.array([0, 0, 0, 1, 0, 0, 0], dtype=bool)
    episodes = episodes_from_transitions(
        observations,
        next_observations,
        observations.astype(np.float32),
        np.arange(n_steps, dtype=np.float64),
        terminations,
        truncations,
    )
    assert [len(episode) for episode in episodes] == [2, 2, 3]
    np.testing.assert_array_equal(np.asarray(episodes[0].observations)[:, 0], [0.0, 1.0, 1.5])
    np.testing.assert_array_equal(np.asarray(episodes[2].observations)[:, 0], [4.0, 5.0, 6.0, 6.5])
    assert [episode.terminations[-1] for episode in episodes] == [True, False, False]
    assert [episode.truncations[-1] for episode in episodes] == [False, True, True]  # the unfinished tail is truncated


def test_d4rl_protocol_tiny_pendulum_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    work_dir = tmp_path / "run"
    assert main(tiny_run_argv(work_dir)) == 0
    ids = {level: f"tiny/pendulum/{level}-v0" for level in ("random", "medium", "medium-replay", "expert", "medium-expert")}
    datasets = {level: minari.load_dataset(dataset_id) for level, dataset_id in ids.items()}

    log = json.loads((work_dir / LOG_FILE).read_text())
    assert [entry["step"] for entry in log["checkpoints"]] == [200, 400, 600]
    best_return = max(entry["eval_return"] for entry in log["checkpoints"])
    random_return = float(np.mean([np.sum(episode.rewards) for episode in datasets["random"].iterate_episodes()]))
    for dataset in datasets.values():  # Pendulum has no D4RL entry: the run's own reference scores
        assert dataset.storage.metadata["ref_min_score"] == pytest.approx(random_return)
        assert dataset.storage.metadata["ref_max_score"] == pytest.approx(best_return)
        assert set(dataset.storage.metadata["author"]) == {"sb3-rlad dataset builder"}
    for level in ("random", "medium", "expert"):
        assert datasets[level].total_steps == 400

    run = OnlineRun(work_dir, OnlineRunConfig("Pendulum-v1", 0, 100, 200, 1))
    medium = select_medium_checkpoint(run.checkpoints, medium_target_return(ReferenceScores(random_return, best_return, "")))
    assert f"steps 0-{medium.step}" in datasets["medium-replay"].storage.metadata["description"]
    replay = episode_arrays(datasets["medium-replay"])
    with np.load(work_dir / TRANSITIONS_FILE) as stored:
        np.testing.assert_array_equal(replay["observations"], stored["observations"][: medium.step])
        np.testing.assert_array_equal(replay["next_observations"], stored["next_observations"][: medium.step])
        np.testing.assert_array_equal(replay["rewards"], stored["rewards"][: medium.step])
        np.testing.assert_allclose(replay["actions"], 2.0 * stored["buffer_actions"][: medium.step])  # Pendulum: [-2, 2]
    assert replay["truncations"].sum() == medium.step // 200 and not replay["terminations"].any()

    combined = episode_arrays(datasets["medium-expert"])
    medium_data, expert_data = episode_arrays(datasets["medium"]), episode_arrays(datasets["expert"])
    for name in combined:
        np.testing.assert_array_equal(combined[name], np.concatenate([medium_data[name], expert_data[name]]))
    assert not np.array_equal(medium_data["actions"], episode_arrays(datasets["random"])["actions"])

    # A rerun trains nothing and rewrites nothing.
    stamps = file_stamps(work_dir), file_stamps(Path(os.environ["MINARI_DATASETS_PATH"]))

    def no_training(*args, **kwargs) -> None:
        raise AssertionError("the rerun trained again")

    monkeypatch.setattr(stable_baselines3.SAC, "learn", no_training)
    assert main(tiny_run_argv(work_dir)) == 0
    assert (file_stamps(work_dir), file_stamps(Path(os.environ["MINARI_DATASETS_PATH"]))) == stamps


def test_online_run_resumes_from_last_checkpoint(tmp_path: Path) -> None:
    work_dir = tmp_path / "run"
    options = dict(online_steps=300, dataset_steps=200, eval_freq=150, eval_episodes=1, learning_starts=100)
    build_d4rl_datasets("Pendulum-v1", ["medium-replay"], work_dir=work_dir, **options)  # type: ignore[arg-type]
    first_stamps = file_stamps(work_dir / "checkpoints")
    with np.load(work_dir / TRANSITIONS_FILE) as stored:
        first_observations = stored["observations"]

    options["online_steps"] = 450
    build_d4rl_datasets("Pendulum-v1", ["medium-replay"], work_dir=work_dir, overwrite=True, **options)  # type: ignore[arg-type]
    log = json.loads((work_dir / LOG_FILE).read_text())
    assert [entry["step"] for entry in log["checkpoints"]] == [150, 300, 450]
    second_stamps = file_stamps(work_dir / "checkpoints")
    assert all(second_stamps[path] == stamp for path, stamp in first_stamps.items()), "a checkpoint was rewritten"
    run = OnlineRun(work_dir, OnlineRunConfig("Pendulum-v1", 0, 100, 150, 1))
    transitions = run.transitions(450)
    np.testing.assert_array_equal(transitions["observations"][:300], first_observations)
    # The episode running at step 300 was cut by the restart: truncated there, a fresh one follows.
    assert np.flatnonzero(transitions["truncations"]).tolist() == [199, 299]
    assert not np.array_equal(transitions["observations"][300], transitions["next_observations"][299])


def test_resume_with_other_settings_is_refused(tmp_path: Path) -> None:
    options = dict(online_steps=200, dataset_steps=200, eval_freq=200, eval_episodes=1, learning_starts=100)
    build_d4rl_datasets("Pendulum-v1", ["expert"], work_dir=tmp_path, **options)  # type: ignore[arg-type]
    options["eval_freq"] = 100
    with pytest.raises(ValueError, match="eval_freq"):
        build_d4rl_datasets("Pendulum-v1", ["expert"], work_dir=tmp_path, overwrite=True, **options)  # type: ignore[arg-type]


def test_hopper_random_level_has_terminations(tmp_path: Path) -> None:
    datasets = build_d4rl_datasets("Hopper-v5", ["random"], online_steps=1000, dataset_steps=300, work_dir=tmp_path)
    assert not list(tmp_path.iterdir()), "the random level needs no online training when D4RL has reference scores"
    dataset = datasets["random"]
    assert dataset.spec.dataset_id == "sb3-rlad/hopper/random-v0"
    assert dataset.total_steps >= 300
    reference = d4rl_reference_scores("Hopper-v5")
    assert reference is not None
    assert dataset.storage.metadata["ref_min_score"] == reference.min
    assert dataset.storage.metadata["ref_max_score"] == reference.max
    initial_state = np.array([1.25] + [0.0] * 10)  # Hopper's init qpos[1:] and qvel, before the reset noise (5e-3)
    for episode in dataset.iterate_episodes():
        assert episode.terminations.tolist() == [False] * (len(episode) - 1) + [True]  # random Hopper falls fast
        assert not episode.truncations.any()
        assert np.abs(episode.observations[0] - initial_state).max() < 0.01


def test_bad_inputs(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    common = dict(online_steps=100, dataset_steps=100, work_dir=tmp_path)
    with pytest.raises(ValueError, match="Unknown env id 'NoSuchEnv-v0'"):
        build_d4rl_datasets("NoSuchEnv-v0", ["random"], **common)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"Unknown level.*'mediocre'"):
        build_d4rl_datasets("Hopper-v5", ["random", "mediocre"], **common)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="levels"):
        build_d4rl_datasets("Hopper-v5", "random", **common)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="dataset_steps must be at least 1"):
        build_d4rl_datasets("Hopper-v5", ["random"], online_steps=100, dataset_steps=0, work_dir=tmp_path)
    with pytest.raises(ValueError, match="Box action space"):
        build_d4rl_datasets("CartPole-v1", ["random"], **common)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n_steps"):
        make_pendulum_dataset(n_steps=0)
    with pytest.raises(SystemExit):
        main(["make", "--env", "Hopper-v5", "--levels", "random"])  # no --work-dir etc.
    assert "--work-dir" in capsys.readouterr().err
    assert main(["make", "--env", "Hopper-v5", "--levels", "expertish", "--online-steps", "1", "--dataset-steps", "1",
                 "--work-dir", str(tmp_path)]) == 2  # fmt: skip
    assert "Unknown level" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["make", "pendulum", "--env", "Hopper-v5"])
    assert not list(tmp_path.iterdir())


def test_list_and_env_slug(capsys: pytest.CaptureFixture, minari_root: Path) -> None:
    make_pendulum_dataset(n_steps=200)
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert str(minari_root) in out
    assert f"{PENDULUM_DATASET_ID}: 200 steps, 1 episodes" in out
    assert env_short_name("Hopper-v5") == "hopper"
    assert env_short_name("AdroitHandPen-v1") == "pen"
    assert env_short_name("HalfCheetah-v5") == "halfcheetah"


def test_hopper_medium_replay_keeps_terminations(tmp_path: Path) -> None:
    options = dict(online_steps=300, dataset_steps=100, eval_freq=300, eval_episodes=1, learning_starts=300)
    with pytest.warns(UserWarning, match="No checkpoint reached the medium target return 1078.1"):
        datasets = build_d4rl_datasets("Hopper-v5", ["medium-replay"], work_dir=tmp_path, **options)  # type: ignore[arg-type]
    episodes = list(datasets["medium-replay"].iterate_episodes())
    assert sum(len(episode) for episode in episodes) == 300
    assert episodes[0].observations.dtype == np.float64
    for episode in episodes[:-1]:  # uniform-random warm-up: Hopper falls within a few dozen steps
        assert episode.terminations.tolist() == [False] * (len(episode) - 1) + [True]
    assert episodes[-1].truncations[-1] and not episodes[-1].terminations.any()  # unfinished at the checkpoint
    with np.load(tmp_path / TRANSITIONS_FILE) as stored:
        assert len(episodes) - 1 == int(stored["dones"].sum()) and not stored["timeouts"].any()


def test_shorter_rerun_than_the_first_checkpoint_is_refused(tmp_path: Path) -> None:
    options = dict(dataset_steps=200, eval_freq=200, eval_episodes=1, learning_starts=200)
    build_d4rl_datasets("Pendulum-v1", ["expert"], online_steps=200, work_dir=tmp_path, namespace="a", **options)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="no checkpoint within online_steps=100"):
        build_d4rl_datasets("Pendulum-v1", ["expert"], online_steps=100, work_dir=tmp_path, namespace="b", **options)  # type: ignore[arg-type]


def test_a_dataset_of_an_sb3_agent_with_noisy_actions(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    agent = stable_baselines3.SAC("MlpPolicy", "Hopper-v5", seed=0, device="cpu", policy_kwargs={"net_arch": [8]})
    agent.save(tmp_path / "agent.zip")
    argv = ["make", "--env", "Hopper-v5", "--policy", str(tmp_path / "agent.zip"), "--dataset-steps", "300",
            "--namespace", "heldout", "--name", "noisy", "--seed", "1"]  # fmt: skip
    assert main(argv) == 2  # SB3's load() would unpickle the zip
    assert "--trust-files" in capsys.readouterr().err
    assert main([*argv, "--trust-files", "--noise", "0.3"]) == 0
    buffer = OfflineReplayBuffer.from_minari("heldout/hopper/noisy-v0", "cpu")
    reference = d4rl_reference_scores("Hopper-v5")
    assert buffer.size() >= 300 and reference is not None and buffer.reference_scores is not None
    assert buffer.reference_scores[:2] == reference[:2]
    greedy = agent.predict(buffer.observations[:50].numpy(), deterministic=True)[0]
    noise = buffer.actions[:50].numpy() - greedy
    assert 0.2 < noise.std() < 0.4 and np.abs(buffer.actions.numpy()).max() <= 1.0
    assert main([*argv, "--trust-files", "--noise", "-1", "--overwrite"]) == 2
    assert "noise must be a finite number >= 0, got -1.0" in capsys.readouterr().err


def test_the_pendulum_preset_takes_the_namespace(capsys: pytest.CaptureFixture) -> None:
    assert main(["make", "pendulum", "--steps", "400", "--namespace", "mine"]) == 0
    assert "mine/pendulum/random-v0" in minari.list_local_datasets()
    assert PENDULUM_DATASET_ID not in minari.list_local_datasets()
