import stat
from importlib.metadata import PackageNotFoundError
from pathlib import Path
from typing import Any

import minari
import numpy as np
import pytest
import torch as th
from minari.data_collector import EpisodeBuffer
from sklearn.metrics import roc_auc_score

from sb3_rlad.detectors import (
    DAGMM,
    RND,
    VAE,
    ActionDensity,
    BaseDetector,
    DeepSVDD,
    DetectorFileError,
    load_detector,
    make_detector,
    register_detector,
)
from sb3_rlad.detectors.__main__ import main
from sb3_rlad.detectors.base import FILE_FORMAT, TrainingConfig, _EarlyStopping
from sb3_rlad.detectors.evaluation import detection_auroc
from sb3_rlad.detectors.registry import DETECTOR_REGISTRY
from sb3_rlad.rlad import score_weighting

from helpers import RecordingDetector, current_umask

OBS_DIM, ACTION_DIM = 7, 3
SMALL_SVDD: dict[str, Any] = {"hidden_sizes": (32,), "rep_dim": 8}
SMALL_DAGMM: dict[str, Any] = {"hidden_sizes": (16,), "estimation_hidden_sizes": (8,), "n_components": 2}
SMALL_DENSITY: dict[str, Any] = {"hidden_sizes": (32,), "n_components": 2}
SMALL_VAE: dict[str, Any] = {"hidden_sizes": (32,), "n_samples": 4}
SMALL_RND: dict[str, Any] = {"hidden_sizes": (32,), "embedding_dim": 8}
FIT_KWARGS: dict[str, Any] = {"epochs": 4, "batch_size": 128, "seed": 0, "device": "cpu"}


