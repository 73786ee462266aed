"""Offline-to-online fine-tuning: finetune(), the mixed replay buffer, the RLAD terms online, save and resume."""

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
import yaml
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_rlad import train
from sb3_rlad.bc import BC
from sb3_rlad.common.callbacks import OfflineEvalCallback
from sb3_rlad.common.mixed_buffer import MixedReplayBuffer
from sb3_rlad.common.reference_scores import ReferenceScores
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.iql import IQL
from sb3_rlad.rlad import RLADMixin
from sb3_rlad.rlad_sac import RLADSAC
from sb3_rlad.sac import OfflineSAC
from sb3_rlad.td3_bc import TD3BC
from sb3_rlad.zoo.algos import ALGOS

from helpers import Bandit, StepCounter, bandit_dataset, make, small_net

SLUG = "sb3-rlad-pendulum-random-v0"


class TimeLimitedBandit(Bandit):
    """The bandit with episodes of 3 steps, the last one cut by a time limit (truncated, not terminated)."""

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[np.ndarray, dict]:
        self._t = 0
        return super().reset(seed=seed, options=options)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        obs, reward, _, _, info = super().step(action)
        self._t += 1
        return obs, reward, False, self._t == 3, info


def _transition(n_envs: int, reward: float, done: bool, truncated: bool) -> dict[str, Any]:
    return {
        "obs": np.full((n_envs, 2), 0.5, np.float32),
        "next_obs": np.full((n_envs, 2), -0.5, np.float32),
        "action": np.full((n_envs, 1), 0.25, np.float32),
        "reward": np.full(n_envs, reward, np.float32),
        "done": np.full(n_envs, done),
        "infos": [{"TimeLimit.truncated": truncated} for _ in range(n_envs)],
    }


# The mixed replay buffer


def test_a_batch_mixes_offline_and_online_rows_in_the_given_share() -> None:
    th.manual_seed(0)
    buffer = MixedReplayBuffer(bandit_dataset(noise=0.5, n=200), buffer_size=10, offline_fraction=0.25)
    assert buffer.sample(64).rewards.max() <= 0  # no online row yet: the whole batch is offline
    buffer.add(**_transition(1, reward=7.0, done=False, truncated=False))
    batch = buffer.sample(64)
    assert int((batch.rewards == 7.0).sum()) == 48  # 64 - round(0.25 * 64)
    online = batch.rewards[:, 0] == 7.0
    np.testing.assert_array_equal(batch.observations[online].numpy(), 0.5)
    np.testing.assert_array_equal(batch.next_observations[online].numpy(), -0.5)
    np.testing.assert_array_equal(batch.actions[online].numpy(), 0.25)


def test_online_rows_follow_sb3_replay_buffer_semantics() -> None:
    dataset = bandit_dataset(noise=0.5, n=200)
    buffer = MixedReplayBuffer(dataset, buffer_size=3, offline_fraction=0.0, n_envs=2)
    buffer.add(**_transition(2, reward=1.0, done=True, truncated=True))  # a time limit: keeps bootstrapping
    buffer.add(**_transition(2, reward=2.0, done=True, truncated=False))  # wraps around the 3 rows
    assert buffer.full and buffer.pos == 1 and buffer.online_size == 3
    rows = {float(r): float(d) for r, d in zip(buffer._online[:, -2], buffer._online[:, -1], strict=True)}
    assert rows == {1.0: 0.0, 2.0: 1.0}
    assert buffer._online[:, -2].tolist() == [2.0, 1.0, 2.0]


def test_online_rewards_get_the_datasets_reward_transform() -> None:
    dataset = bandit_dataset(noise=0.5, n=200)
    object.__setattr__(dataset.transforms, "reward_scale", 2.0)
    object.__setattr__(dataset.transforms, "reward_bias", -1.0)
    buffer = MixedReplayBuffer(dataset, buffer_size=4, offline_fraction=0.0)
    buffer.add(**_transition(1, reward=3.0, done=False, truncated=False))
    assert float(buffer._online[0, -2]) == 5.0


