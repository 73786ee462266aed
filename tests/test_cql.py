"""CQL and RLADCQL: conservatism on a narrow-behaviour bandit, the Lagrange multiplier, the RLAD weights, save/load."""

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import configure
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from sb3_rlad import OfflineReplayBuffer
from sb3_rlad.cql import CQL
from sb3_rlad.cql.cql import data_log_prob
from sb3_rlad.detectors import DeepSVDD
from sb3_rlad.rlad import score_weighting
from sb3_rlad.rlad_cql import RLADCQL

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
    paper_setting,
    policy_error,
    small_net,
)

N_LEARN = 300  # gradient steps of the learning tests
# E[r] at the data's mean action s @ BEHAVIOUR, s uniform in [-1, 1]^2: -E[(s @ (BEHAVIOUR - BEST))^2]
DATA_VALUE = -float(((BEHAVIOUR - BEST) ** 2).sum()) / 3


def bandit_buffer(noise: float = 0.1, n: int = 2000, seed: int = 0) -> OfflineReplayBuffer:
    """The bandit of test_baselines (reward -(a - s @ BEST)^2, actions s @ BEHAVIOUR + noise), with s' != s."""
    rng = np.random.default_rng(seed)
    obs = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    actions = np.clip(obs @ BEHAVIOUR + noise * rng.normal(size=(n, 1)), -1, 1).astype(np.float32)
    return OfflineReplayBuffer.from_arrays(
        observations=obs, actions=actions, rewards=-((actions - obs @ BEST) ** 2).sum(axis=1),
        next_observations=rng.uniform(-1, 1, (n, 2)).astype(np.float32), terminations=np.ones(n, bool),
        truncations=np.zeros(n, bool), observation_space=OBS_SPACE, action_space=ACTION_SPACE, device="cpu",
    )  # fmt: skip


@pytest.fixture(scope="module")
def bandit() -> OfflineReplayBuffer:
    return bandit_buffer()


@pytest.fixture(scope="module")
def svdd(bandit: OfflineReplayBuffer) -> DeepSVDD:
    return DeepSVDD(**SMALL_SVDD).fit(bandit, seed=0, device="cpu", **DETECTOR_FIT)


def make(algo: type[CQL] | type[RLADCQL], dataset: OfflineReplayBuffer, **kwargs: Any) -> Any:
    settings: dict[str, Any] = {"batch_size": 64, "learning_rate": 1e-3, "actor_learning_rate": 1e-3, "cql_n_actions": 4,
                                "seed": 0, "device": "cpu", "policy_kwargs": small_net(), **kwargs}  # fmt: skip
    return algo("MlpPolicy", Bandit(), dataset=dataset, **(paper_setting(algo) | settings))


def parameters(model: Any) -> list[th.Tensor]:
    return [tensor.clone() for tensor in model.policy.state_dict().values()]


def min_q(model: Any, obs: th.Tensor, actions: th.Tensor) -> float:
    with th.no_grad():
        return th.cat(model.critic(obs, actions), dim=1).min(dim=1).values.mean().item()


@pytest.mark.parametrize("cql_alpha", [0.0, 10.0])
def test_cql_stays_on_the_data_where_offline_sac_extrapolates(bandit: OfflineReplayBuffer, cql_alpha: float) -> None:
    """
    The data's actions are s @ BEHAVIOUR + N(0, 0.1^2); the reward is best at s @ BEST, far outside the data.
    Without the conservative term (offline SAC) the critic's quadratic extrapolation leads the policy to BEST;
    CQL pushes Q down at uniform (out-of-data) actions below Q at the data's actions and keeps the policy on them.
    """
    model = make(CQL, bandit, cql_alpha=cql_alpha)
    model.learn(N_LEARN)
    obs = th.as_tensor(np.random.default_rng(1).uniform(-1, 1, (500, 2)).astype(np.float32))
    q_data = min_q(model, obs, obs @ th.as_tensor(BEHAVIOUR))
    q_uniform = min_q(model, obs, th.empty(500, 1).uniform_(-1, 1, generator=th.Generator().manual_seed(0)))
    if cql_alpha == 0.0:
        assert policy_error(model, BEST) < 0.03 and policy_error(model, BEHAVIOUR) > 0.2
        assert abs(q_uniform - q_data) < 0.5 and abs(q_data - DATA_VALUE) < 0.2
    else:
        assert policy_error(model, BEHAVIOUR) < 0.01 and policy_error(model, BEST) > 0.3
        assert q_uniform < q_data - 3.0, (q_uniform, q_data)
        # The data term keeps Q up at the data's actions (without it Q sinks everywhere, to about -5 here)
        assert q_data > DATA_VALUE - 1.0, q_data


