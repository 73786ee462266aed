"""benchmarks/peers.py, the parts that run without the d3rlpy venv: dataset export, configs, policy, verdicts, table."""

import sys
from pathlib import Path
from typing import Any

import minari
import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.zoo.config import resolve_hyperparams

sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
import peers


def d3rlpy_transitions(arrays: dict[str, np.ndarray]) -> tuple[np.ndarray, ...]:
    """
    The transitions d3rlpy's MDPDataset makes of the arrays (EpisodeGenerator + BasicTransitionPicker): episodes end
    at ``terminals | timeouts``; a terminated one has ``size`` transitions (zero next observation after the last),
    another ``size - 1``; a next observation is the episode's following row.

    :return: observations, actions, rewards, next observations, terminals
    """
    ends = np.flatnonzero((arrays["terminals"] + arrays["timeouts"]) > 0) + 1
    rows: list[tuple[Any, ...]] = []
    for start, end in zip(np.concatenate(([0], ends[:-1])), ends, strict=True):
        terminated = bool(arrays["terminals"][end - 1])
        for index in range(start, end if terminated else end - 1):
            last = terminated and index == end - 1
            next_observation = np.zeros_like(arrays["observations"][index]) if last else arrays["observations"][index + 1]
            rows.append((arrays["observations"][index], arrays["actions"][index], arrays["rewards"][index],
                         next_observation, float(last)))  # fmt: skip
    return tuple(np.array(column) for column in zip(*rows, strict=True))


def mixed_buffer(**transforms: Any) -> OfflineReplayBuffer:
    """Episodes of 3 (terminated), 4 (truncated) and 2 (unfinished) steps, actions in [-2, 2]."""
    rng = np.random.default_rng(0)
    lengths, n = (3, 4, 2), 9
    observations = np.empty((n, 2), dtype=np.float32)
    next_observations = np.empty_like(observations)
    row = 0
    for length in lengths:
        states = rng.normal(size=(length + 1, 2)).astype(np.float32)
        observations[row : row + length], next_observations[row : row + length] = states[:-1], states[1:]
        row += length
    terminations, truncations = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    terminations[2], truncations[6] = True, True
    return OfflineReplayBuffer.from_arrays(
        observations=observations,
        next_observations=next_observations,
        actions=rng.uniform(-2, 2, size=(n, 1)),
        rewards=rng.normal(size=n),
        terminations=terminations,
        truncations=truncations,
        observation_space=spaces.Box(-np.inf, np.inf, (2,), np.float32),
        action_space=spaces.Box(-2, 2, (1,), np.float32),
        device="cpu",
        **transforms,
    )


@pytest.mark.parametrize("transforms", [{}, {"normalize_observations": True, "reward_scale": 0.5}])
def test_export_keeps_every_transition(transforms: dict[str, Any]) -> None:
    buffer = mixed_buffer(**transforms)
    arrays = peers.d3rlpy_arrays(buffer)
    assert len(arrays["rewards"]) == 9 + 2  # the truncated and the unfinished episode get their last next observation
    observations, actions, rewards, next_observations, terminals = d3rlpy_transitions(arrays)
    assert int(arrays["n_transitions"]) == len(rewards) == 9
    np.testing.assert_array_equal(observations, buffer.observations.numpy())
    np.testing.assert_array_equal(actions, buffer.actions.numpy())
    np.testing.assert_array_equal(rewards, buffer.rewards.numpy()[:, 0])
    np.testing.assert_array_equal(terminals, buffer.dones.numpy()[:, 0])
    live = terminals == 0
    np.testing.assert_array_equal(next_observations[live], buffer.next_observations.numpy()[live])
    assert np.abs(actions).max() <= 1.0 < buffer.stats.action_max.max() * 2  # stored scaled from [-2, 2] to [-1, 1]


def test_export_of_a_minari_dataset_keeps_the_action_scaling() -> None:
    make_pendulum_dataset(n_steps=400, seed=0)
    buffer = OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, "cpu", normalize_observations=True)
    arrays = peers.d3rlpy_arrays(buffer)
    observations, actions, _, next_observations, terminals = d3rlpy_transitions(arrays)
    assert len(observations) == buffer.buffer_size == 400 and not terminals.any()
    np.testing.assert_array_equal(next_observations, buffer.next_observations.numpy())
    raw_actions = np.concatenate([episode.actions for episode in minari.load_dataset(PENDULUM_DATASET_ID)])
    np.testing.assert_allclose(actions, raw_actions / 2.0, atol=1e-6)  # Pendulum's [-2, 2] -> [-1, 1]


