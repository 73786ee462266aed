import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common import base_class
from stable_baselines3.common.logger import configure

from sb3_rlad import OfflineReplayBuffer
from sb3_rlad.common.losses import weighted_mse
from sb3_rlad.common.update_monitor import DivergenceError
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.detectors import DeepSVDD, DetectorFileError
from sb3_rlad.rlad import detector_path
from sb3_rlad.rlad_sac import RLADSAC
from sb3_rlad.sac import OfflineSAC
from sb3_rlad.td3 import OfflineTD3

from helpers import DETECTOR_FIT, SMALL_SVDD, RecordingDetector, small_net


@pytest.fixture
def pendulum() -> OfflineReplayBuffer:
    make_pendulum_dataset(n_steps=2000, seed=0)
    return OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")


@pytest.fixture
def svdd(pendulum: OfflineReplayBuffer) -> DeepSVDD:
    return DeepSVDD(**SMALL_SVDD).fit(pendulum, seed=0, device="cpu", **DETECTOR_FIT)


def make_rlad(buffer: OfflineReplayBuffer, **kwargs: Any) -> RLADSAC:
    kwargs.setdefault("policy_kwargs", small_net())
    kwargs.setdefault("setting", "paper")
    return RLADSAC("MlpPolicy", dataset=buffer, batch_size=64, seed=0, device="cpu", **kwargs)


def sb3_sac_trained(buffer: OfflineReplayBuffer, n_steps: int, **kwargs: Any) -> SAC:
    model = SAC("MlpPolicy", "Pendulum-v1", batch_size=64, seed=0, device="cpu", policy_kwargs=small_net(), **kwargs)
    model.replay_buffer = buffer
    model.set_logger(configure(None, []))
    model.train(gradient_steps=n_steps, batch_size=64)
    return model


def parameters(model: SAC) -> list[th.Tensor]:
    return [tensor.clone() for tensor in model.policy.state_dict().values()]


@pytest.mark.parametrize("sac_kwargs", [{}, {"ent_coef": 0.1}])
def test_no_weighting_is_sb3_sac_exactly(pendulum: OfflineReplayBuffer, sac_kwargs: dict[str, Any]) -> None:
    model = make_rlad(pendulum, weight_fn="none", fused_optimizers=False, **sac_kwargs)
    model.learn(25)
    assert model.detector is None
    for ours, theirs in zip(parameters(model), parameters(sb3_sac_trained(pendulum, 25, **sac_kwargs)), strict=True):
        th.testing.assert_close(ours, theirs, rtol=0, atol=0)


def test_fused_optimizers_match_sb3_sac_to_float_rounding(pendulum: OfflineReplayBuffer) -> None:
    model = make_rlad(pendulum, weight_fn="none")
    assert all(group["fused"] for optimizer in model._optimizers() for group in optimizer.param_groups)
    model.learn(25)
    for ours, theirs in zip(parameters(model), parameters(sb3_sac_trained(pendulum, 25)), strict=True):
        th.testing.assert_close(ours, theirs)


def test_unit_weights_from_a_detector_are_sb3_sac(pendulum: OfflineReplayBuffer, svdd: DeepSVDD) -> None:
    model = make_rlad(pendulum, detector=svdd, weight_fn=th.ones_like, w_max=None)
    model.learn(25)
    for ours, theirs in zip(parameters(model), parameters(sb3_sac_trained(pendulum, 25)), strict=True):
        th.testing.assert_close(ours, theirs)


def test_zero_weights_freeze_critic_and_actor(pendulum: OfflineReplayBuffer, svdd: DeepSVDD) -> None:
    model = make_rlad(pendulum, detector=svdd, weight_fn=th.zeros_like, calibration="none", w_max=None, ent_coef=0.1)
    before = parameters(model)
    model.learn(10)
    # Zero weights mean zero gradients, and Adam does not move a parameter whose gradients were all zero.
    for name, old, new in zip(model.policy.state_dict(), before, parameters(model), strict=True):
        th.testing.assert_close(new, old, msg=name)


def test_weights_multiply_the_squared_error_once() -> None:
    prediction, target = th.tensor([[1.0], [3.0]]), th.tensor([[0.0], [0.0]])
    weights = th.tensor([[0.5], [0.0]])
    assert weighted_mse(prediction, target, weights).item() == pytest.approx((0.5 * 1.0 + 0.0 * 9.0) / 2)


@pytest.mark.parametrize("actor_weighting", ["next", "current"])
def test_actor_weighting_scores_the_right_pairs(pendulum: OfflineReplayBuffer, actor_weighting: str) -> None:
    detector = RecordingDetector(**SMALL_SVDD).fit(pendulum, seed=0, device="cpu", **DETECTOR_FIT)
    model = make_rlad(pendulum, detector=detector, actor_weighting=actor_weighting)
    model.learn(1)
    scored_obs = detector.scored[:, :3]
    # The last scoring of a step is of (s', a') for "next", of (s, a~) for "current".
    data_rows = pendulum.next_observations if actor_weighting == "next" else pendulum.observations
    matches = (scored_obs[:, None, :] == data_rows[None, :, :]).all(dim=2).any(dim=1)
    assert matches.all()


