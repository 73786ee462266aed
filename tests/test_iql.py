"""IQL: the expectile loss, learning tests with known answers, the actor's schedule, save/load, no env steps."""

import json
import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_rlad import OfflineReplayBuffer
from sb3_rlad.bc import GaussianBC
from sb3_rlad.common.update_monitor import DivergenceError
from sb3_rlad.iql import IQL
from sb3_rlad.iql.iql import expectile_loss

from helpers import (
    ACTION_SPACE,
    BEHAVIOUR,
    BEST,
    OBS_SPACE,
    Bandit,
    StepCounter,
    bandit_dataset,
    make,
    policy_error,
    small_net,
)


def test_expectile_loss_weighs_residuals_asymmetrically() -> None:
    diff = th.randn(1000, 1, generator=th.Generator().manual_seed(0))
    assert expectile_loss(diff, 0.5).item() == pytest.approx(0.5 * (diff**2).mean().item())  # half the MSE
    # Q above V (V too low) weighs expectile, Q below V weighs 1 - expectile
    assert expectile_loss(th.tensor([[2.0]]), 0.7).item() == pytest.approx(0.7 * 4)
    assert expectile_loss(th.tensor([[-2.0]]), 0.7).item() == pytest.approx(0.3 * 4)


@pytest.mark.parametrize("expectile", [0.5, 0.7, 0.999])
def test_minimizing_the_expectile_loss_gives_the_expectile(expectile: float) -> None:
    """For Q-values 0 and 1, the tau-expectile is tau: 0.5 the mean, tau -> 1 the largest Q-value."""
    q_values = th.tensor([[0.0], [1.0]])
    candidates = th.linspace(0, 1, 1001)
    losses = th.stack([expectile_loss(q_values - v, expectile) for v in candidates])
    assert candidates[losses.argmin()].item() == pytest.approx(expectile, abs=1e-3)


def test_iql_recovers_the_better_actions_of_mixed_data() -> None:
    """Half the data acts well, half badly: BC clones the mixture, IQL's advantage weights pick the good half."""
    dataset = bandit_dataset(noise=0.1, good_fraction=0.5)
    bc = make(GaussianBC, dataset, learning_rate=3e-3).learn(1000)
    iql = make(IQL, dataset, learning_rate=3e-3).learn(1000)
    assert policy_error(iql, BEST) < 0.2 * policy_error(bc, BEST) and policy_error(iql, BEST) < 0.03
    assert policy_error(iql, BEHAVIOUR) > 0.25


def test_iql_bootstraps_q_and_v_with_gamma() -> None:
    """Reward 1 forever: Q = V = 1 / (1 - gamma) = 2 for gamma 0.5, whatever the action."""
    n = 2000
    rng = np.random.default_rng(0)
    obs, next_obs = rng.uniform(-1, 1, (2, n, 2)).astype(np.float32)
    actions = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
    dataset = OfflineReplayBuffer.from_arrays(
        observations=obs, actions=actions, rewards=np.ones(n), next_observations=next_obs,
        terminations=np.zeros(n, bool), truncations=np.zeros(n, bool),
        observation_space=OBS_SPACE, action_space=ACTION_SPACE, device="cpu",
    )  # fmt: skip
    model = make(IQL, dataset, learning_rate=3e-3, gamma=0.5, tau=0.05).learn(600)
    with th.no_grad():
        q_values = th.cat(model.critic(th.as_tensor(obs), th.as_tensor(actions)), dim=1)
        values = model.value(th.as_tensor(obs))
    np.testing.assert_allclose(q_values.numpy(), 2.0, atol=0.05)
    np.testing.assert_allclose(values.numpy(), 2.0, atol=0.05)


def test_iql_with_beta_0_is_gaussian_bc() -> None:
    """Every advantage weight is 1: the actor takes exactly GaussianBC's steps on the same batches."""
    dataset = bandit_dataset(noise=0.5, n=500)
    actors = []
    runs: list[tuple[type, dict[str, Any]]] = [(GaussianBC, {}), (IQL, {"beta": 0.0, "actor_lr_schedule": "constant"})]
    for algo, kwargs in runs:
        model = make(algo, dataset, **kwargs)
        th.manual_seed(1)  # the same batches (IQL's set-up drew more random numbers for its critics)
        actors.append(model.learn(30).actor.state_dict())
    for bc_param, iql_param in zip(actors[0].values(), actors[1].values(), strict=True):
        assert th.equal(bc_param, iql_param)


