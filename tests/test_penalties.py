"""The detector's score as an actor penalty and a target penalty, on every RLAD host."""

from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from sb3_rlad import OfflineReplayBuffer
from sb3_rlad.common import fast_step
from sb3_rlad.detectors import ActionDensity, BaseDetector
from sb3_rlad.rlad_bear import RLADBEAR
from sb3_rlad.rlad_cql import RLADCQL
from sb3_rlad.rlad_crossq import RLADCrossQ
from sb3_rlad.rlad_sac import RLADSAC
from sb3_rlad.rlad_td3 import RLADTD3
from sb3_rlad.rlad_tqc import RLADTQC

from helpers import BEHAVIOUR, BEST, Bandit, bandit_dataset, make, policy_error

HOSTS = [RLADSAC, RLADTD3, RLADTQC, RLADCrossQ, RLADBEAR, RLADCQL]
SMALL_DENSITY: dict[str, Any] = {"hidden_sizes": (32,), "n_components": 2}


@pytest.fixture(scope="module")
def dataset() -> OfflineReplayBuffer:
    return bandit_dataset(noise=0.1, n=2000, terminal=False)


@pytest.fixture(scope="module")
def density(dataset: OfflineReplayBuffer) -> ActionDensity:
    return ActionDensity(**SMALL_DENSITY).fit(dataset, epochs=3, batch_size=256, seed=0, device="cpu")


def host_kwargs(host: type) -> dict[str, Any]:
    """Settings that keep each host small (BEAR's VAE and warm-up, CQL's sampled actions)."""
    if host is RLADBEAR:
        return {"warmup_steps": 0, "n_target_samples": 2, "n_mmd_samples": 2}
    if host is RLADCQL:
        return {"cql_n_actions": 2}
    return {}


def parameters_after(model: Any, n_steps: int) -> dict[str, th.Tensor]:
    th.manual_seed(1)
    model.learn(n_steps)
    return {name: value.clone() for name, value in model.policy.state_dict().items()}


def batch(dataset: OfflineReplayBuffer, n: int = 64) -> ReplayBufferSamples:
    th.manual_seed(3)
    return dataset.sample(n)


@pytest.mark.parametrize("host", HOSTS)
def test_zero_penalties_are_the_paper_update_bit_for_bit(host: type, dataset: OfflineReplayBuffer, density: Any) -> None:
    default = make(host, dataset, detector=density, **host_kwargs(host))
    zero = make(host, dataset, detector=density, actor_penalty=0.0, target_penalty=0.0, **host_kwargs(host))
    ours, theirs = parameters_after(zero, 6), parameters_after(default, 6)
    assert all(th.equal(value, theirs[name]) for name, value in ours.items())


@pytest.mark.parametrize("host", HOSTS)
@pytest.mark.parametrize("penalty", [{"actor_penalty": 1.0}, {"target_penalty": 1.0}])
def test_each_penalty_changes_the_update_and_is_logged(
    host: type, penalty: dict[str, float], dataset: OfflineReplayBuffer, density: Any
) -> None:
    """Without loss weights (weight_fn="none") the detector is used by the penalty alone."""
    settings: dict[str, Any] = {**penalty, **host_kwargs(host)}
    plain = make(host, dataset, weight_fn="none", **host_kwargs(host))
    penalized = make(host, dataset, detector=density, weight_fn="none", **settings)
    assert penalized.uses_detector and not penalized.weights_losses
    ours, theirs = parameters_after(penalized, 6), parameters_after(plain, 6)
    assert any(not th.equal(value, theirs[name]) for name, value in ours.items())
    logged = set(penalized.update_statistics())
    assert ("rlad/penalty_actor_z" in logged) == ("actor_penalty" in penalty)
    assert ("rlad/penalty_target" in logged) == ("target_penalty" in penalty)
    assert "rlad/weight_mean" not in logged


def reference_actor_loss(model: RLADSAC, data: ReplayBufferSamples, actions: th.Tensor, log_prob: th.Tensor) -> th.Tensor:
    """SAC's objective over its batch mean |Q|, plus lambda times the mean standardized score, written out."""
    detector = model.detector
    assert detector is not None and model.log_ent_coef is not None
    q_values = th.min(th.cat(model.critic(data.observations, actions), dim=1), dim=1, keepdim=True).values
    ent_coef = th.exp(model.log_ent_coef.detach())
    objective = (ent_coef * log_prob - q_values).mean() / q_values.detach().abs().mean()
    inputs = th.cat((data.observations, actions), dim=1)
    median, spread = detector.calibration_stats["median"], detector.calibration_stats["spread"]
    z = (detector._score(inputs) - median) / spread
    if model.actor_penalty_floor is not None:
        z = th.where(z > model.actor_penalty_floor, z, th.full_like(z, model.actor_penalty_floor))
    return objective + model.actor_penalty * z.mean()