def test_detector_by_name_is_fitted_saved_and_loaded(pendulum: OfflineReplayBuffer, tmp_path: Path) -> None:
    model = make_rlad(pendulum, detector="deep_svdd", detector_kwargs=SMALL_SVDD, detector_fit_kwargs=DETECTOR_FIT)
    assert model.detector is None
    model.learn(5)
    assert isinstance(model.detector, DeepSVDD) and model.detector.is_fitted
    model.save(tmp_path / "model.zip")
    assert detector_path(tmp_path / "model.zip").name == "model.detector.pt"
    assert (tmp_path / "model.detector.pt").exists()
    with zipfile.ZipFile(tmp_path / "model.zip") as archive:
        data = json.loads(archive.read("data"))
    assert "detector" not in data and not any(key.startswith("_statistic") for key in data)

    loaded = RLADSAC.load(tmp_path / "model.zip", dataset=pendulum, device="cpu")
    assert loaded.detector is not None
    probe = pendulum.sample(32)
    th.testing.assert_close(loaded.detector.score(probe.observations, probe.actions),
                            model.detector.score(probe.observations, probe.actions))  # fmt: skip
    loaded.learn(5, reset_num_timesteps=False)
    assert loaded.num_timesteps == 10 and loaded._n_updates == 10

    (tmp_path / "model.detector.pt").unlink()
    with pytest.raises(FileNotFoundError, match=r"model.detector.pt of .* is missing: pass detector="):
        RLADSAC.load(tmp_path / "model.zip", device="cpu")
    explicit = RLADSAC.load(tmp_path / "model.zip", device="cpu", detector=model.detector)
    assert explicit.detector is not None


def test_a_save_interrupted_between_detector_and_zip_is_refused_at_load(
    pendulum: OfflineReplayBuffer, svdd: DeepSVDD, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    model = make_rlad(pendulum, detector=svdd)
    model.learn(2)
    path = tmp_path / "model.zip"
    model.save(path)
    first = (tmp_path / "model.detector.pt").read_bytes()
    model.save(path)
    assert (tmp_path / "model.detector.pt").read_bytes() == first  # an unchanged detector writes the same file
    refitted = DeepSVDD(**SMALL_SVDD).fit(pendulum, seed=1, device="cpu", **DETECTOR_FIT)
    model.set_detector(refitted)

    def interrupted(*_: Any, **__: Any) -> None:
        raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(base_class, "save_to_zip_file", interrupted)
        with pytest.raises(KeyboardInterrupt):
            model.save(path)
    assert (tmp_path / "model.detector.pt").read_bytes() != first  # the detector went first, the zip is the old one
    with pytest.raises(DetectorFileError, match=r"model.detector.pt is not the one .*model.zip was saved with"):
        RLADSAC.load(path, device="cpu")
    forced = RLADSAC.load(path, device="cpu", detector=tmp_path / "model.detector.pt")
    probe = pendulum.sample(16)
    assert forced.detector is not None
    th.testing.assert_close(forced.detector.score(probe.observations, probe.actions),
                            refitted.score(probe.observations, probe.actions))  # fmt: skip

    model.save(path)  # a completed save pairs them again
    assert RLADSAC.load(path, device="cpu").detector_file_sha256 == model.detector_file_sha256


def test_detector_of_another_dimension_is_refused(pendulum: OfflineReplayBuffer) -> None:
    rng = np.random.default_rng(0)
    wrong = DeepSVDD(**SMALL_SVDD).fit((rng.normal(size=(500, 5)), rng.normal(size=(500, 1))), seed=0, **DETECTOR_FIT)
    with pytest.raises(ValueError, match=r"dimension 6, but the model's spaces \(obs 3 \+ actions 1\) .* dimension 4"):
        make_rlad(pendulum, detector=wrong)


def test_divergence_guard_names_step_and_quantity(pendulum: OfflineReplayBuffer, svdd: DeepSVDD, tmp_path: Path) -> None:
    model = make_rlad(pendulum, detector=svdd, max_abs_q=1e-9, divergence_check_interval=3)
    with pytest.raises(DivergenceError, match="diverged at gradient step 1: a Q-value exceeds max_abs_q=1e-09"):
        model.learn(10)
    assert model._n_updates == 3

    nan_weights = make_rlad(
        pendulum, detector=svdd, weight_fn=lambda x: th.full_like(x, float("nan")), calibration="none", w_max=None
    )
    with pytest.raises(DivergenceError, match="step 1: critic_loss is not finite"):
        nan_weights.learn(200)
    with pytest.raises(DivergenceError):
        nan_weights.save(tmp_path / "diverged.zip")
    assert not (tmp_path / "diverged.zip").exists()


@pytest.mark.parametrize("algo", [OfflineSAC, OfflineTD3])
def test_learn_checks_divergence_when_it_returns(pendulum: OfflineReplayBuffer, algo: type) -> None:
    """A run shorter than the check interval still stops with a DivergenceError, not with NaN parameters."""
    model = algo("MlpPolicy", dataset=pendulum, batch_size=64, seed=0, device="cpu", policy_kwargs=small_net(),
                 max_abs_q=1e-9, divergence_check_interval=100)  # fmt: skip
    with pytest.raises(DivergenceError, match=f"{algo.__name__} diverged at gradient step 1"):
        model.learn(90)
    assert model._n_updates == 90


def test_update_statistics_are_logged(pendulum: OfflineReplayBuffer, svdd: DeepSVDD, tmp_path: Path) -> None:
    model = make_rlad(pendulum, detector=svdd)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(20, log_interval=10)
    rows = (tmp_path / "progress.csv").read_text().splitlines()
    header = rows[0].split(",")
    for key in ("rlad/weight_mean", "rlad/weight_min", "rlad/weight_p10", "rlad/weight_p90",
                "rlad/weight_frac_below_half", "rlad/score_mean", "train/mean_q", "train/critic_loss",
                "train/actor_loss", "train/ent_coef", "train/ent_coef_loss"):  # fmt: skip
        assert key in header, key
    values = dict(zip(header, rows[-1].split(","), strict=True))
    assert 0.0 < float(values["rlad/weight_min"]) <= float(values["rlad/weight_mean"]) <= 1.0
    assert float(values["rlad/weight_p10"]) <= float(values["rlad/weight_p90"])
