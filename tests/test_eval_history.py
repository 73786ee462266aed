from pathlib import Path

import numpy as np
import pytest

from sb3_rlad import OfflineReplayBuffer
from sb3_rlad.common.callbacks import OfflineEvalCallback
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.sac import OfflineSAC


def test_restored_history_is_kept_and_continued(tmp_path: Path) -> None:
    make_pendulum_dataset(n_steps=2000, seed=0)
    pendulum = OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")
    model = OfflineSAC("MlpPolicy", dataset=pendulum, batch_size=64, seed=0, device="cpu", policy_kwargs={"net_arch": [32]})
    first = OfflineEvalCallback(pendulum, eval_freq=10, n_eval_episodes=2, log_path=str(tmp_path), verbose=0)
    model.learn(30, callback=first)
    before = dict(np.load(tmp_path / "evaluations.npz"))

    # The run "crashed" after its checkpoint at step 20: the evaluation at 30 is to be redone.
    model.num_timesteps = 20
    second = OfflineEvalCallback(pendulum, eval_freq=10, n_eval_episodes=2, log_path=str(tmp_path), verbose=0)
    second.restore_evaluations(str(tmp_path / "evaluations.npz"), until=20)
    kept_means = before["results"][:2].mean(axis=1)
    assert second.last_mean_reward == pytest.approx(kept_means[-1])
    assert second.best_mean_reward == pytest.approx(kept_means.max())
    assert second.best_normalized_score == pytest.approx(before["normalized_scores"][:2].mean(axis=1)[kept_means.argmax()])
    second.n_calls = 20
    model.learn(10, callback=second, reset_num_timesteps=False)

    after = np.load(tmp_path / "evaluations.npz")
    np.testing.assert_array_equal(after["timesteps"], [10, 20, 30])
    for key in ("results", "ep_lengths", "normalized_scores"):
        np.testing.assert_array_equal(after[key][:2], before[key][:2])
        assert after[key].shape == before[key].shape
