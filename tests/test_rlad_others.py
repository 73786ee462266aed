"""RLADTD3, RLADTQC and RLADCrossQ on their plain hosts: the RLAD weighting on SB3's TD3 and sb3-contrib's TQC and CrossQ."""

from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym
import pytest
import torch as th
from sb3_contrib import TQC, CrossQ
from stable_baselines3 import TD3
from stable_baselines3.common.logger import configure
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from sb3_rlad import RLADTD3, RLADTQC, OfflineCrossQ, OfflineReplayBuffer, OfflineTD3, OfflineTQC, RLADCrossQ
from sb3_rlad.common.offline import OfflineAlgorithm
from sb3_rlad.common.update_monitor import DivergenceError
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.detectors import DeepSVDD
from sb3_rlad.rlad import RLADMixin

from helpers import DETECTOR_FIT, SMALL_SVDD, RecordingDetector, StepCounter, small_net

N_STEPS = 12  # several delayed actor updates of TD3 (every 2) and CrossQ (every 3)


class Algorithm(NamedTuple):
    rlad: type[RLADMixin]
    offline: type[OfflineAlgorithm]
    host: type[OffPolicyAlgorithm]
    kwargs: dict[str, Any]


ALGORITHMS = {
    "td3": Algorithm(RLADTD3, OfflineTD3, TD3, {}),
    "tqc": Algorithm(RLADTQC, OfflineTQC, TQC, {"target_update_interval": 2}),
    "crossq": Algorithm(RLADCrossQ, OfflineCrossQ, CrossQ, {}),
}
NAMES = list(ALGORITHMS)


def algorithm_net(name: str) -> dict[str, Any]:
    """Tiny policy kwargs of an algorithm (TQC with few quantiles; CrossQ's batch renormalization past its warm-up)."""
    extra = {"tqc": {"n_quantiles": 5}, "crossq": {"renorm_warmup_steps": 2}}
    return small_net(**extra.get(name, {}))


@pytest.fixture(scope="module")
def pendulum(tmp_path_factory: pytest.TempPathFactory) -> OfflineReplayBuffer:
    """One dataset for the module, built in its own Minari root and held in memory."""
    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path_factory.mktemp("pendulum_dataset")))
        make_pendulum_dataset(n_steps=2000, seed=0)
        return OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")


@pytest.fixture(scope="module")
def svdd(pendulum: OfflineReplayBuffer) -> DeepSVDD:
    return DeepSVDD(**SMALL_SVDD).fit(pendulum, seed=0, device="cpu", **DETECTOR_FIT)


def make_rlad(name: str, buffer: OfflineReplayBuffer, **kwargs: Any) -> Any:
    algorithm = ALGORITHMS[name]
    kwargs.setdefault("setting", "paper")
    return algorithm.rlad("MlpPolicy", dataset=buffer, batch_size=64, seed=0, device="cpu",
                          policy_kwargs=algorithm_net(name), **algorithm.kwargs, **kwargs)  # fmt: skip


def host_trained(name: str, buffer: OfflineReplayBuffer, n_steps: int) -> OffPolicyAlgorithm:
    """The host algorithm's own ``train()`` on the same buffer from the same seed."""
    algorithm = ALGORITHMS[name]
    model = algorithm.host("MlpPolicy", "Pendulum-v1", batch_size=64, seed=0, device="cpu",
                           policy_kwargs=algorithm_net(name), **algorithm.kwargs)  # fmt: skip
    model.replay_buffer = buffer
    model.set_logger(configure(None, []))
    model.train(gradient_steps=n_steps, batch_size=64)
    return model


def state(model: OffPolicyAlgorithm) -> list[th.Tensor]:
    """Every parameter and buffer (batch-renorm statistics included) of the policy and its targets."""
    return [tensor.clone() for tensor in model.policy.state_dict().values()]


@pytest.mark.parametrize("name", NAMES)
def test_the_plain_offline_host_is_the_host_exactly(pendulum: OfflineReplayBuffer, name: str) -> None:
    algorithm = ALGORITHMS[name]
    assert not issubclass(algorithm.offline, RLADMixin) and issubclass(algorithm.rlad, algorithm.offline)
    model = algorithm.offline("MlpPolicy", dataset=pendulum, batch_size=64, seed=0, device="cpu",
                              policy_kwargs=algorithm_net(name), fused_optimizers=False, **algorithm.kwargs)  # fmt: skip
    model.learn(N_STEPS)
    assert model._n_updates == N_STEPS
    for ours, theirs in zip(state(model), state(host_trained(name, pendulum, N_STEPS)), strict=True):
        th.testing.assert_close(ours, theirs, rtol=0, atol=0)
    with pytest.raises(TypeError, match="weight_fn"):
        algorithm.offline("MlpPolicy", dataset=pendulum, device="cpu", weight_fn="none")


@pytest.mark.parametrize("name", NAMES)
def test_no_weighting_is_the_host_exactly(pendulum: OfflineReplayBuffer, name: str) -> None:
    model = make_rlad(name, pendulum, weight_fn="none", fused_optimizers=False)
    model.learn(N_STEPS)
    assert model.detector is None and model._n_updates == N_STEPS
    for ours, theirs in zip(state(model), state(host_trained(name, pendulum, N_STEPS)), strict=True):
        th.testing.assert_close(ours, theirs, rtol=0, atol=0)