@pytest.mark.parametrize(("kwargs", "message"), [({"offline_fraction": 1.5}, "offline_fraction must be a number in"),
                                                 ({"offline_fraction": "half"}, "offline_fraction must be a number in"),
                                                 ({"offline_fraction": float("nan")}, "offline_fraction must be"),
                                                 ({"buffer_size": 0}, "buffer_size must be a whole number")])  # fmt: skip
def test_bad_buffer_settings_are_refused(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        MixedReplayBuffer(bandit_dataset(noise=0.5, n=50), **{"buffer_size": 10, **kwargs})


# finetune()


def test_finetune_takes_exactly_the_requested_environment_steps() -> None:
    env = StepCounter(TimeLimitedBandit())
    model = make(OfflineSAC, bandit_dataset(noise=0.5, n=200), env=env, batch_size=32)
    model.learn(20)
    assert env.n_steps == 0 and model.num_timesteps == 20
    model.finetune(30, learning_starts=10, gradient_steps=2)
    assert env.n_steps == 30 and model.online_timesteps == 30 and model.num_timesteps == 50
    assert model._n_updates == 20 + 2 * 20  # updates once more than learning_starts env steps were collected
    assert model.replay_buffer.online_size == 30
    model.finetune(6, train_freq=3)
    assert env.n_steps == 36 and model._n_updates == 60 + 2


def test_finetune_refuses_step_counts_it_cannot_take_exactly() -> None:
    model = make(OfflineSAC, bandit_dataset(noise=0.5, n=100), batch_size=16)
    with pytest.raises(ValueError, match=r"total_timesteps \(10\) must be a multiple of train_freq \* n_envs \(4 \* 1\)"):
        model.finetune(10, train_freq=4)
    with pytest.raises(ValueError, match="total_timesteps must be a whole number >= 1, got 0"):
        model.finetune(0)


@pytest.mark.parametrize(
    ("algo", "arguments", "error", "message"),
    [
        (OfflineSAC, {"train_freq": 4}, ValueError, r"multiple of train_freq \* n_envs \(4 \* 2\)"),
        (OfflineSAC, {"gradient_steps": True}, ValueError, "gradient_steps must be a whole number >= 0, got True"),
        (OfflineSAC, {"buffer_size": 1}, ValueError, r"buffer_size must be a whole number >= n_envs \(2\)"),
        (OfflineSAC, {"penalty_decay_steps": 10}, TypeError, "penalty_decay_steps"),
        (RLADSAC, {"penalty_decay_steps": -1}, ValueError, "penalty_decay_steps must be a whole number >= 0"),
        (RLADSAC, {"online_penalty_scale": 0.5, "offline_fraction": -0.1}, ValueError, "offline_fraction"),
        (BC, {}, NotImplementedError, "BC cannot be fine-tuned online"),
    ],
)
def test_fine_tuning_arguments_are_checked_without_a_model(
    algo: type[OfflineSAC], arguments: dict[str, Any], error: type[Exception], message: str
) -> None:
    """The class checks what finetune() refuses, so that a run's settings are refused before its offline phase."""
    with pytest.raises(error, match=message):
        algo.check_finetune_arguments(10, 2, **arguments)
    if algo is not BC:
        algo.check_finetune_arguments(10, 2, train_freq=5)  # the same call with good values passes


def test_behaviour_cloning_says_it_cannot_be_fine_tuned() -> None:
    model = make(BC, bandit_dataset(noise=0.5, n=100))
    with pytest.raises(NotImplementedError, match="BC cannot be fine-tuned online: behaviour cloning has no reward"):
        model.finetune(10)


@pytest.mark.parametrize("algo", [IQL, TD3BC])
def test_baselines_continue_online_with_their_own_losses(algo: type) -> None:
    model = make(algo, bandit_dataset(noise=0.5, n=200), batch_size=32)
    model.learn(10)
    model.finetune(20)
    assert model.online_timesteps == 20 and model._n_updates == 30
    if algo is TD3BC:  # a deterministic policy explores with TD3's Gaussian noise
        assert isinstance(model.action_noise, NormalActionNoise) and np.allclose(model.action_noise._sigma, 0.1)


def test_evaluations_mark_the_online_phase(tmp_path: Path) -> None:
    model = make(OfflineSAC, bandit_dataset(noise=0.5, n=200), batch_size=32)
    scores = ReferenceScores(-2.0, 0.0, "test")
    evaluation = OfflineEvalCallback(Monitor(Bandit()), reference_scores=scores, n_eval_episodes=2, eval_freq=10,
                                     log_path=str(tmp_path), verbose=0)  # fmt: skip
    model.learn(20, callback=evaluation)
    model.finetune(20, callback=evaluation)
    with np.load(tmp_path / "evaluations.npz") as evaluations:
        assert evaluations["timesteps"].tolist() == [10, 20, 30, 40]
        assert evaluations["online_timesteps"].tolist() == [0, 0, 10, 20]


# The RLAD terms online, save and resume


def _rlad(**kwargs: Any) -> RLADSAC:
    settings: dict[str, Any] = {"detector": "action_density", "detector_kwargs": {"hidden_sizes": (8,), "n_components": 2},
                "detector_fit_kwargs": {"epochs": 2}, "weight_fn": "none", "actor_penalty": 0.1,
                "target_penalty": 0.1, "batch_size": 32}  # fmt: skip
    return make(RLADSAC, bandit_dataset(noise=0.5, n=200), **(settings | kwargs))


def test_penalties_decay_linearly_over_the_given_environment_steps() -> None:
    model = _rlad()
    model.learn(10)
    assert float(model.penalty_scale) == 1.0
    model.finetune(20, penalty_decay_steps=40)
    assert float(model.penalty_scale) == pytest.approx(0.5)
    model.finetune(40)  # the schedule goes on where it was
    assert float(model.penalty_scale) == 0.0
    kept = _rlad()
    kept.learn(10)
    kept.finetune(20)
    assert float(kept.penalty_scale) == 1.0
    floored = _rlad()  # SPOT's schedule: down to a floor, then held there
    floored.learn(10)
    floored.finetune(20, penalty_decay_steps=40, penalty_final_scale=0.75)
    assert float(floored.penalty_scale) == 0.75
    floored.finetune(40)
    assert float(floored.penalty_scale) == 0.75


@pytest.mark.parametrize("bad", [{"penalty_final_scale": 1.5}, {"penalty_final_scale": float("nan")},
                                 {"penalty_final_scale": "0.2"}, {"detector_refit_interval": -1},
                                 {"online_penalty_scale": -0.5}, {"online_penalty_scale": True}])  # fmt: skip
def test_bad_fine_tuning_schedules_are_refused_before_anything_changes(bad: dict[str, Any]) -> None:
    model = _rlad()
    model.learn(10)
    with pytest.raises(ValueError, match=next(iter(bad))):
        model.finetune(20, penalty_decay_steps=40, **bad)
    assert (model.penalty_decay_steps, model.penalty_final_scale, model.detector_refit_interval) == (0, 0.0, 0)
    assert model.finetune_start is None


@pytest.mark.parametrize("online_scale", [0.0, 0.5])
def test_the_penalties_can_be_scaled_down_on_the_online_rows_of_each_batch(tmp_path: Path, online_scale: float) -> None:
    model = _rlad()
    model.learn(10)
    model.finetune(4)
    assert model.online_penalty_scale == 1.0 and model._row_penalty_scales is None
    model.finetune(4, online_penalty_scale=online_scale)
    assert model._penalized_rows == (16 if online_scale == 0 else None)  # the dataset's half of a batch of 32
    assert isinstance(model.replay_buffer, MixedReplayBuffer) and model.detector is not None
    th.manual_seed(0)
    data = model.replay_buffer.sample(32)
    actions = model.actor.action_log_prob(data.observations)[0].detach().requires_grad_(True)
    # Actor penalty: its mean weighted by the rows' shares; the online rows' actions get that share of its gradient
    loss = model.update_terms.actor_loss(th.zeros(32, 1), th.ones(32, 1), data.observations, actions, None)
    z = model.standardized_scores(model.detector.score(data.observations, actions.detach()))
    expected = (z[:16].sum() + online_scale * z[16:].sum()) / (16 + online_scale * 16)
    th.testing.assert_close(loss, model.actor_penalty * expected)
    (gradient,) = th.autograd.grad(loss, actions)
    (full_gradient,) = th.autograd.grad(model.actor_penalty * model.detector.differentiable_score(
        data.observations, actions).mul(model._score_scale).sum(), actions)  # fmt: skip
    shares = th.cat([th.ones(16), th.full((16,), online_scale)]).unsqueeze(1)
    th.testing.assert_close(gradient, full_gradient * shares / shares.sum())
    assert float(gradient[:16].abs().max()) > 0.0
    # Target penalty: the clipped standardized score times the row's share
    _, penalty = model.update_terms.bootstrap(data.next_observations, data.actions)
    assert penalty is not None
    z_next = model.standardized_scores(model.detector.score(data.next_observations, data.actions))
    clipped = z_next.clamp(0.0, model.target_penalty_clip).unsqueeze(1)
    th.testing.assert_close(penalty, model.target_penalty * clipped * shares)
    # Saved with the model, and kept by the next call
    model.save(tmp_path / "model.zip")
    model.save_replay_buffer(tmp_path / "online.pt")
    loaded = RLADSAC.load(tmp_path / "model.zip", env=Bandit(), dataset=model.dataset, device="cpu")
    loaded.load_replay_buffer(tmp_path / "online.pt")
    loaded.finetune(4)
    assert loaded.online_penalty_scale == online_scale and loaded._row_penalty_scales is not None
    th.testing.assert_close(loaded._row_penalty_scales, model._row_penalty_scales)


def test_online_only_batches_that_spare_online_rows_have_no_penalty() -> None:
    model = _rlad()
    model.learn(10)
    model.finetune(4, offline_fraction=0.0, online_penalty_scale=0.0)
    assert model._penalized_rows == 0
    observations = th.zeros(32, 2)
    actions = th.zeros(32, 1, requires_grad=True)
    loss = model.update_terms.actor_loss(-th.full((32, 1), 4.0), th.full((32, 1), 2.0), observations, actions, None)
    assert float(loss) == -2.0  # the objective over its batch mean |Q|, nothing added
    _, penalty = model.update_terms.bootstrap(observations, actions.detach())
    assert penalty is not None and float(penalty.abs().max()) == 0.0


def test_a_saved_fine_tuning_continues_exactly_where_it_stopped(tmp_path: Path) -> None:
    model = _rlad()
    model.learn(10)
    model.finetune(20, penalty_decay_steps=40, buffer_size=50)
    model.save(tmp_path / "model.zip")
    model.save_replay_buffer(tmp_path / "online.pt")
    loaded = RLADSAC.load(tmp_path / "model.zip", env=Bandit(), dataset=model.dataset, device="cpu")
    loaded.load_replay_buffer(tmp_path / "online.pt")
    assert isinstance(loaded.replay_buffer, MixedReplayBuffer) and loaded.replay_buffer.buffer_size == 50
    assert isinstance(model.replay_buffer, MixedReplayBuffer)
    th.testing.assert_close(loaded.replay_buffer._online, model.replay_buffer._online, rtol=0, atol=0)
    assert (loaded.replay_buffer.pos, loaded.online_timesteps, loaded.learning_starts) == (20, 20, 10)
    loaded.finetune(10)
    assert loaded.online_timesteps == 30 and float(loaded.penalty_scale) == pytest.approx(0.25)
    assert loaded.replay_buffer.online_size == 30


def test_the_online_transitions_file_holds_the_added_rows_only(tmp_path: Path) -> None:
    buffer = MixedReplayBuffer(bandit_dataset(noise=0.1, n=20), buffer_size=100_000)
    for _ in range(10):
        buffer.add(**_transition(1, reward=1.0, done=False, truncated=False))
    buffer.save(tmp_path / "online.pt")
    # 10 rows of 7 floats, not the 100,000 preallocated ones (2.8 MB)
    assert (tmp_path / "online.pt").stat().st_size < 10_000
    assert MixedReplayBuffer.load(tmp_path / "online.pt", buffer.dataset).online_size == 10


def test_the_detector_refits_on_the_dataset_and_the_online_transitions(tmp_path: Path) -> None:
    model = _rlad()
    model.learn(10)
    offline_detector = model.detector
    assert offline_detector is not None and offline_detector.fit_metadata["n_samples"] == 200
    model.finetune(20, detector_refit_interval=8, buffer_size=50)  # refits at online steps 8 and 16
    assert model.detector_refits == 2 and model.detector is not offline_detector
    assert type(model.detector) is type(offline_detector) and model.detector.get_params() == offline_detector.get_params()
    assert model.detector.fit_metadata["n_samples"] == 200 + 16
    assert model.detector.dataset_name == offline_detector.dataset_name
    # The standardized score is the refitted detector's
    assert model._score_median == model.detector.calibration_stats["median"]
    model.save(tmp_path / "model.zip")
    model.save_replay_buffer(tmp_path / "online.pt")
    loaded = RLADSAC.load(tmp_path / "model.zip", env=Bandit(), dataset=model.dataset, device="cpu")
    assert loaded.detector is not None and loaded.detector.fit_metadata["n_samples"] == 216  # the refitted one's file
    loaded.load_replay_buffer(tmp_path / "online.pt")
    loaded.finetune(10)  # the schedule goes on: a refit at online step 24, on the 24 transitions then held
    assert loaded.detector_refits == 3 and loaded.detector.fit_metadata["n_samples"] == 200 + 24
    loaded.finetune(2, detector_refit_interval=8)  # due at online step 32, the call's last: left to the next call
    assert loaded.detector_refits == 3
    loaded.finetune(2)  # its first step (online step 33) refits
    assert loaded.detector_refits == 4 and loaded.detector.fit_metadata["n_samples"] == 200 + 33


def test_detector_refits_are_refused_outside_fine_tuning_and_with_a_bad_interval() -> None:
    model = _rlad()
    model.learn(4)
    with pytest.raises(ValueError, match="holds no online transitions: refit the detector while fine-tuning"):
        model.refit_detector()
    with pytest.raises(ValueError, match="detector_refit_interval must be a whole number >= 0, got -5"):
        model.finetune(4, detector_refit_interval=-5)


def test_online_transitions_of_another_dataset_are_refused(tmp_path: Path) -> None:
    model = make(OfflineSAC, bandit_dataset(noise=0.5, n=100), batch_size=16)
    model.finetune(4)
    model.save_replay_buffer(tmp_path / "online.pt")
    other = make(OfflineSAC, bandit_dataset(noise=0.5, n=100), batch_size=16)
    other.dataset.dataset_name = "another"
    with pytest.raises(ValueError, match=r"online.pt was collected beside arrays, not another"):
        other.load_replay_buffer(tmp_path / "online.pt")


@pytest.mark.parametrize(
    ("entry", "value", "message"),
    [
        ("transitions", [[0.0]], "its 'transitions' entry is list, not Tensor"),
        ("buffer_size", None, "its 'buffer_size' entry is NoneType, not int"),
        ("pos", 1_000, "position 1000 lies outside its buffer of 64 rows"),
    ],
)
def test_a_malformed_online_transitions_file_is_refused(tmp_path: Path, entry: str, value: Any, message: str) -> None:
    model = make(OfflineSAC, bandit_dataset(noise=0.5, n=100), batch_size=16)
    model.finetune(4, buffer_size=64)
    model.save_replay_buffer(tmp_path / "online.pt")
    state = th.load(tmp_path / "online.pt", weights_only=True)
    th.save({**state, entry: value}, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match=re.escape(f"bad.pt: {message}")):
        model.load_replay_buffer(tmp_path / "bad.pt")


# The command line


@pytest.fixture
def pendulum() -> None:
    make_pendulum_dataset(n_steps=2000, seed=0)


def _cli(tmp_path: Path, *extra: str) -> list[str]:
    conf = tmp_path / "tiny.yml"
    conf.write_text(yaml.safe_dump({"default": {
        "n_timesteps": 1000, "policy": "MlpPolicy", "batch_size": 64, "policy_kwargs": "dict(net_arch=[32, 32])",
        "finetune_kwargs": {"offline_fraction": 0.25, "learning_starts": 20},
    }}))  # fmt: skip
    return ["--algo", "sac", "--env", PENDULUM_DATASET_ID, "-n", "200", "--eval-freq", "100", "--eval-episodes", "2",
            "-f", str(tmp_path / "logs"), "--seed", "0", "--verbose", "0", "-conf", str(conf), *extra]  # fmt: skip


def _without_conf(argv: list[str]) -> list[str]:
    """:return: ``argv`` without ``-conf FILE`` (``-i`` keeps the agent's own hyperparameters)"""
    at = argv.index("-conf")
    return argv[:at] + argv[at + 2 :]


def test_the_cli_fine_tunes_after_the_offline_phase_in_the_same_run(tmp_path: Path, pendulum: None) -> None:
    folder = train.main(_cli(tmp_path, "--finetune-steps", "200", "--save-freq", "150"))
    with np.load(folder / "evaluations.npz") as evaluations:
        assert evaluations["timesteps"].tolist() == [100, 200, 300, 400]
        assert evaluations["online_timesteps"].tolist() == [0, 0, 100, 200]
    config = yaml.safe_load((folder / "config.yml").read_text())
    assert config["finetune_steps"] == 200 and config["finetune_kwargs"] == {"offline_fraction": 0.25, "learning_starts": 20}
    model = OfflineSAC.load(folder / f"{SLUG}.zip", device="cpu")
    assert (model.finetune_start, model.online_timesteps, model._n_updates) == (200, 200, 200 + 180)
    assert (folder / f"{SLUG}.online.pt").is_file() and (folder / "rl_model_300_steps.online.pt").is_file()


def test_an_interrupted_fine_tuning_resumes_from_its_checkpoint_with_its_online_transitions(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, pendulum: None
) -> None:
    """The checkpoint of env step 300 holds 99 transitions: SB3 calls the callbacks before it stores the step's."""
    argv = _cli(tmp_path, "--finetune-steps", "200", "--save-freq", "150")
    real_finetune = OfflineSAC.finetune

    def crash_after_a_checkpoint(model: OfflineSAC, total_timesteps: int, **kwargs: Any) -> OfflineSAC:
        real_finetune(model, 100, **kwargs)  # reaches the checkpoint at step 300 (100 online steps)
        raise KeyboardInterrupt

    monkeypatch.setattr(OfflineSAC, "finetune", crash_after_a_checkpoint)
    with pytest.raises(KeyboardInterrupt):
        train.main(argv)
    monkeypatch.setattr(OfflineSAC, "finetune", real_finetune)
    loaded: list[int] = []
    real_load = OfflineSAC.load_replay_buffer

    def load_and_count(model: OfflineSAC, path: Path) -> None:
        real_load(model, path)
        assert isinstance(model.replay_buffer, MixedReplayBuffer)
        loaded.append(model.replay_buffer.online_size)

    monkeypatch.setattr(OfflineSAC, "load_replay_buffer", load_and_count)
    folder = train.main(argv)
    assert loaded == [99]
    model = OfflineSAC.load(folder / f"{SLUG}.zip", device="cpu")
    assert model.online_timesteps == 200 and model.num_timesteps == 400


def test_a_trained_agent_is_fine_tuned_only(tmp_path: Path, pendulum: None, capsys: pytest.CaptureFixture) -> None:
    first = train.main(_cli(tmp_path))
    argv = _without_conf(_cli(tmp_path, "-i", str(first / f"{SLUG}.zip"), "--finetune-steps", "100"))
    at = argv.index("-n")
    folder = train.main(argv[:at] + argv[at + 2 :])  # no -n: no more gradient steps offline
    model = OfflineSAC.load(folder / f"{SLUG}.zip", device="cpu")
    assert (model.finetune_start, model.online_timesteps) == (200, 100)
    # with -n, the agent first trains offline for that many more gradient steps
    folder = train.main(argv)
    model = OfflineSAC.load(folder / f"{SLUG}.zip", device="cpu")
    assert (model.finetune_start, model.online_timesteps) == (400, 100)
    # -params may set the fine-tuning's arguments, and only those
    folder = train.main([*argv[:at], *argv[at + 2 :], "-params", "finetune_kwargs:dict(offline_fraction=0.0)"])
    assert yaml.safe_load((folder / "config.yml").read_text())["finetune_kwargs"] == {"offline_fraction": 0.0}
    with pytest.raises(SystemExit):
        train.main([*argv, "-params", "batch_size:32"])
    assert "-params can only set finetune_kwargs (the arguments of its fine-tuning), not batch_size" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--algo", "bc", "--finetune-steps", "10"], "bc cannot be fine-tuned online"),
        (["--finetune-steps", "-3"], "--finetune-steps must be a number of environment steps >= 0"),
        # values finetune() refuses, before the offline phase rather than after it
        (
            ["--finetune-steps", "10", "-params", "finetune_kwargs:dict(offline_fraction=1.5)"],
            "finetune_kwargs of sac: offline_fraction must be a number in [0, 1], got 1.5",
        ),
        (
            ["--finetune-steps", "10", "-params", "finetune_kwargs:dict(train_freq=4)"],
            "total_timesteps (10) must be a multiple of train_freq * n_envs (4 * 1)",
        ),
        (
            ["--algo", "rlad_sac", "--finetune-steps", "10", "-params", "finetune_kwargs:dict(online_penalty_scale=2)"],
            "finetune_kwargs of rlad_sac: online_penalty_scale must be a number in [0, 1], got 2",
        ),
    ],
)
def test_the_cli_refuses_fine_tuning_it_cannot_do(
    tmp_path: Path, capsys: pytest.CaptureFixture, extra: list[str], message: str
) -> None:
    argv = _cli(tmp_path, *extra)
    if "bc" in extra or "rlad_sac" in extra:
        argv = _without_conf(argv)
    with pytest.raises(SystemExit) as exit_info:
        train.main(argv)
    assert exit_info.value.code == 2 and message in capsys.readouterr().err
    assert not list((tmp_path / "logs").rglob("config.yml"))