def test_behaviour_cloning_warm_start_clones_the_data(bandit: OfflineReplayBuffer) -> None:
    """Offline SAC (alpha_cql 0) whose actor only does the warm start's behaviour cloning stays on the data."""
    model = make(CQL, bandit, cql_alpha=0.0, bc_steps=N_LEARN)
    model.learn(N_LEARN)
    assert policy_error(model, BEHAVIOUR) < 0.01 and policy_error(model, BEST) > 0.3


def test_lagrange_step_moves_alpha_prime_towards_the_threshold_and_is_clipped(bandit: OfflineReplayBuffer) -> None:
    model = make(CQL, bandit, lagrange_threshold=2.0, cql_alpha=5.0)
    assert model.log_alpha_prime.item() == 1.0  # alpha' = e at the start, as CORL
    loss = model._lagrange_step(th.tensor(3.0))  # gap above tau: alpha' goes up
    assert loss.item() == pytest.approx(-math.e * 5.0 * 1.0)
    assert model.log_alpha_prime.item() == pytest.approx(1.0 + 1e-3)  # Adam's first step is the learning rate
    model._lagrange_step(th.tensor(0.0))
    model._lagrange_step(th.tensor(0.0))  # gap below tau: alpha' goes down
    assert model.log_alpha_prime.item() < 1.0 + 1e-3
    with th.no_grad():
        model.log_alpha_prime.fill_(20.0)
    assert model._lagrange_step(th.tensor(3.0)).item() == -1e6 * 5.0  # alpha' clipped at 1e6


def test_lagrange_variant_follows_the_threshold_in_training(bandit: OfflineReplayBuffer) -> None:
    """A threshold below the reachable gap makes alpha' grow and the gap shrink; one above it, the opposite."""
    results = {}
    for threshold in (1.0, 10.0):
        model = make(CQL, bandit, lagrange_threshold=threshold, cql_alpha=1.0, learning_rate=1e-2)
        model.learn(150)
        data = bandit.sample(1000)
        with th.no_grad():
            gap = model.conservative_gaps(data, model.critic(data.observations, data.actions)).mean().item()
        results[threshold] = (model.log_alpha_prime.exp().item(), gap)
    (low_alpha, low_gap), (high_alpha, high_gap) = results[1.0], results[10.0]
    assert high_alpha < 1.5 < math.e < 5.0 < low_alpha, results
    assert low_gap < high_gap, results


def test_no_weighting_is_cql_parameter_for_parameter(bandit: OfflineReplayBuffer) -> None:
    cql = make(CQL, bandit, lagrange_threshold=2.0).learn(10)
    rlad = make(RLADCQL, bandit, lagrange_threshold=2.0, weight_fn="none").learn(10)
    assert rlad.detector is None
    for ours, theirs in zip([*parameters(rlad), rlad.log_alpha_prime], [*parameters(cql), cql.log_alpha_prime], strict=True):
        th.testing.assert_close(ours, theirs, rtol=0, atol=0)


def test_unit_weights_are_cql(bandit: OfflineReplayBuffer, svdd: DeepSVDD) -> None:
    rlad = make(RLADCQL, bandit, detector=svdd, weight_fn=th.ones_like, w_max=None).learn(10)
    for ours, theirs in zip(parameters(rlad), parameters(make(CQL, bandit).learn(10)), strict=True):
        th.testing.assert_close(ours, theirs)