@pytest.mark.parametrize("floor", [None, 0.0])
def test_actor_penalty_gradient_matches_autograd_reference(
    dataset: OfflineReplayBuffer, density: Any, floor: float | None
) -> None:
    model = make(RLADSAC, dataset, detector=density, weight_fn="none", actor_penalty=2.5, actor_penalty_floor=floor)
    data = batch(dataset)
    actions, log_prob = model.actor.action_log_prob(data.observations)
    z = model.standardized_scores(density.score(data.observations, actions.detach()))
    assert bool((z < 0).any()) and bool((z > 0).any())  # the floor of 0 is reached by some samples, not all
    assert model.log_ent_coef is not None
    ent_coef = th.exp(model.log_ent_coef.detach())
    loss = model._actor_loss(data, actions, log_prob.reshape(-1, 1), ent_coef, model.update_terms, None)
    expected = reference_actor_loss(model, data, actions, log_prob.reshape(-1, 1))
    th.testing.assert_close(loss, expected)
    params = list(model.actor.parameters())
    gradients = th.autograd.grad(loss, params, retain_graph=True)
    for ours, reference in zip(gradients, th.autograd.grad(expected, params, retain_graph=True), strict=True):
        th.testing.assert_close(ours, reference)
    # The penalty's gradient is not zero: it reaches the actor through the detector
    penalty_only = model.update_terms.actor_loss(
        th.zeros_like(log_prob.reshape(-1, 1)), th.ones(64, 1), data.observations, actions, None
    )
    assert max(float(grad.abs().max()) for grad in th.autograd.grad(penalty_only, params)) > 1e-4


def test_target_penalty_is_the_clipped_standardized_score(dataset: OfflineReplayBuffer, density: Any) -> None:
    model = make(RLADSAC, dataset, detector=density, weight_fn="none", target_penalty=0.7, target_penalty_clip=1.5)
    data = batch(dataset)
    next_actions = th.rand_like(data.actions) * 2 - 1
    weights, penalty = model.update_terms.bootstrap(data.next_observations, next_actions)
    assert weights is None and penalty is not None
    stats = density.calibration_stats
    z = (density.score(data.next_observations, next_actions) - stats["median"]) / stats["spread"]
    th.testing.assert_close(penalty, 0.7 * z.clamp(0.0, 1.5).unsqueeze(1))
    assert float(penalty.min()) == 0.0 and float(penalty.max()) == pytest.approx(0.7 * 1.5)

    zero_log_prob = th.zeros(64, 1)
    ent_coef = th.zeros(())
    with th.no_grad():
        penalized = model._target_q_values(data, next_actions, zero_log_prob, ent_coef, penalty)
        plain = model._target_q_values(data, next_actions, zero_log_prob, ent_coef, None)
    th.testing.assert_close(plain - penalized, (1 - data.dones) * model.gamma * penalty)


def test_actor_penalty_keeps_the_policy_at_the_data(dataset: OfflineReplayBuffer, density: Any) -> None:
    """On the bandit (reward -(a - s @ BEST)^2, data at s @ BEHAVIOUR), a strong penalty holds the policy near the data."""
    free = make(RLADTD3, dataset, weight_fn="none")
    held = make(RLADTD3, dataset, detector=density, weight_fn="none", actor_penalty=5.0)
    # With a floor of 0 the penalty only pulls back actions less typical than the median data action: the policy
    # goes to the edge of the data's support, not to its mode
    floored = make(RLADTD3, dataset, detector=density, weight_fn="none", actor_penalty=5.0, actor_penalty_floor=0.0)
    for model in (free, held, floored):
        model.learn(600)
    assert policy_error(held, BEHAVIOUR) < 0.5 * policy_error(floored, BEHAVIOUR)
    assert policy_error(floored, BEHAVIOUR) < 0.5 * policy_error(free, BEHAVIOUR)


