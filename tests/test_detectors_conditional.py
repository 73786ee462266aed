"""The conditional detectors of the behaviour policy: the mixture density (ActionDensity), the VAE (SPOT) and RND (SAC-RND)."""

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from sklearn.metrics import roc_auc_score

from sb3_rlad.detectors import RND, VAE, ActionDensity, BaseDetector, TrainingConfig, load_detector, make_detector
from sb3_rlad.detectors.vae import SCORING_NOISE_SEED

OBS_DIM, ACTION_DIM = 3, 2
SMALL: dict[str, dict[str, Any]] = {
    "action_density": {"hidden_sizes": (32, 32), "n_components": 3},
    "vae": {"hidden_sizes": (32, 32), "n_samples": 4},
    "rnd": {"hidden_sizes": (32, 32), "embedding_dim": 8},
}
FIT_KWARGS: dict[str, Any] = {"epochs": 30, "batch_size": 128, "seed": 0, "device": "cpu"}
# The small predictor learns slowly at RND's default learning rate
FIT_OVERRIDES: dict[str, dict[str, Any]] = {"action_density": {}, "vae": {}, "rnd": {"epochs": 60, "lr": 1e-3}}


def conditional_pairs(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """States uniform in [-1, 1]^3 and actions ``sin(2 s W)`` plus a little noise, W fixed."""
    weights = np.random.default_rng(100).normal(size=(OBS_DIM, ACTION_DIM))
    rng = np.random.default_rng(seed)
    observations = rng.uniform(-1.0, 1.0, (n, OBS_DIM))
    actions = np.sin(2.0 * observations @ weights) + 0.05 * rng.normal(size=(n, ACTION_DIM))
    return observations.astype(np.float32), actions.astype(np.float32)


@pytest.fixture(scope="module")
def fitted() -> dict[str, BaseDetector]:
    data = conditional_pairs(3000, seed=0)
    return {
        name: make_detector(name, **kwargs).fit(data, **{**FIT_KWARGS, **FIT_OVERRIDES[name]})
        for name, kwargs in SMALL.items()
    }


@pytest.fixture(params=list(SMALL))
def detector(request: pytest.FixtureRequest, fitted: dict[str, BaseDetector]) -> BaseDetector:
    return fitted[request.param]


def test_registered_classes() -> None:
    assert type(make_detector("vae")) is VAE and type(make_detector("rnd")) is RND
    assert VAE.differentiable and RND.differentiable


def test_actions_wrong_for_their_state_score_higher(detector: BaseDetector) -> None:
    """Shuffled actions are typical on their own but not at their states."""
    observations, actions = conditional_pairs(500, seed=1)
    shuffled = np.random.default_rng(2).permutation(actions)
    scores = th.cat([detector.score(observations, actions), detector.score(observations, shuffled)]).numpy()
    assert roc_auc_score(np.r_[np.zeros(500), np.ones(500)], scores) > 0.85


def test_differentiable_score_gradient(detector: BaseDetector) -> None:
    """The autograd gradient matches finite differences, and the float32 path agrees with float64."""
    observations, actions = (th.as_tensor(array) for array in conditional_pairs(16, seed=3))
    float64 = copy.deepcopy(detector).double()

    def scores_of_actions(candidate: th.Tensor) -> th.Tensor:
        return float64._score(th.cat((observations.double(), candidate), dim=1))

    actions64 = actions.double().requires_grad_()
    assert th.autograd.gradcheck(scores_of_actions, (actions64,), eps=1e-6, atol=1e-5, rtol=1e-4)
    (expected,) = th.autograd.grad(scores_of_actions(actions64).sum(), actions64)
    actions32 = actions.clone().requires_grad_()
    scores = detector.differentiable_score(observations, actions32)
    assert scores.grad_fn is not None and th.allclose(scores.detach(), detector.score(observations, actions), atol=1e-6)
    (gradient,) = th.autograd.grad(scores.sum(), actions32)
    assert th.allclose(gradient.double(), expected, rtol=1e-3, atol=1e-4)


def test_a_step_against_the_gradient_lowers_the_score(detector: BaseDetector) -> None:
    observations, actions = (th.as_tensor(array) for array in conditional_pairs(200, seed=4))
    actions = actions[th.randperm(200, generator=th.Generator().manual_seed(0))].requires_grad_()
    scores = detector.differentiable_score(observations, actions)
    (gradient,) = th.autograd.grad(scores.sum(), actions)
    direction = gradient / gradient.norm(dim=1, keepdim=True).clamp_min(1e-12)
    small_step = detector.score(observations, actions.detach() - 1e-3 * direction)
    assert (small_step < scores.detach()).float().mean() > 0.98
    large_step = detector.score(observations, actions.detach() - 0.1 * direction)
    assert large_step.mean() < 0.95 * scores.detach().mean()


@pytest.mark.parametrize("observations_need_gradient", [False, True])
def test_action_density_state_network_stays_out_of_the_actions_gradient(
    fitted: dict[str, BaseDetector], observations_need_gradient: bool
) -> None:
    """An actor penalty differentiates with respect to the actions only: the mixture's state network, which does not
    see them, is then not part of the graph (its backward pass would cost as much as its forward for nothing)."""
    density = fitted["action_density"]
    assert isinstance(density, ActionDensity)
    outputs = []
    hook = density.network.register_forward_hook(lambda module, inputs, output: outputs.append(output))
    observations, actions = (th.as_tensor(array) for array in conditional_pairs(8, seed=6))
    try:
        density.requires_grad_(False)
        density.differentiable_score(observations.requires_grad_(observations_need_gradient), actions.requires_grad_())
    finally:
        hook.remove()
        density.requires_grad_(True)
    assert outputs[0].requires_grad is observations_need_gradient


def test_vae_score_is_the_negative_elbo_over_fixed_latent_draws(fitted: dict[str, BaseDetector]) -> None:
    vae = fitted["vae"]
    assert isinstance(vae, VAE) and vae.latent_size == 2 * ACTION_DIM
    observations, actions = conditional_pairs(64, seed=5)
    inputs = (th.as_tensor(np.concatenate([observations, actions], axis=1)) - vae.input_mean) / vae.input_std
    noise = th.randn(4, 2 * ACTION_DIM, generator=th.Generator().manual_seed(SCORING_NOISE_SEED))
    expected = []
    with th.no_grad():
        for row in inputs:
            mean, log_std = vae.encoder(row).chunk(2)
            log_std = log_std.clamp(-4.0, 15.0)
            latents = mean + log_std.exp() * noise
            decoded = vae.decoder(th.cat([row[:OBS_DIM].expand(4, OBS_DIM), latents], dim=1))
            kl = 0.5 * (mean.square() + (2 * log_std).exp() - 2 * log_std - 1).mean()
            expected.append((decoded - row[OBS_DIM:]).square().mean() + 0.5 * kl)
    assert th.allclose(vae.score(observations, actions), th.stack(expected), rtol=1e-4, atol=1e-5)


def test_vae_scores_are_deterministic(fitted: dict[str, BaseDetector], tmp_path: Path) -> None:
    vae = fitted["vae"]
    observations, actions = conditional_pairs(100, seed=6)
    rng_state = th.random.get_rng_state()
    first = vae.score(observations, actions)
    assert th.equal(first, vae.score(observations, actions))
    assert th.equal(rng_state, th.random.get_rng_state()), "scoring must not draw from the global RNG"
    assert th.allclose(first[:10], vae.score(observations[:10], actions[:10]), rtol=1e-5, atol=1e-6)
    assert not any("noise" in key for key in vae.state_dict())
    vae.save(tmp_path / "vae.pt")
    assert th.equal(load_detector(tmp_path / "vae.pt", device="cpu").score(observations, actions), first)


def test_vae_checks_its_hyperparameters() -> None:
    with pytest.raises(ValueError, match="latent_dim"):
        VAE(latent_dim=0)
    with pytest.raises(ValueError, match="n_samples"):
        VAE(n_samples=0)
    with pytest.raises(ValueError, match="beta_kl"):
        VAE(beta_kl=-1.0)


class SnapshotRND(RND):
    """Keeps a copy of its parameters as they were when training started."""

    def _train_standardized(self, train: th.Tensor, validation: th.Tensor, config: TrainingConfig) -> dict[str, Any]:
        self.initial = {name: parameter.detach().clone() for name, parameter in self.named_parameters()}
        return super()._train_standardized(train, validation, config)


def test_rnd_trains_the_predictor_and_leaves_the_target_alone() -> None:
    rnd = SnapshotRND(**SMALL["rnd"]).fit(conditional_pairs(1000, seed=7), **{**FIT_KWARGS, "epochs": 3})
    target_names = {f"target.{name}" for name, _ in rnd.target.named_parameters()}
    assert target_names and not any(parameter.requires_grad for parameter in rnd.target.parameters())
    for name, parameter in rnd.named_parameters():
        assert th.equal(parameter, rnd.initial[name]) == (name in target_names), name


def test_rnd_target_is_saved(fitted: dict[str, BaseDetector], tmp_path: Path) -> None:
    rnd = fitted["rnd"]
    assert isinstance(rnd, RND)
    rnd.save(tmp_path / "rnd.pt")
    loaded = load_detector(tmp_path / "rnd.pt", device="cpu")
    assert isinstance(loaded, RND)
    for (name, parameter), (_, loaded_parameter) in zip(
        rnd.target.named_parameters(), loaded.target.named_parameters(), strict=True
    ):
        assert th.equal(parameter, loaded_parameter) and not loaded_parameter.requires_grad, name


def test_rnd_score_is_the_squared_prediction_error(fitted: dict[str, BaseDetector]) -> None:
    rnd = fitted["rnd"]
    assert isinstance(rnd, RND)
    observations, actions = conditional_pairs(64, seed=9)
    inputs = (th.as_tensor(np.concatenate([observations, actions], axis=1)) - rnd.input_mean) / rnd.input_std
    standardized_obs, standardized_actions = inputs[:, :OBS_DIM], inputs[:, OBS_DIM:]
    with th.no_grad():
        error = rnd.predictor(standardized_actions, standardized_obs) - rnd.target(standardized_actions, standardized_obs)
    assert th.allclose(rnd.score(observations, actions), error.square().sum(dim=1), rtol=1e-4, atol=1e-6)


def test_rnd_checks_its_hyperparameters() -> None:
    with pytest.raises(ValueError, match="hidden layer"):
        RND(hidden_sizes=())
    with pytest.raises(ValueError, match="embedding_dim"):
        RND(embedding_dim=0)


@pytest.mark.parametrize("name", list(SMALL))
def test_atanh_actions_is_the_detector_on_atanh_of_the_actions(name: str) -> None:
    observations, actions = conditional_pairs(1000, seed=10)
    actions = np.tanh(actions)
    fit_kwargs = {**FIT_KWARGS, "epochs": 2}
    squashed = make_detector(name, **SMALL[name], atanh_actions=True).fit((observations, actions), **fit_kwargs)
    by_hand = make_detector(name, **SMALL[name]).fit((observations, np.arctanh(actions)), **fit_kwargs)
    test_obs, test_actions = conditional_pairs(100, seed=11)
    expected = by_hand.score(test_obs, test_actions)
    assert th.allclose(squashed.score(test_obs, np.tanh(test_actions)), expected, rtol=1e-4, atol=1e-5)


def test_pyod_detector_has_no_differentiable_score() -> None:
    knn_module = pytest.importorskip("pyod.models.knn", reason="the PyOD adapter needs the pyod extra")
    from sb3_rlad.detectors import PyODDetector

    assert PyODDetector.differentiable is False
    observations, actions = conditional_pairs(200, seed=12)
    detector = PyODDetector(knn_module.KNN(n_neighbors=5)).fit((observations, actions), device="cpu")
    with pytest.raises(TypeError, match="PyODDetector has no differentiable score"):
        detector.differentiable_score(th.as_tensor(observations), th.as_tensor(actions))


def test_residual_action_features_pass_the_gradient_to_the_actions() -> None:
    """With ``action_features="residual"`` the score depends on a through (a - mu(s)) / sigma(s): its gradient too."""
    detector = make_detector("deep_svdd", action_features="residual", hidden_sizes=(32,), rep_dim=4)
    detector.fit(conditional_pairs(2000, seed=0), epochs=10, batch_size=128, seed=0, device="cpu")
    observations, actions = (th.as_tensor(array) for array in conditional_pairs(200, seed=4))
    actions = actions[th.randperm(200, generator=th.Generator().manual_seed(0))].requires_grad_()
    scores = detector.differentiable_score(observations, actions)
    (gradient,) = th.autograd.grad(scores.sum(), actions)
    assert (gradient.norm(dim=1) > 0).all()
    direction = gradient / gradient.norm(dim=1, keepdim=True)
    assert (detector.score(observations, actions.detach() - 1e-3 * direction) < scores.detach()).float().mean() > 0.95
