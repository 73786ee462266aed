"""BEAR and RLADBEAR: the MMD, the behaviour VAE, the support constraint at work, the RLAD weights, save/load."""

import json
import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import configure

from sb3_rlad.bear import BEAR, BehaviourVAE, mmd
from sb3_rlad.bear.bear import MMDKernel
from sb3_rlad.common.distributions import actor_log_prob
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.detectors import DeepSVDD
from sb3_rlad.rlad_bear import RLADBEAR

from helpers import (
    ACTION_SPACE,
    BEHAVIOUR,
    BEST,
    DETECTOR_FIT,
    OBS_SPACE,
    SMALL_SVDD,
    Bandit,
    RecordingDetector,
    StepCounter,
    bandit_dataset,
    paper_setting,
    policy_error,
    small_net,
)


def small_bear(**extra: Any) -> dict[str, Any]:
    """Tiny policy kwargs: 32x32 actor, critics and VAE, few evaluation samples."""
    return small_net(vae_net_arch=[32, 32], n_eval_samples=10, **extra)


def make(algo: type[BEAR], dataset: OfflineReplayBuffer, env: Any = None, **kwargs: Any) -> Any:
    settings = {"batch_size": 64, "learning_rate": 1e-3, "actor_learning_rate": 1e-3, "vae_learning_rate": 1e-3,
                "warmup_steps": 50, "n_target_samples": 4, "mmd_sigma": 1.0, **kwargs}  # fmt: skip
    settings = paper_setting(algo) | settings
    return algo("MlpPolicy", env or Bandit(), dataset=dataset, seed=0, device="cpu", policy_kwargs=small_bear(), **settings)


def transitions_dataset(n: int = 300, seed: int = 0) -> OfflineReplayBuffer:
    """Bandit-shaped data whose next observations differ from the observations (to tell the scored pairs apart)."""
    rng = np.random.default_rng(seed)
    obs = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    return OfflineReplayBuffer.from_arrays(
        observations=obs, actions=rng.uniform(-1, 1, (n, 1)).astype(np.float32), rewards=rng.normal(size=n),
        next_observations=rng.uniform(-1, 1, (n, 2)).astype(np.float32), terminations=np.zeros(n, bool),
        truncations=np.zeros(n, bool), observation_space=OBS_SPACE, action_space=ACTION_SPACE, device="cpu",
    )  # fmt: skip


def state(model: RLADBEAR) -> list[th.Tensor]:
    """The policy's tensors (actor, critics, targets, VAE) and the Lagrange multiplier."""
    return [tensor.clone() for tensor in model.policy.state_dict().values()] + [model.log_lagrange.detach().clone()]


def logged(tmp_path: Path) -> list[dict[str, float]]:
    with open(tmp_path / "progress.csv") as file:
        header, *rows = [line.rstrip("\n").split(",") for line in file]
    return [{key: float(value) for key, value in zip(header, row, strict=True) if value} for row in rows]


# The MMD