@pytest.mark.parametrize("name", NAMES)
def test_unit_weights_from_a_detector_are_the_host(pendulum: OfflineReplayBuffer, svdd: DeepSVDD, name: str) -> None:
    model = make_rlad(name, pendulum, detector=svdd, weight_fn=th.ones_like, w_max=None)
    model.learn(N_STEPS)
    for ours, theirs in zip(state(model), state(host_trained(name, pendulum, N_STEPS)), strict=True):
        th.testing.assert_close(ours, theirs)


@pytest.mark.parametrize("name", NAMES)
def test_zero_weights_freeze_critic_and_actor(pendulum: OfflineReplayBuffer, svdd: DeepSVDD, name: str) -> None:
    model = make_rlad(name, pendulum, detector=svdd, weight_fn=th.zeros_like, calibration="none", w_max=None)
    before = {key: value.clone() for key, value in model.policy.named_parameters()}
    model.learn(N_STEPS)
    # Zero weights mean zero gradients, and Adam does not move a parameter whose gradients were all zero;
    # TD3's targets stay copies of the frozen networks. (CrossQ's batch-renorm statistics do move: buffers.)
    for key, value in model.policy.named_parameters():
        th.testing.assert_close(value, before[key], msg=key)


@pytest.mark.parametrize("name", NAMES)
def test_save_and_load_with_the_detector_file(
    pendulum: OfflineReplayBuffer, svdd: DeepSVDD, name: str, tmp_path: Path
) -> None:
    model = make_rlad(name, pendulum, detector=svdd)
    model.learn(N_STEPS)
    model.save(tmp_path / "model.zip")
    assert (tmp_path / "model.detector.pt").exists()

    loaded = ALGORITHMS[name].rlad.load(tmp_path / "model.zip", dataset=pendulum, device="cpu")
    assert type(loaded) is ALGORITHMS[name].rlad and loaded.detector is not None
    for ours, theirs in zip(state(loaded), state(model), strict=True):
        th.testing.assert_close(ours, theirs, rtol=0, atol=0)
    probe = pendulum.sample(32)
    th.testing.assert_close(loaded.detector.score(probe.observations, probe.actions),
                            svdd.score(probe.observations, probe.actions))  # fmt: skip
    loaded.learn(3, reset_num_timesteps=False)
    assert loaded.num_timesteps == N_STEPS + 3 and loaded._n_updates == N_STEPS + 3


@pytest.mark.parametrize("name", NAMES)
def test_learn_never_steps_the_training_env(pendulum: OfflineReplayBuffer, svdd: DeepSVDD, name: str) -> None:
    train_env = StepCounter(gym.make("Pendulum-v1"))
    model = make_rlad(name, pendulum, env=train_env, detector=svdd)
    model.learn(N_STEPS)
    assert train_env.n_steps == 0
    assert model.num_timesteps == N_STEPS


@pytest.mark.parametrize("name", NAMES)
def test_current_actor_weighting_scores_the_batch_states(pendulum: OfflineReplayBuffer, name: str) -> None:
    detector = RecordingDetector(**SMALL_SVDD).fit(pendulum, seed=0, device="cpu", **DETECTOR_FIT)
    model = make_rlad(name, pendulum, detector=detector, actor_weighting="current")
    # The last step of the run updates the actor (TD3 and CrossQ: a multiple of policy_delay), and its
    # last scoring is of (s, pi(s)) with s from the dataset's observations, not its next observations.
    model.learn(getattr(model, "policy_delay", 1))
    scored_obs = detector.scored[:, :3]
    matches = (scored_obs[:, None, :] == pendulum.observations[None, :, :]).all(dim=2).any(dim=1)
    assert matches.all()


def test_delayed_actor_loss_is_logged_over_its_own_updates(
    pendulum: OfflineReplayBuffer, svdd: DeepSVDD, tmp_path: Path
) -> None:
    model = make_rlad("td3", pendulum, detector=svdd)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(4, log_interval=4)
    header, values = (row.split(",") for row in (tmp_path / "progress.csv").read_text().splitlines()[:2])
    logged = dict(zip(header, values, strict=True))
    for key in ("train/critic_loss", "train/actor_loss", "train/mean_q", "rlad/weight_mean"):
        assert logged[key], key
    assert model.update_statistics() == {}

    # A loss that only delayed updates have is averaged over those updates.
    model.record_update({"critic_loss": th.tensor(1.0)}, th.ones(4, 2))
    model.record_update({"critic_loss": th.tensor(3.0), "actor_loss": th.tensor(-2.0)}, th.full((4, 2), 3.0))
    model.record_update({"critic_loss": th.tensor(5.0)}, th.ones(4, 2))
    assert model.update_statistics() == {"critic_loss": 3.0, "abs_q_max": 5 / 3, "mean_q": 5 / 3, "actor_loss": -2.0}

    # The sums are float64: 5,000 updates of a constant read back as the constant, not with float32's drift
    model._reset_update_statistics()
    for _ in range(5_000):
        model.record_update({"critic_loss": th.tensor(0.05)}, None)
    assert model.update_statistics()["critic_loss"] == pytest.approx(0.05, rel=1e-7)
    model.dump_logs()

    # A loss that only delayed updates have is named right when it is the one that diverges.
    finite, nan = th.tensor(1.0), th.tensor(float("nan"))
    model.record_update({"critic_loss": finite}, th.zeros(4, 2))
    model.record_update({"critic_loss": finite, "actor_loss": nan}, th.zeros(4, 2))
    with pytest.raises(DivergenceError, match="diverged at gradient step 4: actor_loss is not finite"):
        model.check_divergence()
