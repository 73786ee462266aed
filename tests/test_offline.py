from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import (
    CallbackList,
    CheckpointCallback,
    StopTrainingOnNoModelImprovement,
)
from stable_baselines3.common.logger import configure

from sb3_rlad import OfflineReplayBuffer
from sb3_rlad.common.callbacks import OfflineEvalCallback
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.sac import OfflineSAC
from sb3_rlad.td3 import OfflineTD3

from helpers import StepCounter, small_net


@pytest.fixture
def pendulum() -> OfflineReplayBuffer:
    make_pendulum_dataset(n_steps=2000, seed=0)
    return OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")


def make_sac(buffer: OfflineReplayBuffer, **kwargs: Any) -> OfflineSAC:
    kwargs.setdefault("policy_kwargs", small_net())
    return OfflineSAC("MlpPolicy", dataset=buffer, batch_size=64, seed=0, device="cpu", **kwargs)


def test_learn_never_steps_the_training_env(pendulum: OfflineReplayBuffer) -> None:
    train_env = StepCounter(gym.make("Pendulum-v1"))
    eval_env = StepCounter(gym.make("Pendulum-v1"))
    model = make_sac(pendulum, env=train_env)
    model.learn(40, callback=OfflineEvalCallback(eval_env, reference_scores=pendulum.reference_scores, eval_freq=20,
                                                 n_eval_episodes=1, verbose=0, warn=False))  # fmt: skip
    assert train_env.n_steps == 0
    assert eval_env.n_steps == 2 * 200
    assert model.num_timesteps == 40 and model._n_updates == 40


def test_learn_is_sb3_sac_train_on_the_same_buffer(pendulum: OfflineReplayBuffer) -> None:
    offline = make_sac(pendulum)
    offline.learn(30)
    reference = SAC("MlpPolicy", "Pendulum-v1", batch_size=64, seed=0, device="cpu", policy_kwargs=small_net())
    reference.replay_buffer = pendulum
    reference.set_logger(configure(None, []))
    reference.train(gradient_steps=30, batch_size=64)
    for (name, ours), theirs in zip(offline.policy.state_dict().items(), reference.policy.state_dict().values(), strict=True):
        th.testing.assert_close(ours, theirs, msg=name)


def test_dataset_env_and_checks(pendulum: OfflineReplayBuffer) -> None:
    model = make_sac(pendulum)
    assert model.get_env() is not None and model.observation_space.shape == (3,)
    with pytest.raises(ValueError, match=r"observations of shape \(3,\) but env MountainCarContinuous-v0 has \(2,\)"):
        make_sac(pendulum, env="MountainCarContinuous-v0")
    with pytest.raises(ValueError, match="trains offline: learning_starts, train_freq cannot be set"):
        make_sac(pendulum, learning_starts=100, train_freq=4)
    with pytest.raises(ValueError, match="needs dataset="):
        OfflineSAC("MlpPolicy", "Pendulum-v1")


def test_callbacks_and_csv_logger(pendulum: OfflineReplayBuffer, tmp_path: Path) -> None:
    model = make_sac(pendulum)
    model.set_logger(configure(str(tmp_path / "log"), ["csv"]))
    checkpoints = CheckpointCallback(save_freq=25, save_path=str(tmp_path / "checkpoints"), name_prefix="sac")
    model.learn(50, callback=CallbackList([checkpoints]), log_interval=10, progress_bar=True)
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == ["sac_25_steps.zip", "sac_50_steps.zip"]
    rows = (tmp_path / "log" / "progress.csv").read_text().splitlines()
    header = rows[0].split(",")
    steps = [int(row.split(",")[header.index("time/total_timesteps")]) for row in rows[1:]]
    assert steps == [10, 20, 30, 40, 50]


def test_eval_callback_scores_best_model_and_npz(pendulum: OfflineReplayBuffer, tmp_path: Path) -> None:
    model = make_sac(pendulum)
    callback = OfflineEvalCallback(pendulum, eval_freq=10, n_eval_episodes=2, log_path=str(tmp_path),
                                   best_model_save_path=str(tmp_path), verbose=0)  # fmt: skip
    model.learn(30, callback=callback)
    evaluations = np.load(tmp_path / "evaluations.npz")
    np.testing.assert_array_equal(evaluations["timesteps"], [10, 20, 30])
    assert evaluations["results"].shape == (3, 2)
    assert pendulum.reference_scores is not None
    ref_min, ref_max = pendulum.reference_scores.min, pendulum.reference_scores.max
    expected = 100 * (evaluations["results"] - ref_min) / (ref_max - ref_min)
    np.testing.assert_allclose(evaluations["normalized_scores"], expected)
    means = evaluations["normalized_scores"].mean(axis=1)
    assert callback.last_normalized_score == pytest.approx(means[-1])
    assert callback.best_normalized_score == pytest.approx(means.max())
    assert (tmp_path / "best_model.zip").exists()
    assert not list(tmp_path.glob("*.tmp*"))


def test_stop_on_no_improvement(pendulum: OfflineReplayBuffer) -> None:
    model = make_sac(pendulum)
    stop = StopTrainingOnNoModelImprovement(max_no_improvement_evals=0, min_evals=1)
    callback = OfflineEvalCallback(pendulum, eval_freq=5, n_eval_episodes=1, callback_after_eval=stop, verbose=0)
    model.learn(1000, callback=callback)
    # The second evaluation cannot improve on the first unless its return is higher; training stops at once then.
    assert model.num_timesteps < 1000
    assert model.num_timesteps % 5 == 0


def test_save_load_continue(pendulum: OfflineReplayBuffer, tmp_path: Path) -> None:
    model = make_sac(pendulum)
    model.learn(20)
    model.save(tmp_path / "model.zip")
    loaded = OfflineSAC.load(tmp_path / "model.zip", dataset=pendulum, device="cpu")
    assert loaded.dataset is pendulum and loaded.dataset_name == PENDULUM_DATASET_ID
    for ours, theirs in zip(model.policy.state_dict().values(), loaded.policy.state_dict().values(), strict=True):
        th.testing.assert_close(ours, theirs)
    loaded.learn(10, reset_num_timesteps=False)
    assert loaded.num_timesteps == 30
    without_data = OfflineSAC.load(tmp_path / "model.zip", device="cpu")
    with pytest.raises(ValueError, match="has no dataset"):
        without_data.learn(1)


def test_offline_td3(pendulum: OfflineReplayBuffer) -> None:
    model = OfflineTD3("MlpPolicy", dataset=pendulum, batch_size=32, seed=0, device="cpu", policy_kwargs=small_net())
    before = [p.clone() for p in model.actor.parameters()]
    model.learn(4)
    # TD3 delays its actor update to every second critic update.
    assert model._n_updates == 4
    assert any(not th.equal(a, b) for a, b in zip(before, model.actor.parameters(), strict=True))