@pytest.mark.parametrize("cql_alpha", [0.0, 10.0])
def test_weights_multiply_bellman_and_actor_losses_not_the_conservative_term(
    bandit: OfflineReplayBuffer, svdd: DeepSVDD, cql_alpha: float
) -> None:
    """Zero weights: no actor update and, without the conservative term, no critic update; with it the critic moves."""
    model = make(RLADCQL, bandit, detector=svdd, weight_fn=th.zeros_like, calibration="none", w_max=None,
                 ent_coef=0.1, cql_alpha=cql_alpha)  # fmt: skip
    before = dict(zip(model.policy.state_dict(), parameters(model), strict=True))
    model.learn(5)
    moved = {name: not th.equal(new, before[name]) for name, new in model.policy.state_dict().items()}
    assert not any(moved[name] for name in moved if name.startswith("actor."))
    # (Not every critic parameter: the gap is blind to the output bias, lse(Q + b) - (Q_data + b).)
    assert any(moved[name] for name in moved if name.startswith("critic.")) == (cql_alpha > 0)


def test_critic_weights_score_the_bootstrap_pairs(bandit: OfflineReplayBuffer) -> None:
    """The detector scores (s', a') with a' the action the target bootstraps from, and the critic uses w(s', a')."""
    detector = RecordingDetector(**SMALL_SVDD).fit(bandit, seed=0, device="cpu", **DETECTOR_FIT)
    model = make(RLADCQL, bandit, detector=detector)
    seen: dict[str, Any] = {}
    target_q_values, critic_loss = model._target_q_values, model._critic_loss

    def spy_target(data: ReplayBufferSamples, next_actions: th.Tensor, *args: Any) -> th.Tensor:
        seen.update(data=data, next_actions=next_actions.clone())
        return target_q_values(data, next_actions, *args)

    def spy_critic(data: ReplayBufferSamples, current: Any, target: th.Tensor, weights: Any, *args: Any) -> Any:
        seen["weights"] = weights
        return critic_loss(data, current, target, weights, *args)

    model._target_q_values, model._critic_loss = spy_target, spy_critic
    model.learn(1)
    th.testing.assert_close(detector.scored, th.cat([seen["data"].next_observations, seen["next_actions"]], dim=1))
    expected = score_weighting(detector)(detector.score(seen["data"].next_observations, seen["next_actions"])).unsqueeze(1)
    th.testing.assert_close(seen["weights"], expected)
    assert not th.equal(seen["next_actions"], seen["data"].actions)


def test_defaults_are_corls(bandit: OfflineReplayBuffer) -> None:
    model = CQL("MlpPolicy", Bandit(), dataset=bandit, device="cpu")
    assert (model.cql_alpha, model.cql_n_actions, model.lagrange_threshold, model.backup_entropy) == (10.0, 10, None, False)
    assert (model.learning_rate, model.actor_learning_rate, model.batch_size, model.bc_steps) == (3e-4, 3e-5, 256, 0)
    assert (model.tau, model.gamma, model.ent_coef, model.target_entropy) == (0.005, 0.99, "auto", -1.0)
    assert model.policy_kwargs.get("net_arch", [256, 256]) == [256, 256]
    assert not hasattr(model, "detector") and "weight_fn" not in vars(model)
    assert model.ent_coef_optimizer is not None
    assert model.actor.optimizer.param_groups[0]["lr"] == model.ent_coef_optimizer.param_groups[0]["lr"] == 3e-5
    assert model.critic.optimizer.param_groups[0]["lr"] == 3e-4
    with pytest.raises(TypeError, match="weight_fn"):
        CQL("MlpPolicy", Bandit(), dataset=bandit, device="cpu", weight_fn="inverse")
    for bad in ({"cql_alpha": -1.0}, {"cql_n_actions": 0}, {"bc_steps": -1}):
        with pytest.raises(ValueError, match=f"{next(iter(bad))} must be"):
            CQL("MlpPolicy", Bandit(), dataset=bandit, device="cpu", **bad)


def test_learning_rates_follow_their_schedules(bandit: OfflineReplayBuffer) -> None:
    model = make(CQL, bandit, lagrange_threshold=1.0, learning_rate=lambda progress: 1e-3 * progress,
                 actor_learning_rate=lambda progress: 1e-4 * progress)  # fmt: skip
    model.learn(4)
    progress = model._current_progress_remaining
    critic_side = [model.critic.optimizer, model.alpha_prime_optimizer]
    actor_side = [model.actor.optimizer, model.ent_coef_optimizer]
    assert all(optimizer.param_groups[0]["lr"] == pytest.approx(1e-3 * (progress + 0.25)) for optimizer in critic_side)
    assert all(optimizer.param_groups[0]["lr"] == pytest.approx(1e-4 * (progress + 0.25)) for optimizer in actor_side)


