"""BC, GaussianBC and TD3BC: learning tests with known answers, save/load, and no env steps during offline learn()."""

from pathlib import Path

import numpy as np
import pytest
import torch as th

from sb3_rlad import BC, TD3BC
from sb3_rlad.bc import GaussianBC

from helpers import BEHAVIOUR, BEST, Bandit, StepCounter, bandit_dataset, make, policy_error


def test_bc_recovers_a_linear_behaviour() -> None:
    model = make(BC, bandit_dataset(noise=0.0))
    untrained = policy_error(model, BEHAVIOUR)
    model.learn(1500)
    error = policy_error(model, BEHAVIOUR)
    assert error < 0.02 * untrained and error < 2e-3, (untrained, error)
    assert policy_error(model, BEST) > 0.1  # it clones the data, not the reward's optimum
    # The policy is the actor alone: no critic is built
    assert sum(p.numel() for p in model.policy.parameters()) == sum(p.numel() for p in model.actor.parameters())


def test_gaussian_bc_recovers_the_behaviour_mean_and_std() -> None:
    model = make(GaussianBC, bandit_dataset(noise=0.1), learning_rate=3e-3)
    model.learn(1000)
    assert policy_error(model, BEHAVIOUR) < 2e-3
    assert model.actor.clamped_log_std().exp().item() == pytest.approx(0.1, rel=0.15)
    obs = np.random.default_rng(1).uniform(-1, 1, (2000, 2)).astype(np.float32)
    sampled, _ = model.predict(obs, deterministic=False)
    assert np.std(sampled - obs @ BEHAVIOUR) == pytest.approx(0.1, rel=0.15)
    assert sum(p.numel() for p in model.policy.parameters()) == sum(p.numel() for p in model.actor.parameters())


@pytest.mark.parametrize(("alpha", "follows", "ignores"), [(1e4, BEST, BEHAVIOUR), (1e-6, BEHAVIOUR, BEST)])
def test_td3bc_alpha_moves_from_td3_to_bc(alpha: float, follows: np.ndarray, ignores: np.ndarray) -> None:
    """Huge alpha: TD3 (the reward's optimum, away from the data); alpha -> 0: BC (the data's actions)."""
    model = make(TD3BC, bandit_dataset(noise=0.5), alpha=alpha)
    model.learn(2000)
    assert policy_error(model, follows) < 0.02
    assert policy_error(model, ignores) > 0.2


def test_td3bc_defaults_are_the_papers() -> None:
    model = TD3BC("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5), device="cpu")
    assert (model.alpha, model.learning_rate, model.batch_size, model.policy_delay) == (2.5, 3e-4, 256, 2)
    assert (model.target_policy_noise, model.target_noise_clip, model.tau, model.gamma) == (0.2, 0.5, 0.005, 0.99)
    assert model.policy_kwargs["net_arch"] == [256, 256]
    assert not hasattr(model, "detector") and "weight_fn" not in vars(model)
    with pytest.raises(TypeError, match="weight_fn"):
        TD3BC("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5), device="cpu", weight_fn="inverse")


@pytest.mark.parametrize("algo", [BC, GaussianBC, TD3BC])
def test_learn_never_steps_the_env_and_save_load_round_trips(algo: type[BC] | type[TD3BC], tmp_path: Path) -> None:
    env = StepCounter(Bandit())
    dataset = bandit_dataset(noise=0.5, n=500)
    model = make(algo, dataset, env)
    model.learn(20)
    assert env.n_steps == 0 and model.num_timesteps == 20
    obs = np.random.default_rng(2).uniform(-1, 1, (8, 2)).astype(np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "model.zip")
    assert not (tmp_path / "model.detector.pt").exists()
    loaded = algo.load(tmp_path / "model.zip", env=Bandit(), device="cpu", dataset=dataset)
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], actions)
    for before, after in zip(model.policy.state_dict().values(), loaded.policy.state_dict().values(), strict=True):
        assert th.equal(before, after)
    loaded.learn(4, reset_num_timesteps=False)  # training continues on the dataset
    assert loaded.num_timesteps == 24