@pytest.mark.parametrize("kernel", ["laplacian", "gaussian"])
def test_mmd_matches_a_hand_computation(kernel: MMDKernel) -> None:
    x, y = [(0.0, 0.0), (1.0, 0.0)], [(0.0, 2.0), (3.0, 1.0)]  # one batch row: two 2-D samples each

    def k(a: tuple[float, float], b: tuple[float, float]) -> float:  # sigma = 1
        if kernel == "laplacian":
            return math.exp(-(abs(a[0] - b[0]) + abs(a[1] - b[1])) / 2)
        return math.exp(-((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2) / 2)

    def mean_k(u: list[tuple[float, float]], v: list[tuple[float, float]]) -> float:
        return sum(k(a, b) for a in u for b in v) / (len(u) * len(v))

    expected = math.sqrt(mean_k(x, x) + mean_k(y, y) - 2 * mean_k(x, y) + 1e-6)
    assert mmd(th.tensor([x]), th.tensor([y]), kernel, sigma=1.0).item() == pytest.approx(expected, rel=1e-6)
    assert mmd(th.tensor([x]), th.tensor([y]), kernel, sigma=1.0).item() != pytest.approx(  # the kernels differ here
        mmd(th.tensor([x]), th.tensor([y]), "gaussian" if kernel == "laplacian" else "laplacian", sigma=1.0).item()
    )


@pytest.mark.parametrize("kernel", ["laplacian", "gaussian"])
def test_mmd_is_near_zero_for_one_distribution_and_grows_with_the_shift(kernel: MMDKernel) -> None:
    generator = th.Generator().manual_seed(0)
    x, y = th.randn(2, 1, 300, 2, generator=generator)
    same = mmd(x, x.clone(), kernel, sigma=1.0)
    assert same.item() == pytest.approx(1e-3, rel=1e-3)  # sqrt of the 1e-6 floor
    distances = [mmd(x, y + shift, kernel, sigma=1.0).item() for shift in (0.0, 0.5, 1.0, 3.0)]
    assert distances[0] < 0.15
    assert distances == sorted(distances) and distances[-1] > 5 * distances[0]
    # One value per batch row: rows are independent
    batch = mmd(th.cat([x, x]), th.cat([y, y + 3.0]), kernel, sigma=1.0)
    np.testing.assert_allclose(batch.numpy(), [distances[0], distances[-1]], rtol=1e-5)


# The behaviour model


def test_vae_learns_the_behaviour() -> None:
    th.manual_seed(0)
    dataset = bandit_dataset(noise=0.05)
    vae = BehaviourVAE(obs_dim=2, action_dim=1, net_arch=[64, 64], latent_dim=2)
    optimizer = th.optim.Adam(vae.parameters(), lr=3e-3)
    obs = th.rand(500, 2) * 2 - 1
    behaviour = obs @ th.from_numpy(BEHAVIOUR)

    def error() -> float:
        with th.no_grad():
            return float(((th.tanh(vae.sample_raw(obs, 8)) - behaviour.unsqueeze(1)) ** 2).mean())

    untrained = error()
    for _ in range(400):
        batch = dataset.sample(256)
        loss = vae.loss(batch.observations, batch.actions, kl_weight=0.5)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert error() < 0.05 * untrained and error() < 4e-3, (untrained, error())


# The support constraint, in a bandit whose data are far from the reward's optimum


def test_bear_stays_in_the_data_support_and_its_multiplier_reacts(tmp_path: Path) -> None:
    """
    BEAR: the MMD shrinks, the multiplier rises (MMD above the threshold) and the policy keeps to the
    narrow behaviour. A threshold too loose to bind: the multiplier falls and the policy leaves the data
    for the critic's extrapolated optimum.
    """
    dataset = bandit_dataset(noise=0.05, n=2000)
    results = {}
    for name, threshold in (("bear", 0.05), ("loose", 100.0)):
        model = make(BEAR, dataset, mmd_threshold=threshold, lagrange_learning_rate=0.02)
        model.set_logger(configure(str(tmp_path / name), ["csv"]))
        model.learn(300, log_interval=100)
        th.manual_seed(0)
        results[name] = (logged(tmp_path / name), policy_error(model, BEHAVIOUR), policy_error(model, BEST))
    rows, behaviour_error, best_error = results["bear"]
    assert rows[-1]["train/mmd"] < 0.5 * rows[0]["train/mmd"]
    assert rows[0]["train/lagrange"] > 1.0 and rows[-1]["train/lagrange"] > rows[0]["train/lagrange"]
    assert behaviour_error < 0.01 and best_error > 0.3, (behaviour_error, best_error)
    rows, behaviour_error, best_error = results["loose"]
    assert rows[-1]["train/lagrange"] < 0.1
    assert behaviour_error > 0.2 and best_error < 0.2, (behaviour_error, best_error)


def test_target_mixes_the_ensemble_and_bootstraps_from_the_best_sample() -> None:
    """y = r + gamma (1 - d) (max_i [lambda min_j Q_j(s', a'_i) + (1 - lambda) max_j Q_j(s', a'_i)] - alpha log pi(a'*|s'))."""
    model = make(BEAR, transitions_dataset(), ent_coef=0.1, gamma=0.9)
    model.critic_target = lambda obs, actions: (actions, -2 * actions)  # two critics that disagree in sign
    data = model.dataset.sample(8)
    th.manual_seed(0)
    target, next_action = model._target(data)
    th.manual_seed(0)
    actions, log_prob = actor_log_prob(model.actor, data.next_observations.repeat_interleave(4, dim=0))
    q_values = th.stack([actions, -2 * actions]).view(2, 8, 4)
    mixed = 0.75 * q_values.min(dim=0).values + 0.25 * q_values.max(dim=0).values
    value, best = mixed.max(dim=1)
    rows = th.arange(8)
    expected = data.rewards + 0.9 * (1 - data.dones) * (value - 0.1 * log_prob.view(8, 4)[rows, best]).unsqueeze(1)
    th.testing.assert_close(target, expected)
    th.testing.assert_close(next_action, actions.view(8, 4, 1)[rows, best])
    assert (best != 0).any()  # the best sample is not simply the first one


@pytest.mark.parametrize(("threshold", "log_init", "bound"), [(100.0, -4.99, -5.0), (-1.0, 9.99, 10.0)])
def test_lagrange_multiplier_is_clipped(threshold: float, log_init: float, bound: float) -> None:
    model = make(BEAR, bandit_dataset(noise=0.3, n=300), mmd_threshold=threshold, lagrange_init=math.exp(log_init),
                 lagrange_learning_rate=0.1).learn(3)  # fmt: skip
    assert model.log_lagrange.item() == bound


def test_warm_start_trains_the_actor_on_the_mmd_only() -> None:
    """During the warm start the actor ignores the critic: two critics, two identical actors."""
    dataset = bandit_dataset(noise=0.3, n=500)
    # Models draw from torch's global generator, seeded at construction: build and train one after the other.
    warm = [make(BEAR, dataset, warmup_steps=100, learning_rate=rate).learn(20) for rate in (1e-3, 1e-2)]
    actors = [list(model.actor.state_dict().values()) for model in warm]
    for first, second in zip(*actors, strict=True):
        assert th.equal(first, second)
    critics = [next(iter(model.critic.state_dict().values())) for model in warm]
    assert not th.equal(*critics)


def test_defaults_are_d3rlpys_reproduction() -> None:
    model = BEAR("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5, n=300), device="cpu")
    assert (model.learning_rate, model.actor_learning_rate, model.vae_learning_rate) == (3e-4, 1e-4, 3e-4)
    assert (model.lagrange_learning_rate, model.lagrange_init, model.log_lagrange_bounds) == (1e-3, 1.0, (-5.0, 10.0))
    assert (model.batch_size, model.gamma, model.tau, model.ent_coef) == (256, 0.99, 0.005, 0.0)
    assert (model.ensemble_lambda, model.n_target_samples, model.n_mmd_samples) == (0.75, 10, 4)
    assert (model.mmd_kernel, model.mmd_sigma, model.mmd_threshold) == ("laplacian", 20.0, 0.05)
    assert (model.warmup_steps, model.vae_kl_weight) == (40_000, 0.5)
    assert model.policy.vae_net_arch == [750, 750] and model.policy.vae_latent_dim == 2
    assert model.policy.n_eval_samples == 100 and len(model.critic.q_networks) == 2
    assert model.policy.net_arch == [256, 256]
    assert not hasattr(model, "detector") and "weight_fn" not in vars(model)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mmd_kernel": "cosine"}, "mmd_kernel must be 'laplacian' or 'gaussian'"),
        ({"ensemble_lambda": 1.5}, r"ensemble_lambda must be in \[0, 1\]"),
        ({"ensemble_lambda": "0.5"}, r"ensemble_lambda must be in \[0, 1\], got '0.5'"),  # not a TypeError
        ({"n_mmd_samples": 0}, "n_mmd_samples must be at least 1"),
        ({"mmd_sigma": 0.0}, "mmd_sigma and lagrange_init must be positive"),
        ({"use_sde": True}, "use_sde must be False"),
    ],
)
def test_bad_settings_are_refused(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        BEAR("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5, n=100), device="cpu", **kwargs)


def test_bear_has_no_detector_settings() -> None:
    with pytest.raises(TypeError, match="weight_fn"):
        BEAR("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5, n=100), device="cpu", weight_fn="inverse")


# RLADBEAR


def test_no_weighting_is_bear_exactly() -> None:
    dataset = bandit_dataset(noise=0.3, n=500)
    bear = make(BEAR, dataset, warmup_steps=10).learn(25)
    rlad = make(RLADBEAR, dataset, warmup_steps=10, weight_fn="none").learn(25)
    assert rlad.detector is None
    for ours, theirs in zip(state(rlad), state(bear), strict=True):
        th.testing.assert_close(ours, theirs, rtol=0, atol=0)


def test_weights_change_the_update() -> None:
    """Unit weights give BEAR; zero weights freeze the critic (the actor and the VAE still learn)."""
    dataset = bandit_dataset(noise=0.3, n=500)
    svdd = DeepSVDD(**SMALL_SVDD).fit(dataset, seed=0, device="cpu", **DETECTOR_FIT)
    bear = make(BEAR, dataset, warmup_steps=5)
    bear.learn(15)
    ones = make(RLADBEAR, dataset, warmup_steps=5, detector=svdd, weight_fn=th.ones_like, w_max=None)
    ones.learn(15)
    for ours, theirs in zip(state(ones), state(bear), strict=True):
        th.testing.assert_close(ours, theirs)

    zeros = make(RLADBEAR, dataset, warmup_steps=5, detector=svdd, weight_fn=th.zeros_like, calibration="none", w_max=None)
    critic_before = [tensor.clone() for tensor in zeros.critic.parameters()]
    actor_before = [tensor.clone() for tensor in zeros.actor.parameters()]
    zeros.learn(15)
    for before, after in zip(critic_before, zeros.critic.parameters(), strict=True):
        assert th.equal(before, after)
    assert not all(th.equal(before, after) for before, after in zip(actor_before, zeros.actor.parameters(), strict=True))


@pytest.mark.parametrize("actor_weighting", ["next", "current"])
def test_detector_scores_one_bootstrap_pair_per_sample(actor_weighting: str) -> None:
    """The critic's weights score (s', a'*), one pair per sample; "current" then scores (s, a~)."""
    dataset = transitions_dataset()
    detector = RecordingDetector(**SMALL_SVDD).fit(dataset, seed=0, device="cpu", **DETECTOR_FIT)
    model = make(RLADBEAR, dataset, warmup_steps=0, detector=detector, actor_weighting=actor_weighting)
    model.learn(1)
    scored = detector.scored
    assert scored.shape == (64, 3)  # batch pairs, not batch x n_target_samples
    rows = dataset.next_observations if actor_weighting == "next" else dataset.observations
    assert (scored[:, None, :2] == rows[None]).all(dim=2).any(dim=1).all()
    assert scored[:, 2].abs().max() < 1


def test_save_load_round_trip_and_no_env_steps(tmp_path: Path) -> None:
    env = StepCounter(Bandit())
    dataset = bandit_dataset(noise=0.3, n=500)
    model = make(RLADBEAR, dataset, env, warmup_steps=3, detector="deep_svdd", detector_kwargs=SMALL_SVDD,
                 detector_fit_kwargs=DETECTOR_FIT)  # fmt: skip
    model.set_logger(configure(str(tmp_path / "logs"), ["csv"]))
    model.learn(10, log_interval=10)
    assert env.n_steps == 0 and model.num_timesteps == 10
    row = logged(tmp_path / "logs")[-1]
    for key in ("train/critic_loss", "train/actor_loss", "train/mmd", "train/lagrange", "train/lagrange_loss",
                "train/vae_loss", "train/mean_q", "rlad/weight_mean"):  # fmt: skip
        assert key in row, key

    model.save(tmp_path / "model.zip")
    assert (tmp_path / "model.detector.pt").exists()
    with zipfile.ZipFile(tmp_path / "model.zip") as archive:
        assert {"vae.optimizer.pth", "lagrange_optimizer.pth"} <= set(archive.namelist())
        assert "detector" not in json.loads(archive.read("data"))
    loaded = RLADBEAR.load(tmp_path / "model.zip", env=Bandit(), device="cpu", dataset=dataset)
    for ours, theirs in zip(state(loaded), state(model), strict=True):
        assert th.equal(ours, theirs)
    assert loaded.vae.optimizer.state_dict()["state"][0]["step"] == model.vae.optimizer.state_dict()["state"][0]["step"]
    obs = np.random.default_rng(2).uniform(-1, 1, (8, 2)).astype(np.float32)
    th.manual_seed(3)
    actions = model.predict(obs, deterministic=True)[0]
    th.manual_seed(3)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    loaded.learn(4, reset_num_timesteps=False)
    assert loaded.num_timesteps == 14 and loaded._n_updates == 14


def test_deterministic_action_is_the_best_of_the_policy_samples() -> None:
    model = make(BEAR, bandit_dataset(noise=0.3, n=300))
    obs = th.tensor([[0.3, -0.2]])
    th.manual_seed(0)
    best = model.policy._predict(obs, deterministic=True)
    th.manual_seed(0)
    samples = model.actor(obs.repeat(10, 1), deterministic=False)
    q_values = model.critic.q1_forward(obs.repeat(10, 1), samples)
    th.testing.assert_close(best, samples[q_values.argmax()].unsqueeze(0))
    assert q_values.max() > q_values.min()  # the choice mattered