@pytest.mark.parametrize("name", sorted(ALGOS))
def test_every_algorithm_is_fine_tuned_or_says_why_not(name: str) -> None:
    algo = ALGOS[name]
    net = {"crossq": {"net_arch": [16, 16]}, "tqc": small_net(n_quantiles=5)}
    kwargs: dict[str, Any] = {"policy_kwargs": next((v for k, v in net.items() if k in name), small_net()), "batch_size": 16}
    if issubclass(algo, RLADMixin):
        kwargs |= {"detector": "action_density", "detector_kwargs": {"hidden_sizes": (8,), "n_components": 2},
                   "detector_fit_kwargs": {"epochs": 1}}  # fmt: skip
    model = make(algo, bandit_dataset(noise=0.5, n=200), **kwargs)
    model.learn(5)
    if algo.finetune_blocker is not None:
        with pytest.raises(NotImplementedError, match="cannot be fine-tuned online"):
            model.finetune(8)
        return
    model.finetune(8)
    assert model.online_timesteps == 8 and model._n_updates == 13 and model.replay_buffer.online_size == 8


def test_offline_learn_after_fine_tuning_is_refused_until_the_dataset_is_set_again() -> None:
    model = make(OfflineSAC, bandit_dataset(noise=0.5, n=100), batch_size=16)
    model.finetune(4)
    with pytest.raises(ValueError, match=r"is being fine-tuned: continue with finetune\(\), or call set_dataset\(\)"):
        model.learn(4)
    model.set_dataset(model.dataset)
    model.learn(4, reset_num_timesteps=False)
    assert model._n_updates == 8 and not isinstance(model.replay_buffer, MixedReplayBuffer)


def test_a_vectorized_env_collects_into_the_online_buffer() -> None:
    envs = [StepCounter(Bandit()) for _ in range(2)]
    model = make(OfflineSAC, bandit_dataset(noise=0.5, n=100), batch_size=16)
    model.finetune(8, env=DummyVecEnv([lambda env=env: env for env in envs]))  # type: ignore[misc]
    assert [env.n_steps for env in envs] == [4, 4] and model.online_timesteps == 8
    assert isinstance(model.replay_buffer, MixedReplayBuffer) and model.replay_buffer.online_size == 8
    with pytest.raises(ValueError, match=r"total_timesteps \(5\) must be a multiple of train_freq \* n_envs \(1 \* 2\)"):
        model.finetune(5)