def test_learn_never_steps_the_env_and_cql_saves_no_detector(bandit: OfflineReplayBuffer, tmp_path: Path) -> None:
    env = StepCounter(Bandit())
    model = CQL("MlpPolicy", env, dataset=bandit, batch_size=64, cql_n_actions=2, seed=0, device="cpu",
                policy_kwargs=small_net())  # fmt: skip
    model.learn(20)
    assert env.n_steps == 0 and model.num_timesteps == 20
    model.save(tmp_path / "cql.zip")
    assert not (tmp_path / "cql.detector.pt").exists()
    loaded = CQL.load(tmp_path / "cql.zip", env=Bandit(), device="cpu", dataset=bandit)
    for before, after in zip(parameters(model), parameters(loaded), strict=True):
        assert th.equal(before, after)


def test_rlad_cql_save_load_round_trip(bandit: OfflineReplayBuffer, svdd: DeepSVDD, tmp_path: Path) -> None:
    model = make(RLADCQL, bandit, detector=svdd, lagrange_threshold=1.0).learn(5)
    obs = np.random.default_rng(2).uniform(-1, 1, (8, 2)).astype(np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "model.zip")
    assert (tmp_path / "model.detector.pt").exists()
    loaded = RLADCQL.load(tmp_path / "model.zip", env=Bandit(), device="cpu", dataset=bandit)
    assert isinstance(loaded.detector, DeepSVDD)
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], actions)
    assert loaded.log_alpha_prime is not None and loaded.alpha_prime_optimizer is not None
    assert loaded.log_alpha_prime.item() == model.log_alpha_prime.item() != 1.0
    assert loaded.alpha_prime_optimizer.state_dict()["state"][0]["step"] == 5
    assert (loaded.cql_alpha, loaded.cql_n_actions, loaded.actor_learning_rate) == (10.0, 4, 1e-3)
    loaded.learn(3, reset_num_timesteps=False)
    assert loaded.num_timesteps == 8 and loaded._n_updates == 8


def test_update_statistics_are_logged(bandit: OfflineReplayBuffer, tmp_path: Path) -> None:
    model = make(CQL, bandit, lagrange_threshold=1.0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(10, log_interval=10)
    header, row = (tmp_path / "progress.csv").read_text().splitlines()
    values = dict(zip(header.split(","), map(float, row.split(",")), strict=True))
    for key in ("critic_loss", "actor_loss", "cql_gap", "alpha_prime_loss", "mean_q", "ent_coef", "ent_coef_loss"):
        assert math.isfinite(values[f"train/{key}"]), key
    assert values["train/alpha_prime"] == pytest.approx(math.e, rel=0.01)  # ten steps of 1e-3 from log alpha' = 1
    assert values["train/cql_gap"] > 0 and (values["train/learning_rate"], values["train/actor_learning_rate"]) == (1e-3, 1e-3)


def test_data_log_prob_is_sb3s_log_prob(bandit: OfflineReplayBuffer) -> None:
    """The warm start's log pi(a|s) of the dataset's actions, endpoints +-1 included, is SB3's distribution's, bit for bit."""
    model = make(CQL, bandit)
    observations = th.randn(6, 2, generator=th.Generator().manual_seed(0))
    actions = th.tensor([[-1.0], [1.0], [0.0], [0.999], [-0.3], [0.7]])
    mean, log_std, _ = model.actor.get_action_dist_params(observations)
    expected = model.actor.action_dist.proba_distribution(mean, log_std).log_prob(actions).reshape(-1, 1)
    assert th.equal(data_log_prob(model.actor, observations, actions), expected)


def test_the_sampled_actions_run_the_actor_once_per_observation(bandit: OfflineReplayBuffer) -> None:
    """The policy's 2 x cql_n_actions samples per state come from one actor forward pass of the batch's rows."""
    model = make(CQL, bandit)
    model.set_logger(configure(None, []))
    rows_seen = []
    dist_params = model.actor.get_action_dist_params

    def recording(observations: th.Tensor) -> Any:
        rows_seen.append(len(observations))
        return dist_params(observations)

    model.actor.get_action_dist_params = recording
    model.train(1, batch_size=64)
    assert rows_seen and max(rows_seen) == 64, rows_seen