def test_export_refuses_next_observations_that_skip_a_step() -> None:
    buffer = mixed_buffer()
    buffer.next_observations[0] += 1.0  # a view of the buffer's storage
    with pytest.raises(ValueError, match="next observation"):
        peers.d3rlpy_arrays(buffer)


def test_d3rlpy_configs_follow_our_hyperparameters() -> None:
    hyperparams = resolve_hyperparams("td3_bc", "mini-d4rl/hopper/medium-v0", overrides={
        "n_timesteps": 100, "alpha": 1.5, "policy_delay": 3, "learning_rate": 1e-4,
        "policy_kwargs": {"net_arch": {"pi": [64], "qf": [32, 32]}}})  # fmt: skip
    name, kwargs = peers.td3_bc_config(hyperparams)
    assert name == "TD3PlusBCConfig"
    assert kwargs["alpha"] == 1.5 and kwargs["update_actor_interval"] == 3 and kwargs["batch_size"] == 256
    assert kwargs["actor_learning_rate"] == kwargs["critic_learning_rate"] == 1e-4
    assert kwargs["target_smoothing_sigma"] == 0.2 and kwargs["target_smoothing_clip"] == 0.5
    assert kwargs["actor_encoder_factory"] == [64] and kwargs["critic_encoder_factory"] == [32, 32]
    _, bc_kwargs = peers.bc_config({"learning_rate": 3e-4, "batch_size": 256, "policy_kwargs": None})
    assert bc_kwargs["encoder_factory"] == [256, 256] and bc_kwargs["policy_type"] == "deterministic"
    with pytest.raises(ValueError, match="activation_fn must be ReLU"):
        peers.hidden_units({"policy_kwargs": {"activation_fn": "Tanh"}}, "pi")
    with pytest.raises(ValueError, match="learning_rate must be a constant"):
        peers.learning_rate({"learning_rate": "lin_3e-4"})


def test_torchscript_policy_rescales_actions_to_the_env_bounds(tmp_path: Path) -> None:
    class Half(th.nn.Module):
        def forward(self, observation: th.Tensor) -> th.Tensor:
            return th.tanh(observation[:, :1]) * 0 + 0.5

    th.jit.trace(Half(), th.zeros(1, 3)).save(str(tmp_path / "policy.pt"))
    action_space = spaces.Box(np.array([-2.0], np.float32), np.array([4.0], np.float32))
    policy = peers.TorchScriptPolicy(tmp_path / "policy.pt", action_space)
    actions, state = policy.predict(np.zeros((2, 3)))
    np.testing.assert_allclose(actions, [[2.5], [2.5]])  # 0.5 in [-1, 1] is 2.5 in [-2, 4]
    assert state is None


def test_within_spread_rule() -> None:
    assert peers.within_spread([50.0, 54.0], [48.0, 56.0])  # 52 in 52 +- 4
    assert peers.within_spread([56.0], [48.0, 56.0])  # the bound is inside
    assert not peers.within_spread([57.0, 57.0], [48.0, 56.0])
    assert not peers.within_spread([40.0], [48.0, 56.0])
    assert peers.within_spread([3.0], [3.0]) and not peers.within_spread([3.1], [3.0])  # one seed: a point


def result(side: str, algo: str, seed: int, score: float, speed: float) -> dict[str, Any]:
    return {"side": side, "algo": algo, "dataset": "d", "seed": seed, "score": score, "steps_per_s": speed}