def gaussian_pairs(n: int, seed: int, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(observations, actions) split of a standard Gaussian blob in 10-D, times ``scale``."""
    points = scale * np.random.default_rng(seed).normal(size=(n, OBS_DIM + ACTION_DIM)).astype(np.float32)
    return points[:, :OBS_DIM], points[:, OBS_DIM:]


@pytest.fixture(scope="module")
def fitted() -> dict[str, BaseDetector]:
    data = gaussian_pairs(4000, seed=0)
    return {
        "deep_svdd": DeepSVDD(**SMALL_SVDD).fit(data, **FIT_KWARGS),
        "dagmm": DAGMM(**SMALL_DAGMM).fit(data, **FIT_KWARGS),
        "action_density": ActionDensity(**SMALL_DENSITY).fit(data, **FIT_KWARGS),
        "vae": VAE(**SMALL_VAE).fit(data, **FIT_KWARGS),
        "rnd": RND(**SMALL_RND).fit(data, **FIT_KWARGS),
        "deep_svdd_residual": DeepSVDD(**SMALL_SVDD, action_features="residual").fit(data, **FIT_KWARGS),
        "dagmm_residual": DAGMM(**SMALL_DAGMM, action_features="residual").fit(data, **FIT_KWARGS),
    }


@pytest.fixture(params=["deep_svdd", "dagmm", "action_density", "vae", "rnd", "deep_svdd_residual", "dagmm_residual"])
def detector(request: pytest.FixtureRequest, fitted: dict[str, BaseDetector]) -> BaseDetector:
    return fitted[request.param]


def test_far_points_score_above_near_points(detector: BaseDetector) -> None:
    near_scores = detector.score(*gaussian_pairs(500, seed=1, scale=0.5))
    far_scores = detector.score(*gaussian_pairs(500, seed=2, scale=4.0))
    labels = np.r_[np.zeros(500), np.ones(500)]
    assert roc_auc_score(labels, th.cat([near_scores, far_scores]).numpy()) > 0.95


def shuffled_action_auroc(detector: BaseDetector, epochs: int) -> float:
    """
    Fit on a = sin(3 s_0) + noise, where a shuffled action is typical on its own but not at its state;
    return the AUROC of held-out pairs against the same states with shuffled actions.
    """
    rng = np.random.default_rng(0)
    observations = rng.uniform(-1, 1, (4000, 2)).astype(np.float32)
    actions = (np.sin(3 * observations[:, :1]) + 0.05 * rng.normal(size=(4000, 1))).astype(np.float32)
    detector.fit((observations[:-500], actions[:-500]), epochs=epochs, batch_size=128, seed=0, device="cpu")
    assert detector.action_dim == 1
    test_obs, test_actions = observations[-500:], actions[-500:]
    shuffled = rng.permutation(test_actions)
    scores = th.cat([detector.score(test_obs, test_actions), detector.score(test_obs, shuffled)]).numpy()
    return float(roc_auc_score(np.r_[np.zeros(500), np.ones(500)], scores))


def test_action_density_flags_actions_wrong_for_their_state() -> None:
    assert shuffled_action_auroc(ActionDensity(**SMALL_DENSITY), epochs=40) > 0.9


@pytest.mark.parametrize("detector_class, kwargs", [(DeepSVDD, SMALL_SVDD), (DAGMM, SMALL_DAGMM)])
def test_residual_action_features_flag_actions_wrong_for_their_state(
    detector_class: type[BaseDetector], kwargs: dict[str, Any]
) -> None:
    raw = shuffled_action_auroc(detector_class(**kwargs), epochs=10)
    residual = shuffled_action_auroc(detector_class(**kwargs, action_features="residual"), epochs=10)
    assert residual > 0.9 and residual > raw + 0.1, (raw, residual)


def test_residual_scores_are_the_detector_on_the_residuals(fitted: dict[str, BaseDetector]) -> None:
    """Scoring composes the action model and the detector the way training did, with the same standardization."""
    svdd = fitted["deep_svdd_residual"]
    assert isinstance(svdd, DeepSVDD) and svdd.action_model is not None
    observations, actions = gaussian_pairs(256, seed=4)
    standardized = (th.as_tensor(np.concatenate([observations, actions], axis=1)) - svdd.input_mean) / svdd.input_std
    with th.no_grad():
        output = svdd.action_model(standardized[:, :OBS_DIM])
        mean, log_std = output[:, 1 : 1 + ACTION_DIM], output[:, 1 + ACTION_DIM :].clamp(-5.0, 2.0)
        residuals = (standardized[:, OBS_DIM:] - mean) / log_std.exp()
        embedding = svdd.encoder(th.cat([standardized[:, :OBS_DIM], residuals], dim=1))
    expected = (embedding - svdd.center).square().sum(dim=1)
    assert th.allclose(svdd.score(observations, actions), expected, rtol=1e-4, atol=1e-5)
    assert svdd.fit_metadata["action_model_losses"][-1] < svdd.fit_metadata["action_model_losses"][0]


def test_atanh_actions_is_the_detector_on_atanh_of_the_actions(tmp_path: Path) -> None:
    observations, gaussian_actions = gaussian_pairs(2000, seed=10)
    actions = np.tanh(2 * gaussian_actions)
    test_obs, test_actions = gaussian_pairs(300, seed=11)
    test_actions = np.tanh(2 * test_actions)
    squashed = DeepSVDD(**SMALL_SVDD, atanh_actions=True).fit((observations, actions), **FIT_KWARGS)
    by_hand = DeepSVDD(**SMALL_SVDD).fit((observations, np.arctanh(actions)), **FIT_KWARGS)
    expected = by_hand.score(test_obs, np.arctanh(test_actions))
    assert th.allclose(squashed.score(test_obs, test_actions), expected, rtol=1e-4, atol=1e-5)
    squashed.save(tmp_path / "squashed.pt")
    loaded = load_detector(tmp_path / "squashed.pt", device="cpu")
    assert loaded.get_params()["atanh_actions"] is True
    assert th.equal(loaded.score(test_obs, test_actions), squashed.score(test_obs, test_actions))
    at_the_bound = squashed.score(test_obs, np.sign(test_actions))
    assert th.isfinite(at_the_bound).all() and (at_the_bound > squashed.score(test_obs, test_actions)).float().mean() > 0.9


def test_atanh_actions_refuses_actions_outside_the_unit_box() -> None:
    observations, actions = gaussian_pairs(100, seed=12)
    actions = np.clip(actions, -1, 1)
    actions[7, 2] = 1.5
    with pytest.raises(ValueError, match=r"\[-1, 1\].*action column 2 reaches 1.5"):
        DAGMM(**SMALL_DAGMM, atanh_actions=True).fit((observations, actions), **FIT_KWARGS)


def test_action_features_are_checked() -> None:
    with pytest.raises(ValueError, match="action_features must be 'raw' or 'residual', got 'conditional'"):
        DeepSVDD(action_features="conditional")  # type: ignore[arg-type]


def test_auroc_anomalies_follow_the_bounds_of_the_given_actions() -> None:
    """Buffers hold actions rescaled to [-1, 1]: by default the anomalies stay inside them (the last scored: noisy)."""
    detector = RecordingDetector(**SMALL_SVDD).fit(gaussian_pairs(500, seed=0), epochs=1, device="cpu")
    observations, actions = gaussian_pairs(200, seed=1)
    detection_auroc(detector, observations, np.clip(actions, -1, 1))
    random_actions = detector.scored[:, OBS_DIM:]
    assert random_actions.abs().max() <= 1 and random_actions.abs().max() > 0.9
    detection_auroc(detector, observations, 2 * np.clip(actions, -1, 1), action_low=-2.0, action_high=2.0)
    assert detector.scored[:, OBS_DIM:].abs().max() > 1.5


def test_score_output(detector: BaseDetector) -> None:
    observations, actions = gaussian_pairs(64, seed=3)
    scores = detector.score(th.as_tensor(observations), th.as_tensor(actions))
    assert scores.shape == (64,) and scores.dtype == th.float32 and scores.device == detector.device
    assert not scores.requires_grad
    assert th.equal(scores, detector.score(observations, actions)), "numpy and torch inputs must score alike"
    non_contiguous = th.as_tensor(np.concatenate([actions, observations], axis=1))[:, ACTION_DIM:]
    assert th.allclose(scores, detector.score(non_contiguous, th.as_tensor(actions)))


def test_deep_svdd_folded_scoring_matches_the_network(fitted: dict[str, BaseDetector]) -> None:
    svdd = fitted["deep_svdd"]
    assert isinstance(svdd, DeepSVDD)
    observations, actions = gaussian_pairs(256, seed=4)
    inputs = th.as_tensor(np.concatenate([observations, actions], axis=1))
    with th.no_grad():
        embedding = svdd.encoder((inputs - svdd.input_mean) / svdd.input_std)
    expected = (embedding - svdd.center).square().sum(dim=1)
    assert th.allclose(svdd.score(observations, actions), expected, rtol=1e-4, atol=1e-6)


def test_deep_svdd_architecture_and_center(fitted: dict[str, BaseDetector]) -> None:
    svdd = fitted["deep_svdd"]
    assert isinstance(svdd, DeepSVDD)
    for module in svdd.encoder.modules():
        assert getattr(module, "bias", None) is None
        assert not getattr(module, "affine", False)
    assert (svdd.center.abs() >= 0.1).all()


def test_deep_svdd_center_fix() -> None:
    svdd = DeepSVDD(hidden_sizes=(), rep_dim=4, pretrain=False)
    svdd._build(2)
    with th.no_grad():
        next(svdd.encoder.parameters()).copy_(th.tensor([[1.0, 0.0], [0.0, 1.0], [0.02, 0.0], [0.0, -0.02]]))
    svdd._init_center(th.tensor([[1.0, 1.0], [3.0, 1.0]]))
    assert th.allclose(svdd.center, th.tensor([2.0, 1.0, 0.1, -0.1]))


def test_soft_boundary_objective() -> None:
    data = gaussian_pairs(1000, seed=5)
    svdd = DeepSVDD(**SMALL_SVDD, objective="soft-boundary", nu=0.2).fit(data, **FIT_KWARGS)
    assert svdd.radius.item() > 0
    assert th.isfinite(svdd.score(*data)).all()


def test_seeded_fit_is_reproducible_and_leaves_the_global_rng_alone() -> None:
    data = gaussian_pairs(600, seed=6)
    state = th.random.get_rng_state()
    first = DeepSVDD(**SMALL_SVDD).fit(data, **FIT_KWARGS)
    assert th.equal(state, th.random.get_rng_state())
    second = DeepSVDD(**SMALL_SVDD).fit(data, **FIT_KWARGS)
    assert th.equal(first.score(*data), second.score(*data))


@pytest.mark.parametrize(
    "degenerate",
    ["constant_column", "duplicated_rows", "identical_rows", "zero_vectors"],
)
def test_dagmm_finite_on_degenerate_inputs(degenerate: str) -> None:
    observations, actions = gaussian_pairs(512, seed=7)
    if degenerate == "constant_column":
        observations[:, 2] = 3.0
    elif degenerate == "duplicated_rows":
        observations, actions = np.tile(observations[:8], (64, 1)), np.tile(actions[:8], (64, 1))
    elif degenerate == "identical_rows":
        observations, actions = np.tile(observations[:1], (512, 1)), np.tile(actions[:1], (512, 1))
    else:
        observations[:100], actions[:100] = 0.0, 0.0
    dagmm = DAGMM(**SMALL_DAGMM).fit((observations, actions), epochs=2, batch_size=64, seed=0, device="cpu")
    zero = np.zeros((1, OBS_DIM), np.float32), np.zeros((1, ACTION_DIM), np.float32)
    assert th.isfinite(dagmm.score(observations, actions)).all()
    assert th.isfinite(dagmm.score(*zero)).all()
    assert all(np.isfinite(value) for value in dagmm.calibration_stats.values())


def test_dagmm_mixture_is_refit_on_the_whole_training_set(fitted: dict[str, BaseDetector]) -> None:
    dagmm = fitted["dagmm"]
    assert isinstance(dagmm, DAGMM)
    weights = dagmm.mixture_weights
    assert weights.sum().item() == pytest.approx(1.0, abs=1e-5)
    means, covariances = dagmm.mixture_means.clone(), dagmm.mixture_covariances.clone()
    standardized = (
        th.cat([th.as_tensor(a) for a in gaussian_pairs(4000, seed=0)], dim=1) - dagmm.input_mean
    ) / dagmm.input_std
    dagmm._refit_mixture(standardized)
    assert th.allclose(dagmm.mixture_means, means, atol=1e-5)
    assert th.allclose(dagmm.mixture_covariances, covariances, atol=1e-5)


def test_calibration_gives_the_training_median_weight_one(detector: BaseDetector) -> None:
    training_scores = detector.score(*gaussian_pairs(4000, seed=0))
    weighting = score_weighting(detector)
    assert weighting(training_scores.median()[None]).item() == pytest.approx(1.0, abs=1e-3)
    weights = weighting(training_scores)
    assert (weights <= 1.0).all()
    assert (weights == 1.0).float().mean().item() == pytest.approx(0.5, abs=0.01)


def test_score_refuses_wrong_shapes(detector: BaseDetector) -> None:
    observations, actions = gaussian_pairs(8, seed=8)
    with pytest.raises(ValueError, match="dimension 10, got 6 \\+ 3 = 9"):
        detector.score(observations[:, :6], actions)
    with pytest.raises(ValueError, match="shape"):
        detector.score(observations, actions[:4])


def test_unfitted_detector_refuses_to_score() -> None:
    with pytest.raises(RuntimeError, match="not fitted"):
        DeepSVDD().score(*gaussian_pairs(4, seed=9))


@pytest.mark.parametrize(
    ("name", "kwargs", "message"),
    [
        ("deep_svdd", {"rep_dim": 0}, "rep_dim must be a whole number >= 1, got 0"),
        ("deep_svdd", {"hidden_sizes": (64, 0)}, r"hidden_sizes must hold whole numbers >= 1 \(layer widths\), got \(64, 0\)"),
        ("dagmm", {"latent_dim": 1.5}, "latent_dim must be a whole number >= 1, got 1.5"),
        ("dagmm", {"estimation_hidden_sizes": (-4,)}, "estimation_hidden_sizes must hold whole numbers >= 1"),
        ("action_density", {"n_components": 0}, "n_components must be a whole number >= 1, got 0"),
        ("vae", {"latent_dim": 0}, "latent_dim must be a whole number >= 1, got 0"),
        ("rnd", {"embedding_dim": True}, "embedding_dim must be a whole number >= 1, got True"),
    ],
)
def test_a_detector_without_a_layer_to_learn_with_is_refused(name: str, kwargs: dict[str, Any], message: str) -> None:
    """A zero-width layer used to make a network that fits and scores a constant, without a word."""
    with pytest.raises(ValueError, match=rf"detector '{name}': {message}"):
        make_detector(name, **kwargs)


@pytest.mark.parametrize("fraction", [-0.1, 1.0, float("nan"), "0.1"])
def test_a_validation_fraction_outside_zero_to_one_is_refused(fraction: object) -> None:
    with pytest.raises(ValueError, match=r"detector 'action_density': validation_fraction must be in \[0, 1\), got "):
        make_detector("action_density", validation_fraction=fraction)


@pytest.mark.parametrize("nu", [0.0, 1.5, float("nan"), "0.1"])
def test_deep_svdd_refuses_a_nu_outside_its_range(nu: object) -> None:
    """A string used to escape as a TypeError from the comparison."""
    with pytest.raises(ValueError, match=r"detector 'deep_svdd': nu must be in \(0, 1\], got "):
        make_detector("deep_svdd", objective="soft-boundary", nu=nu)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"epochs": 0}, "epochs must be a whole number >= 1, got 0"),
        ({"batch_size": 0}, "batch_size must be a whole number >= 1, got 0"),  # it used to mean the default
        ({"lr": -1e-3}, "lr must be a number > 0"),
    ],
)
def test_fit_refuses_settings_that_cannot_train_before_it_reads_the_data(kwargs: dict[str, Any], message: str) -> None:
    detector = ActionDensity()
    with pytest.raises(ValueError, match=message):
        detector.fit(None, **kwargs)  # type: ignore[arg-type]  # the data is never read
    assert not detector.calibration_stats


def test_fit_refuses_non_finite_data() -> None:
    observations, actions = gaussian_pairs(16, seed=10)
    observations[3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        DAGMM().fit((observations, actions))


def test_early_stopping_restores_the_best_epoch() -> None:
    module = th.nn.Linear(1, 1, bias=False)
    stopping = _EarlyStopping(module, patience=2)
    stops = []
    for epoch, loss in enumerate([3.0, 2.0, 1.0, 1.5, 1.2]):
        with th.no_grad():
            module.weight.fill_(epoch)
        stops.append(stopping.should_stop(loss))
    assert stops == [False, False, False, False, True]
    stopping.restore_best()
    assert module.weight.item() == 2.0


def test_default_epochs_follow_the_gradient_step_budget() -> None:
    svdd = DeepSVDD()
    assert svdd._default_epochs(1_000_000, 1024) == 6
    assert svdd._default_epochs(100, 1024) == svdd.max_default_epochs


def test_save_load_round_trip(detector: BaseDetector, tmp_path: Path) -> None:
    path = tmp_path / "detector.pt"
    detector.save(path)
    loaded = load_detector(path, device="cpu", input_dim=OBS_DIM + ACTION_DIM)
    assert type(loaded) is type(detector)
    assert loaded.get_params() == detector.get_params()
    assert loaded.calibration_stats == detector.calibration_stats
    data = gaussian_pairs(300, seed=11)
    assert th.equal(loaded.score(*data), detector.score(*data))
    assert [file.name for file in tmp_path.iterdir()] == ["detector.pt"], "the atomic write left its temporary file"
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~current_umask()  # as a plain open(path, "w") gives


def test_file_is_readable_with_weights_only(detector: BaseDetector, tmp_path: Path) -> None:
    path = tmp_path / "detector.pt"
    detector.save(path)
    checkpoint = th.load(path, weights_only=True)
    assert checkpoint["format"] == FILE_FORMAT
    assert checkpoint["class_name"] == type(detector).__name__
    assert checkpoint["input_dim"] == OBS_DIM + ACTION_DIM
    assert set(checkpoint["calibration"]) >= {"median", "spread"}
    assert set(checkpoint["input_stats"]) == {"mean", "std"}
    assert checkpoint["fit_metadata"]["seed"] == 0


def test_wrong_input_dim_is_refused(detector: BaseDetector, tmp_path: Path) -> None:
    path = tmp_path / "detector.pt"
    detector.save(path)
    with pytest.raises(ValueError, match=r"dimension 10.*dimension 12"):
        load_detector(path, device="cpu", input_dim=12)


class _Opaque:
    """Not a tensor or primitive: a weights-only load must refuse it."""


@pytest.mark.parametrize(
    "tamper, message",
    [
        (lambda checkpoint: {**checkpoint, "format_version": 99}, "format version 99"),
        (lambda checkpoint: {**checkpoint, "format": "something-else"}, "no format tag"),
        (lambda checkpoint: {**checkpoint, "input_dim": 12}, "input mean must be a finite tensor of shape \\(12,\\)"),
        (lambda checkpoint: {**checkpoint, "action_dim": 10}, "action dimension 10 does not fit input dimension 10"),
        (lambda checkpoint: {**checkpoint, "detector": "unknown"}, "not registered"),
        (lambda checkpoint: {**checkpoint, "class_name": "Other"}, "holds a Other"),
        (lambda checkpoint: {**checkpoint, "calibration": {}}, "calibration"),
        (
            lambda checkpoint: {**checkpoint, "calibration": {**checkpoint["calibration"], "spread": 0.0}},
            "spread 0.0 must be finite and the spread positive",
        ),
        (lambda checkpoint: {key: value for key, value in checkpoint.items() if key != "state_dict"}, "state_dict"),
        (lambda checkpoint: {**checkpoint, "kwargs": {**checkpoint["kwargs"], "n_layers": 3}}, "hyperparameters"),
        (lambda checkpoint: {**checkpoint, "extra": _Opaque()}, "not a readable sb3-rlad detector file"),
    ],
)
def test_tampered_files_give_clear_errors(detector: BaseDetector, tmp_path: Path, tamper: Any, message: str) -> None:
    path = tmp_path / "detector.pt"
    detector.save(path)
    th.save(tamper(th.load(path, weights_only=True)), path)
    with pytest.raises(DetectorFileError, match=message):
        load_detector(path, device="cpu")


def test_tampered_state_dict_gives_a_clear_error(detector: BaseDetector, tmp_path: Path) -> None:
    path = tmp_path / "detector.pt"
    detector.save(path)
    checkpoint = th.load(path, weights_only=True)
    name = next(iter(checkpoint["state_dict"]))
    checkpoint["state_dict"][name] = th.zeros(3, 3)
    th.save(checkpoint, path)
    with pytest.raises(DetectorFileError, match="does not match"):
        load_detector(path, device="cpu")


def test_corrupt_bytes_give_a_clear_error(detector: BaseDetector, tmp_path: Path) -> None:
    path = tmp_path / "detector.pt"
    detector.save(path)
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(DetectorFileError, match="not a readable"):
        load_detector(path, device="cpu")


class CentroidDistance(BaseDetector):
    """A user detector: squared distance of standardized inputs to their training mean."""

    def __init__(self, power: float = 2.0, validation_fraction: float = 0.0, patience: int = 1, weight_decay: float = 0.0):
        super().__init__(validation_fraction=validation_fraction, patience=patience, weight_decay=weight_decay)
        self.power = power

    def _build(self, input_dim: int) -> None:
        self.offset = th.nn.Parameter(th.zeros(input_dim))

    def _train_standardized(self, train: th.Tensor, validation: th.Tensor, config: TrainingConfig) -> dict[str, Any]:
        def loss(x: th.Tensor) -> th.Tensor:
            return (x - self.offset).square().mean()

        return {"losses": self._run_phase(loss, [self.offset], train, validation, config, "centroid")}

    def _score(self, inputs: th.Tensor) -> th.Tensor:
        return ((inputs - self.input_mean) / self.input_std - self.offset).abs().pow(self.power).sum(dim=1)


def test_registry_with_a_user_detector(tmp_path: Path) -> None:
    register_detector("centroid", CentroidDistance)
    try:
        detector = make_detector("centroid", power=1.0).fit(gaussian_pairs(500, seed=12), epochs=2, lr=0.1, device="cpu")
        path = tmp_path / "centroid.pt"
        detector.save(path)
        loaded = load_detector(path, device="cpu")
        assert isinstance(loaded, CentroidDistance) and loaded.power == 1.0
        data = gaussian_pairs(50, seed=13)
        assert th.equal(loaded.score(*data), detector.score(*data))
        with pytest.raises(ValueError, match="already registered"):
            register_detector("centroid", DeepSVDD)
        redefined = type("CentroidDistance", (CentroidDistance,), {"__module__": CentroidDistance.__module__})
        redefined.__qualname__ = CentroidDistance.__qualname__
        register_detector("centroid", redefined)  # the same class defined again, as a re-run notebook cell does
        assert make_detector("centroid").__class__ is redefined
    finally:
        DETECTOR_REGISTRY.pop("centroid")
    with pytest.raises(ValueError, match="Unknown detector 'centroid'"):
        make_detector("centroid")
    with pytest.raises(TypeError, match="subclass BaseDetector"):
        register_detector("not_a_detector", dict)  # type: ignore[arg-type]


def test_an_unknown_detector_hyperparameter_is_named_with_those_it_takes() -> None:
    message = r"Unknown hyperparameters \['hidden'\] of detector 'action_density'; it takes \['atanh_actions', 'hidden_sizes'"
    with pytest.raises(ValueError, match=message):
        make_detector("action_density", hidden=[16], n_components=2)
    assert make_detector("action_density", hidden_sizes=[16], n_components=2).n_components == 2


def write_policy_dataset(dataset_id: str, seed: int, n_episodes: int = 6, length: int = 100) -> None:
    """Pendulum-shaped episodes whose action is a fixed function of the observation plus a little noise."""
    rng = np.random.default_rng(seed)
    episodes = []
    for episode_id in range(n_episodes):
        observations = rng.uniform(-1.0, 1.0, size=(length + 1, 3))
        actions = np.clip(2.0 * np.tanh(observations[:-1] @ [1.0, -1.0, 0.5]) + rng.normal(0, 0.05, length), -2, 2)
        truncations = np.zeros(length, dtype=bool)
        truncations[-1] = True
        episodes.append(
            EpisodeBuffer(
                id=episode_id,
                observations=observations,
                actions=actions.astype(np.float32).reshape(length, 1),
                rewards=list(np.zeros(length)),
                terminations=list(np.zeros(length, dtype=bool)),
                truncations=list(truncations),
            )
        )
    minari.create_dataset_from_buffers(dataset_id, episodes, env="Pendulum-v1", algorithm_name="hand-made")


def test_cli_fit_and_evaluate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_policy_dataset("test/pendulum/policy-v0", seed=0)
    write_policy_dataset("test/pendulum/other-v0", seed=1)
    path = str(tmp_path / "svdd.pt")
    fit_args = ["fit", "--dataset", "test/pendulum/policy-v0", "--detector", "deep_svdd", "-o", path, "--epochs", "3"]
    params = ["--param", "hidden_sizes:(16,)", "rep_dim:4", "action_features:residual"]
    assert main([*fit_args, "--batch-size", "64", *params]) == 0
    loaded = load_detector(path, device="cpu")
    assert loaded.get_params()["rep_dim"] == 4 and loaded.get_params()["action_features"] == "residual"
    assert loaded.action_model is not None and len(loaded.fit_metadata["action_model_losses"]) == 3
    assert loaded.fit_metadata["holdout_start"] == 540
    evaluate_args = ["evaluate", "--detector", path, "--dataset", "test/pendulum/policy-v0"]
    assert main([*evaluate_args, "--other-dataset", "test/pendulum/other-v0"]) == 0
    output = capsys.readouterr().out
    assert "the 60 held-out pairs of test/pendulum/policy-v0" in output
    lines = {line[:48].strip(): float(line[48:]) for line in output.splitlines() if line[:3] in ("(a)", "(b)", "(c)")}
    assert set(lines) == {
        "(a) uniform random actions",
        "(b) actions + N(0, 0.3^2) noise",
        "(c) pairs of test/pendulum/other-v0",
    }
    assert all(0.0 <= auroc <= 1.0 for auroc in lines.values())


def test_cli_reports_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_policy_dataset("test/pendulum/policy-v0", seed=0)
    missing = str(tmp_path / "missing.pt")
    assert main(["evaluate", "--detector", missing, "--dataset", "test/pendulum/policy-v0"]) == 2
    assert "missing.pt" in capsys.readouterr().err
    bad_param = ["fit", "--dataset", "test/pendulum/policy-v0", "--detector", "dagmm", "-o", missing, "--param", "rank"]
    with pytest.raises(SystemExit) as exit_info:
        main(bad_param)
    assert exit_info.value.code == 2
    assert "--param Expected key:value, got 'rank'" in capsys.readouterr().err


def test_pyod_adapter_scores_saves_nothing_and_wraps_prefitted_models(tmp_path: Path) -> None:
    knn_module = pytest.importorskip("pyod.models.knn", reason="the PyOD adapter needs the pyod extra")
    from sb3_rlad.detectors import PyODDetector

    data = gaussian_pairs(1000, seed=14)
    near, far = gaussian_pairs(200, seed=15, scale=0.5), gaussian_pairs(200, seed=16, scale=4.0)
    detector = make_detector("pyod", estimator=knn_module.KNN(n_neighbors=5)).fit(data, seed=0, device="cpu")
    assert isinstance(detector, PyODDetector)
    near_scores, far_scores = detector.score(*near), detector.score(*far)
    assert near_scores.dtype == th.float32 and near_scores.shape == (200,)
    assert roc_auc_score(np.r_[np.zeros(200), np.ones(200)], th.cat([near_scores, far_scores]).numpy()) > 0.95
    weights = score_weighting(detector)(near_scores)
    assert bool(((weights >= 0) & (weights <= 1)).all())
    with pytest.raises(NotImplementedError, match="weights_only"):
        detector.save(tmp_path / "pyod.pt")
    assert not (tmp_path / "pyod.pt").exists()
    # An estimator already fitted on raw concatenated pairs is used as it is
    raw_model = knn_module.KNN(n_neighbors=5).fit(np.concatenate(data, axis=1))
    wrapped = PyODDetector(raw_model, prefitted=True).fit(data, device="cpu")
    expected = raw_model.decision_function(np.concatenate(far, axis=1).astype(np.float64))
    np.testing.assert_allclose(wrapped.score(*far).numpy(), expected, rtol=1e-5)
    with pytest.raises(TypeError, match="decision_function"):
        PyODDetector(object())


def _missing_package(name: str) -> str:
    raise PackageNotFoundError(name)


@pytest.mark.parametrize("installed_version", [lambda name: "3.6.2", _missing_package])
def test_pyod_adapter_refuses_old_or_missing_pyod(monkeypatch: pytest.MonkeyPatch, installed_version: Any) -> None:
    from sb3_rlad.detectors import pyod_adapter

    monkeypatch.setattr(pyod_adapter, "version", installed_version)
    with pytest.raises(ImportError, match=r"PyOD >= 3\.6\.3"):
        pyod_adapter.PyODDetector(object())


def test_deep_svdd_one_class_phase_follows_its_step_budget() -> None:
    svdd = DeepSVDD(hidden_sizes=(16,), rep_dim=4, one_class_steps=25, validation_fraction=0.0)
    svdd.fit(gaussian_pairs(1000, seed=17), batch_size=100, seed=0, device="cpu")
    assert len(svdd.fit_metadata["losses"]) == 3, "25 steps of 10 per epoch round up to 3 epochs"
    assert len(svdd.fit_metadata["pretrain_losses"]) == svdd._default_epochs(1000, 100)