class LearningRates(BaseCallback):
    """Records the learning rates of the actor, the critics and V at every step."""

    def _on_step(self) -> bool:
        optimizers = (self.model.actor.optimizer, self.model.critic.optimizer, self.model.value.optimizer)  # type: ignore[attr-defined]
        self.rates = [*getattr(self, "rates", []), [optimizer.param_groups[0]["lr"] for optimizer in optimizers]]
        return True


@pytest.mark.parametrize("schedule", ["cosine", "constant"])
def test_the_actor_learning_rate_decays_along_a_cosine_to_zero(schedule: str) -> None:
    n_steps, learning_rate = 40, 1e-3
    model = make(IQL, bandit_dataset(noise=0.5, n=500), learning_rate=learning_rate, actor_lr_schedule=schedule)
    rates = LearningRates()
    model.learn(n_steps, callback=rates)
    actor, critic, value = np.array(rates.rates).T
    decay = [0.5 * (1 + math.cos(math.pi * step / n_steps)) for step in range(n_steps)]
    np.testing.assert_allclose(actor, learning_rate * (np.array(decay) if schedule == "cosine" else 1), rtol=1e-6)
    np.testing.assert_allclose([critic, value], learning_rate)
    if schedule == "cosine":
        assert actor[-1] < 1e-2 * learning_rate and actor[n_steps // 2] == pytest.approx(learning_rate / 2)


def test_iql_defaults_are_the_papers() -> None:
    dataset = bandit_dataset(noise=0.5, n=500)
    model = IQL("MlpPolicy", Bandit(), dataset=dataset, device="cpu")
    assert (model.expectile, model.beta, model.max_weight, model.actor_lr_schedule) == (0.7, 3.0, 100.0, "cosine")
    assert (model.learning_rate, model.batch_size, model.tau, model.gamma) == (3e-4, 256, 0.005, 0.99)
    assert model.policy.net_arch == [256, 256] and model.policy.n_critics == 2
    assert (model.actor.log_std_min, model.actor.log_std_max) == (-5.0, 2.0)
    assert not hasattr(model, "detector") and "weight_fn" not in vars(model)
    bad_settings: list[tuple[dict[str, Any], str]] = [
        ({"expectile": 1.0}, "expectile"),
        ({"actor_lr_schedule": "linear"}, "actor_lr_schedule"),
    ]
    for bad, match in bad_settings:
        with pytest.raises(ValueError, match=match):
            IQL("MlpPolicy", Bandit(), dataset=dataset, device="cpu", **bad)
    with pytest.raises(TypeError, match="weight_fn"):
        IQL("MlpPolicy", Bandit(), dataset=dataset, device="cpu", weight_fn="inverse")


def test_divergence_guard_watches_the_q_values() -> None:
    model = make(IQL, bandit_dataset(noise=0.5, n=500), max_abs_q=1e-4, divergence_check_interval=1)
    with pytest.raises(DivergenceError, match="max_abs_q"):
        model.learn(10)


def test_learn_never_steps_the_env_and_save_load_round_trips(tmp_path: Path) -> None:
    env = StepCounter(Bandit())
    dataset = bandit_dataset(noise=0.5, n=500)
    model = make(IQL, dataset, env, policy_kwargs=small_net(log_std_init=-1.0))
    model.learn(20)
    assert env.n_steps == 0 and model.num_timesteps == 20
    obs = np.random.default_rng(2).uniform(-1, 1, (8, 2)).astype(np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "model.zip")
    with zipfile.ZipFile(tmp_path / "model.zip") as archive:
        saved_fields = set(json.loads(archive.read("data")))
    assert not {"detector_name", "detector_kwargs", "weight_fn", "w_max", "actor_penalty"} & saved_fields
    assert not (tmp_path / "model.detector.pt").exists()
    loaded = IQL.load(tmp_path / "model.zip", env=Bandit(), device="cpu", dataset=dataset)
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], actions)
    for before, after in zip(model.policy.state_dict().values(), loaded.policy.state_dict().values(), strict=True):
        assert th.equal(before, after)
    assert loaded.actor.log_std_init == -1.0
    for name in ("actor", "critic", "value"):
        saved = getattr(model, name).optimizer.state_dict()["state"]
        restored = getattr(loaded, name).optimizer.state_dict()["state"]
        assert all(th.equal(saved[i]["exp_avg"], restored[i]["exp_avg"]) for i in saved)
    loaded.learn(4, reset_num_timesteps=False)  # training continues on the dataset
    assert loaded.num_timesteps == 24