def test_comparison_table_and_markdown() -> None:
    results = [result("ours", "td3_bc", 0, 50.0, 300.0), result("ours", "td3_bc", 1, 54.0, 100.0),
               result("d3rlpy", "td3_bc", 0, 40.0, 100.0), result("d3rlpy", "td3_bc", 1, 60.0, 100.0),
               result("ours", "bc", 0, 10.0, 500.0)]  # fmt: skip
    table = peers.comparison_table(results)
    assert list(table["algo"]) == ["td3_bc"]  # bc has no d3rlpy run
    row = table.iloc[0]
    assert (row.ours_mean, row.ours_std, row.d3rlpy_mean, row.d3rlpy_std) == (52.0, 2.0, 50.0, 10.0)
    assert row.within_spread and row.speed_ratio == 2.0 and row.ours_seeds == 2
    lines = peers.markdown(table).splitlines()
    assert lines[2] == "| d | td3_bc | 52.0 ± 2.0 | 50.0 ± 10.0 | yes | 200 | 100 | 2.00 |"


def test_unregistered_algorithms_are_skipped_with_a_note(capsys: pytest.CaptureFixture[str]) -> None:
    assert peers.registered(["td3_bc", "not_there", "rlad_sac"]) == ["td3_bc"]
    out = capsys.readouterr().out
    assert "Skipping not_there: not registered" in out and "Skipping rlad_sac: no d3rlpy counterpart" in out


def test_sac_based_configs_map_the_entropy_and_the_conservative_coefficients() -> None:
    cql = {"batch_size": 256, "gamma": 0.99, "tau": 0.005, "policy_kwargs": None, "ent_coef": "auto_0.1",
           "learning_rate": 3e-4, "actor_learning_rate": 3e-5, "cql_alpha": 5.0, "cql_n_actions": 10,
           "backup_entropy": False, "bc_steps": 0, "lagrange_threshold": None}  # fmt: skip
    _, fixed = peers.cql_config(cql)
    assert fixed["conservative_weight"] == 5.0 and fixed["alpha_learning_rate"] == 0.0 and fixed["initial_alpha"] == 1.0
    assert fixed["initial_temperature"] == 0.1 and fixed["temp_learning_rate"] == 3e-5
    _, lagrange = peers.cql_config({**cql, "lagrange_threshold": 5.0, "ent_coef": 0.0})
    assert lagrange["alpha_threshold"] == 5.0 and lagrange["alpha_learning_rate"] == 3e-4
    assert lagrange["initial_alpha"] == pytest.approx(np.e)  # log alpha' starts at 1
    assert lagrange["initial_temperature"] == 1e-20 and lagrange["temp_learning_rate"] == 0.0  # no entropy term
    with pytest.raises(ValueError, match="bc_steps"):
        peers.cql_config({**cql, "bc_steps": 10})
    with pytest.raises(ValueError, match="target_entropy"):
        peers.cql_config({**cql, "target_entropy": -1.0})


def test_rebrac_config_follows_the_zoo_entry_with_a_layer_norm_critic() -> None:
    hyperparams = resolve_hyperparams("rebrac", "mini-d4rl/hopper/medium-replay-v0", overrides={"n_timesteps": 100})
    name, kwargs = peers.rebrac_config(hyperparams)
    assert name == "ReBRACConfig"
    assert (kwargs["actor_beta"], kwargs["critic_beta"]) == (0.05, 0.5)
    assert kwargs["batch_size"] == 1024 and kwargs["actor_learning_rate"] == kwargs["critic_learning_rate"] == 1e-3
    assert kwargs["actor_encoder_factory"] == [256, 256, 256]
    assert kwargs["critic_encoder_factory"] == {"hidden_units": [256, 256, 256], "use_layer_norm": True}
    assert kwargs["update_actor_interval"] == 2 and kwargs["target_smoothing_clip"] == 0.5
    with pytest.raises(ValueError, match="normalize_q"):
        peers.rebrac_config({**hyperparams, "normalize_q": False})


def test_speed_table_compares_every_variant_with_d3rlpy(tmp_path: Path) -> None:
    rows = [{"algo": "rebrac", "dataset": "d", "variant": variant, "steps_per_s": speed}
            for variant, speed in (("ours, eager", 12.0), ("ours, compiled", 15.0), ("d3rlpy", 10.0))]  # fmt: skip
    text = peers.write_speed_table(rows, tmp_path, "budget")
    assert "| d | rebrac | ours, compiled | 15.0 | 1.50 |" in text.splitlines()
    assert (tmp_path / "peers_speed.md").read_text() == text and (tmp_path / "peers_speed.json").is_file()
