"""LayerNormMlpPolicy: the TD3 and SAC hosts (and the RLAD classes on them) with ReBRAC's LayerNorm critics."""

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from stable_baselines3.common.policies import ContinuousCritic
from torch import nn

from sb3_rlad import RLADSAC, RLADTD3, OfflineSAC, OfflineTD3, ReBRAC
from sb3_rlad.common.offline import OfflineAlgorithm
from sb3_rlad.common.policies import LayerNormCritic

from helpers import Bandit, bandit_dataset, small_net

# Each host with its policy name of LayerNorm critics (ReBRAC's MlpPolicy has them)
HOSTS = [(OfflineSAC, "LayerNormMlpPolicy"), (OfflineTD3, "LayerNormMlpPolicy"), (RLADSAC, "LayerNormMlpPolicy"),
         (RLADTD3, "LayerNormMlpPolicy"), (ReBRAC, "MlpPolicy")]  # fmt: skip
QUICK: dict[str, Any] = {"batch_size": 64, "seed": 0, "device": "cpu"}


@pytest.mark.parametrize(("algorithm", "policy"), HOSTS, ids=[algorithm.__name__ for algorithm, _ in HOSTS])
def test_layer_norm_critics_train_save_and_load(algorithm: type[OfflineAlgorithm], policy: str, tmp_path: Path) -> None:
    model = algorithm(policy, Bandit(), dataset=bandit_dataset(noise=0.3, n=300), policy_kwargs=small_net(),
                      **QUICK)  # fmt: skip
    assert isinstance(model.critic, LayerNormCritic) and isinstance(model.critic_target, LayerNormCritic)
    kinds = [type(layer) for layer in model.critic.q_networks[0].children()]
    assert kinds == [nn.Linear, nn.ReLU, nn.LayerNorm, nn.Linear, nn.ReLU, nn.LayerNorm, nn.Linear]
    assert not any(isinstance(layer, nn.LayerNorm) for layer in model.actor.modules())
    model.learn(20)
    model.save(tmp_path / "model")
    loaded = algorithm.load(tmp_path / "model", device="cpu")
    assert isinstance(loaded.critic, LayerNormCritic)
    observations = np.random.default_rng(0).uniform(-1, 1, (16, 2)).astype(np.float32)
    np.testing.assert_array_equal(
        loaded.predict(observations, deterministic=True)[0], model.predict(observations, deterministic=True)[0]
    )


@pytest.mark.parametrize("algorithm", [OfflineSAC, OfflineTD3], ids=lambda algorithm: algorithm.__name__)
def test_without_layer_norm_the_critics_are_sb3s(algorithm: type[OfflineAlgorithm]) -> None:
    model = algorithm("LayerNormMlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.3, n=300),
                      policy_kwargs=small_net(critic_layer_norm=False), **QUICK)  # fmt: skip
    assert type(model.critic) is ContinuousCritic