def test_compiled_update_with_penalties_is_the_eager_update(
    dataset: OfflineReplayBuffer, density: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(fast_step, "COMPILE_BACKEND", "aot_eager")
    penalties = {"detector": density, "actor_penalty": 1.0, "target_penalty": 0.5}
    eager = make(RLADSAC, dataset, **penalties)
    compiled = make(RLADSAC, dataset, compile_update=True, **penalties)
    ours, theirs = parameters_after(compiled, 4), parameters_after(eager, 4)
    for name, value in ours.items():
        th.testing.assert_close(value, theirs[name], msg=name)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"actor_penalty": -0.1}, r"actor_penalty must be a finite number >= 0 \(0 turns the penalty off\), got -0.1"),
        ({"target_penalty": float("nan")}, r"target_penalty must be a finite number >= 0"),
        ({"target_penalty": "0.1"}, r"target_penalty must be a finite number >= 0 \(0 turns the penalty off\), got '0.1'"),
        ({"actor_penalty": True}, r"actor_penalty must be a finite number >= 0 \(0 turns the penalty off\), got True"),
        ({"target_penalty": 1.0, "target_penalty_clip": None}, r"target_penalty_clip must be a finite number > 0, got None"),
        ({"target_penalty": 1.0, "target_penalty_clip": 0.0}, r"target_penalty_clip must be a finite number > 0, got 0.0"),
        ({"detector": "pyod", "actor_penalty": 1.0}, r"PyODDetector has no differentiable score"),
        ({"actor_penalty": 1.0, "actor_penalty_floor": float("inf")}, r"actor_penalty_floor must be a finite number or None"),
        ({"actor_penalty_floor": 0.0}, r"actor_penalty_floor=0.0 bounds the actor penalty, which is off: set actor_pen"),
        ({"detector_best_episodes": 0.0}, r"detector_best_episodes must be in \(0, 1\] \(1: every episode\), got 0.0"),
        ({"detector_best_episodes": float("nan")}, r"detector_best_episodes must be in \(0, 1\] \(1: every episode\), got na"),
    ],
)
def test_bad_penalty_settings_are_refused(kwargs: dict[str, Any], message: str, dataset: OfflineReplayBuffer) -> None:
    with pytest.raises(ValueError, match=message):
        make(RLADSAC, dataset, **kwargs)


def test_a_fitted_detector_without_gradient_is_refused_for_the_actor_penalty(
    dataset: OfflineReplayBuffer, density: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(type(density), "differentiable", False)
    with pytest.raises(ValueError, match=r"ActionDensity has no differentiable score.*set actor_penalty=0"):
        make(RLADSAC, dataset, detector=density, actor_penalty=1.0)
    # The target penalty needs no gradient
    assert make(RLADSAC, dataset, detector=density, target_penalty=1.0).detector is not None


def test_the_detector_of_the_best_episodes_prefers_their_actions() -> None:
    """Half of the bandit's actions are the reward's best: a density of the best half of the episodes (here single
    transitions) ranks them as more typical than the behaviour's, where a density of all the pairs cannot tell."""
    dataset = bandit_dataset(noise=0.1, n=2000, good_fraction=0.5)
    fit: dict[str, Any] = {
        "detector": "action_density",
        "detector_kwargs": SMALL_DENSITY,
        "detector_fit_kwargs": {"epochs": 30},
    }
    best = make(RLADSAC, dataset, detector_best_episodes=0.5, **fit)
    every = make(RLADSAC, dataset, **fit)
    observations = np.random.default_rng(2).uniform(-1, 1, (500, 2)).astype(np.float32)
    best_actions, behaviour_actions = observations @ BEST, observations @ BEHAVIOUR

    def preference(detector: BaseDetector) -> float:
        return float((detector.score(observations, behaviour_actions) - detector.score(observations, best_actions)).mean())

    best_detector, every_detector = best.fit_detector(), every.fit_detector()
    assert preference(best_detector) > 3 * abs(preference(every_detector)) and preference(best_detector) > 1.0
    assert best_detector.dataset_name == dataset.dataset_name
    rows = dataset.best_episodes(0.5)
    reference = ActionDensity(**SMALL_DENSITY).fit(
        (dataset.observations[rows], dataset.actions[rows]), epochs=30, seed=0, device="cpu"
    )
    th.testing.assert_close(best_detector.score(observations, best_actions), reference.score(observations, best_actions))


def test_the_best_episodes_are_refused_for_a_fitted_detector(dataset: OfflineReplayBuffer, density: Any) -> None:
    with pytest.raises(ValueError, match=r"detector_best_episodes=0.5 chooses the pairs a detector given by name is fit"):
        make(RLADSAC, dataset, detector=density, detector_best_episodes=0.5)


def test_penalties_save_and_load(dataset: OfflineReplayBuffer, density: BaseDetector, tmp_path: Any) -> None:
    model = make(RLADSAC, dataset, detector=density, weight_fn="none", actor_penalty=0.3, target_penalty=0.2)
    model.learn(3)
    model.save(tmp_path / "model.zip")
    loaded = RLADSAC.load(tmp_path / "model.zip", env=Bandit(), dataset=dataset, device="cpu")
    assert (loaded.actor_penalty, loaded.target_penalty, loaded.target_penalty_clip) == (0.3, 0.2, 10.0)
    assert loaded.detector is not None
    observations = np.zeros((4, 2), np.float32)
    np.testing.assert_array_equal(
        loaded.predict(observations, deterministic=True)[0], model.predict(observations, deterministic=True)[0]
    )
