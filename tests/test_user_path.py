"""What a user does first: the plain constructor, a model on the raw environment, an SB3 replay buffer as data."""

import re
import runpy
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch as th
import yaml
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor

from sb3_rlad import RLADSAC, OfflineReplayBuffer, evaluate, train
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.rlad import RLADMixin
from sb3_rlad.zoo.algos import ALGOS

from helpers import SMALL_SVDD, small_net

# Tiny settings that every algorithm takes, and the extra ones some need to be quick
QUICK: dict[str, Any] = {"batch_size": 64, "seed": 0, "device": "cpu"}
QUICK_ALGO: dict[str, dict[str, Any]] = {
    "bear": {"warmup_steps": 5, "n_target_samples": 2, "policy_kwargs": {"net_arch": [32, 32], "vae_net_arch": [32]}},
    "rlad_bear": {"warmup_steps": 5, "n_target_samples": 2, "policy_kwargs": {"net_arch": [32, 32], "vae_net_arch": [32]}},
    "crossq": {"policy_kwargs": {"net_arch": [32, 32]}},
    "rlad_crossq": {"policy_kwargs": {"net_arch": [32, 32]}},
}


@pytest.fixture
def pendulum_normalized() -> OfflineReplayBuffer:
    make_pendulum_dataset(n_steps=2000, seed=0)
    return OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, "cpu", normalize_observations=True)


def quick_model(algo: str, dataset: OfflineReplayBuffer) -> Any:
    kwargs = {**QUICK, "policy_kwargs": small_net(), **QUICK_ALGO.get(algo, {})}
    if issubclass(ALGOS[algo], RLADMixin):
        kwargs.update(detector="deep_svdd", detector_kwargs=SMALL_SVDD, detector_fit_kwargs={"epochs": 1})
    model = ALGOS[algo]("MlpPolicy", dataset=dataset, **kwargs)
    return model.learn(30)


@pytest.mark.parametrize("algo", sorted(ALGOS))
def test_a_model_of_standardized_data_acts_on_the_raw_environment(
    algo: str, pendulum_normalized: OfflineReplayBuffer, tmp_path: Path
) -> None:
    """The same actions and returns through gym.make() as through the dataset's env, also once loaded without data."""
    model = quick_model(algo, pendulum_normalized)
    raw = gym.make("Pendulum-v1").reset(seed=3)[0]
    standardized = pendulum_normalized.transforms.normalize_obs(raw)
    th.manual_seed(0)  # BEAR's greedy action is the best of sampled ones
    action = model.predict(raw, deterministic=True)[0]
    th.manual_seed(0)
    np.testing.assert_array_equal(action, model.policy.predict(standardized, deterministic=True)[0])
    returns = []
    for env in (gym.make("Pendulum-v1"), pendulum_normalized.make_env()):
        env.reset(seed=5)
        th.manual_seed(0)
        returns.append(evaluate_policy(model, Monitor(env), n_eval_episodes=2, return_episode_rewards=True)[0])
    assert returns[0] == returns[1]
    model.save(tmp_path / "model")
    loaded = ALGOS[algo].load(tmp_path / "model", device="cpu")
    th.manual_seed(0)
    np.testing.assert_array_equal(loaded.predict(raw, deterministic=True)[0], action)


def test_evaluate_acts_on_the_environments_own_observations(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    make_pendulum_dataset(n_steps=2000, seed=0)
    logs = tmp_path / "logs"
    train.main(["--algo", "td3_bc", "--env", PENDULUM_DATASET_ID, "-n", "100", "--eval-freq", "100", "--eval-episodes", "1",
                "-f", str(logs), "--seed", "0", "--verbose", "0", "-params", "batch_size:64",
                "policy_kwargs:dict(net_arch=[32, 32])"])  # fmt: skip
    mean_return, _ = evaluate.main(["-f", str(logs), "--algo", "td3_bc", "--env", PENDULUM_DATASET_ID, "-n", "2"])
    folder = next((logs / "td3_bc").iterdir())
    model = ALGOS["td3_bc"].load(folder / f"{PENDULUM_DATASET_ID.replace('/', '-')}.zip", device="cpu")
    assert model.dataset_transforms["obs_mean"] is not None
    env = Monitor(gym.make("Pendulum-v1"))
    env.reset(seed=0)
    returns, _ = evaluate_policy(model, env, n_eval_episodes=2, return_episode_rewards=True)
    assert mean_return == pytest.approx(np.mean(returns))


@pytest.fixture(scope="module")
def online_buffer() -> ReplayBuffer:
    """The buffer of an online SAC run on two Pendulum envs, wrapped around (it holds 300 of 600 transitions)."""
    th.set_num_threads(1)
    env = make_vec_env("Pendulum-v1", n_envs=2, seed=0)
    sac = SAC("MlpPolicy", env, learning_starts=100, buffer_size=300, seed=0, device="cpu", policy_kwargs={"net_arch": [16]})
    buffer = sac.learn(600).replay_buffer
    assert buffer is not None
    return buffer


def test_an_sb3_replay_buffer_yields_exactly_its_transitions(online_buffer: ReplayBuffer) -> None:
    stored = online_buffer
    assert stored.full and stored.n_envs == 2 and stored.buffer_size == 150
    data = OfflineReplayBuffer.from_sb3(stored, env_id="Pendulum-v1", device="cpu")
    order = (np.arange(150) + stored.pos) % 150  # oldest first
    for env_index, rows in enumerate((slice(0, 150), slice(150, 300))):
        np.testing.assert_array_equal(data.observations[rows].numpy(), stored.observations[order, env_index])
        np.testing.assert_array_equal(data.next_observations[rows].numpy(), stored.next_observations[order, env_index])
        np.testing.assert_array_equal(data.actions[rows].numpy(), stored.actions[order, env_index])  # not rescaled
        np.testing.assert_array_equal(data.rewards[rows].numpy().ravel(), stored.rewards[order, env_index])
    # Pendulum's 200-step time limit falls inside each env's window: a truncation, never a termination
    assert data.stats.n_terminations == 0 and data.dones.sum() == 0
    assert data.stats.n_truncations == 4  # each env's timeout, and the end of its unfinished episode
    assert np.abs(data.actions.numpy()).max() > 0.9


def test_a_buffer_without_timeout_handling_terminates_at_every_done(online_buffer: ReplayBuffer) -> None:
    stored = online_buffer
    copy = ReplayBuffer(300, stored.observation_space, stored.action_space, "cpu", n_envs=2, handle_timeout_termination=False)
    for name in ("observations", "next_observations", "actions", "rewards", "dones"):
        setattr(copy, name, getattr(stored, name).copy())
    copy.pos, copy.full = stored.pos, stored.full
    assert OfflineReplayBuffer.from_sb3(copy, device="cpu").stats.n_terminations == 2


def test_an_agent_trains_on_an_sb3_replay_buffer(online_buffer: ReplayBuffer) -> None:
    model = RLADSAC("MlpPolicy", "Pendulum-v1", dataset=online_buffer, device="cpu", seed=0,
                    policy_kwargs=small_net(), detector_fit_kwargs={"epochs": 1})  # fmt: skip
    model.learn(20)
    assert model.dataset.size() == 300 and model.num_timesteps == 20


def test_buffers_that_cannot_be_read_are_refused_in_one_line(online_buffer: ReplayBuffer) -> None:
    dict_space = gym.spaces.Dict({"x": gym.spaces.Box(-1, 1, (2,))})
    buffers = {
        "Dict": DictReplayBuffer(10, dict_space, online_buffer.action_space, "cpu"),
        "optimize_memory_usage": ReplayBuffer(
            10, online_buffer.observation_space, online_buffer.action_space, "cpu", optimize_memory_usage=True,
            handle_timeout_termination=False,
        ),
        "no transition": ReplayBuffer(10, online_buffer.observation_space, online_buffer.action_space, "cpu"),
    }  # fmt: skip
    for expected, buffer in buffers.items():
        with pytest.raises(ValueError, match=f"^from_sb3: .*{expected}") as error:
            OfflineReplayBuffer.from_sb3(buffer)
        assert "\n" not in str(error.value)


def test_from_arrays_says_which_action_units_it_takes() -> None:
    rng = np.random.default_rng(0)
    space = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)
    arrays: dict[str, Any] = {
        "observations": rng.normal(size=(50, 3)).astype(np.float32),
        "next_observations": rng.normal(size=(50, 3)).astype(np.float32),
        "rewards": np.zeros(50),
        "terminations": np.zeros(50, bool),
        "truncations": np.zeros(50, bool),
        "observation_space": gym.spaces.Box(-np.inf, np.inf, (3,), np.float32),
        "action_space": space,
        "device": "cpu",
    }
    scaled = rng.uniform(-0.99, 0.99, (50, 1)).astype(np.float32)
    kept = OfflineReplayBuffer.from_arrays(actions=scaled, action_units="scaled", **arrays)
    np.testing.assert_array_equal(kept.actions.numpy(), scaled)
    with pytest.warns(UserWarning, match=r"every action lies in \[-1, 1\] but the action space is \[-2, 2\].*'scaled'"):
        halved = OfflineReplayBuffer.from_arrays(actions=scaled, **arrays)
    np.testing.assert_allclose(halved.actions.numpy(), scaled / 2, atol=1e-7)
    with pytest.raises(ValueError, match=r"lie outside \[-1, 1\].*1\.5; .*action_units='env'"):
        OfflineReplayBuffer.from_arrays(actions=np.full((50, 1), 1.5, np.float32), action_units="scaled", **arrays)
    with pytest.raises(ValueError, match="action_units must be 'env' or 'scaled', got 'raw'"):
        OfflineReplayBuffer.from_arrays(actions=scaled, action_units="raw", **arrays)  # type: ignore[arg-type]


README = Path(__file__).parents[1] / "README.md"
# The README's command lines run with these budgets in place of theirs: gradient steps, and the episodes of evaluate
SMALL_BUDGETS = {
    "sb3_rlad.train": "-n 60 --eval-episodes 2 --verbose 0",
    "sb3_rlad.evaluate": "-n 2",
    "sb3_rlad.benchmark": "-n 60 --seeds 0 --eval-episodes 2",
    "sb3_rlad.analysis": "--n-steps 20",
    "sb3_rlad.plot": "",
    "sb3_rlad.export": "",
}
# Flags whose value the small budget replaces
BUDGET_FLAGS = r"(-n \d+|--seeds \S+|--n-trials \d+)"


def readme_commands() -> list[str]:
    """:return: The README's ``python -m sb3_rlad...`` command lines, in order"""
    blocks = re.findall(r"```bash\n(.*?)```", README.read_text(), re.S)
    return [line.strip() for block in blocks for line in block.splitlines() if line.startswith("python -m sb3_rlad")]


def test_the_readme_commands_run_in_order_on_a_fresh_install(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """From a fresh Minari root (the first command builds the Pendulum dataset), with small budgets; the main job
    (python -m sb3_rlad) is test_quickstart's."""
    monkeypatch.chdir(tmp_path)
    commands = readme_commands()
    modules = [shlex.split(command)[2] for command in commands]
    assert modules == ["sb3_rlad", "sb3_rlad.train", "sb3_rlad.evaluate", "sb3_rlad.benchmark", "sb3_rlad.analysis",
                       "sb3_rlad.train", "sb3_rlad.plot", "sb3_rlad.export"]  # fmt: skip
    for command, module in zip(commands[1:], modules[1:], strict=True):
        argv = re.sub(BUDGET_FLAGS, "", command).split()[3:] + SMALL_BUDGETS[module].split()
        if "--optimize" in argv:
            argv += ["--n-trials", "2", "--eval-freq", "30"]
        monkeypatch.setattr(sys, "argv", [module, *argv])
        try:
            runpy.run_module(module, run_name="__main__")
        except SystemExit as exit_status:
            assert exit_status.code in (None, 0), command
    # The benchmark's runs end with an evaluation of their final model although --eval-freq exceeds -n
    for algo in ("rlad_sac", "sac"):
        run = tmp_path / "logs" / algo / "sb3-rlad-pendulum-random-v0_1"
        assert list(np.load(run / "evaluations.npz")["timesteps"]) == [60]
    assert (tmp_path / "logs" / "benchmark" / "summary.md").is_file()
    assert (tmp_path / "fqe.csv").is_file() and (tmp_path / "curves.png").is_file() and (tmp_path / "policy.onnx").is_file()


def test_the_plain_constructor_trains_as_the_explicit_setting_on_a_buffer_standardized_at_loading() -> None:
    """What the score tables ran (the terms given one by one, observations standardized by the loader) is what a
    plain constructor on the dataset's id trains, parameter for parameter."""
    make_pendulum_dataset(n_steps=2000, seed=0)
    common: dict[str, Any] = {**QUICK, "policy_kwargs": small_net(), "detector_fit_kwargs": {"epochs": 1}}
    plain = RLADSAC("MlpPolicy", dataset=PENDULUM_DATASET_ID, **common).learn(40)  # each learns after its own seeding
    standardized = OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, "cpu", normalize_observations=True)
    explicit = RLADSAC("MlpPolicy", dataset=standardized, detector="action_density", detector_kwargs={"atanh_actions": True},
                       detector_best_episodes=0.5, weight_fn="none", actor_penalty=0.1, ent_coef=0.05, **common)  # fmt: skip
    explicit.learn(40)
    for ours, theirs in zip(plain.policy.state_dict().values(), explicit.policy.state_dict().values(), strict=True):
        assert th.equal(ours, theirs)


def test_a_loaded_model_standardizes_the_dataset_it_is_given_as_it_was_trained(tmp_path: Path) -> None:
    make_pendulum_dataset(n_steps=2000, seed=0)
    model = RLADSAC("MlpPolicy", dataset=PENDULUM_DATASET_ID, **QUICK, policy_kwargs=small_net(),
                    detector_fit_kwargs={"epochs": 1}).learn(10)  # fmt: skip
    model.save(tmp_path / "model")
    loaded = RLADSAC.load(tmp_path / "model", dataset=PENDULUM_DATASET_ID, device="cpu")
    assert loaded.normalize_observations and loaded.dataset_transforms == model.dataset_transforms
    assert th.equal(loaded.dataset.observations, model.dataset.observations)
    loaded.learn(10, reset_num_timesteps=False)


def test_the_offline_log_says_its_speed_is_in_gradient_steps(tmp_path: Path) -> None:
    make_pendulum_dataset(n_steps=2000, seed=0)
    model = ALGOS["sac"]("MlpPolicy", dataset=PENDULUM_DATASET_ID, **QUICK, policy_kwargs=small_net())
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(20, log_interval=10)
    columns = pd.read_csv(tmp_path / "progress.csv").columns
    assert "time/gradient_steps_per_second" in columns and "time/fps" not in columns


def test_a_one_env_buffer_that_has_not_wrapped_around_keeps_its_order() -> None:
    sac = SAC("MlpPolicy", "Pendulum-v1", learning_starts=50, seed=1, device="cpu", policy_kwargs={"net_arch": [8]})
    buffer = sac.learn(250).replay_buffer
    assert buffer is not None and not buffer.full and buffer.pos == 250
    data = OfflineReplayBuffer.from_sb3(buffer, device="cpu")
    np.testing.assert_array_equal(data.observations.numpy(), buffer.observations[:250, 0])
    np.testing.assert_array_equal(data.actions.numpy(), buffer.actions[:250, 0])
    assert (data.stats.n_episodes, data.stats.n_truncations, data.stats.n_terminations) == (2, 2, 0)


def test_train_help_answers_without_importing_torch() -> None:
    """What makes ``python -m sb3_rlad.train --help`` answer in a fraction of a second instead of 10-18 s."""
    code = (
        "import contextlib, io, sys\n"
        "from sb3_rlad import train\n"
        "with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):\n"
        "    train.main(['--help'])\n"
        "print(sorted({name.split('.')[0] for name in sys.modules} & {'torch', 'stable_baselines3', 'minari'}))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"


def test_a_dataset_id_is_normalized_before_it_names_a_run(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    make_pendulum_dataset(n_steps=2000, seed=0)
    conf = tmp_path / "tiny.yml"
    conf.write_text(yaml.safe_dump({"default": {"n_timesteps": 20, "policy": "MlpPolicy", "batch_size": 32}}))
    common = ["--algo", "sac", "-n", "20", "--eval-freq", "0", "-f", str(tmp_path / "logs"), "--seed", "0", "-conf",
              str(conf), "--verbose", "0"]  # fmt: skip
    folder = train.main(["--env", "sb3-rlad/../sb3-rlad/./pendulum/random-v0", *common])
    assert folder.name == "sb3-rlad-pendulum-random-v0_1"
    for escaping in ("../sb3-rlad/pendulum/random-v0", "/tmp/x", ".."):
        with pytest.raises(SystemExit) as exit_status:
            train.main(["--env", escaping, *common])
        assert exit_status.value.code == 2
        assert f"The dataset id {escaping!r} points outside the Minari root" in capsys.readouterr().err


def test_evaluate_with_another_algorithms_name_says_which_algo_to_use(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    make_pendulum_dataset(n_steps=2000, seed=0)
    conf = tmp_path / "tiny.yml"
    conf.write_text(yaml.safe_dump({"default": {"n_timesteps": 20, "policy": "MlpPolicy", "batch_size": 32}}))
    logs = tmp_path / "logs"
    folder = train.main(["--algo", "sac", "--env", PENDULUM_DATASET_ID, "-n", "20", "--eval-freq", "0", "-f", str(logs),
                         "--seed", "0", "-conf", str(conf), "--verbose", "0"])  # fmt: skip
    (logs / "rlad_sac").mkdir()
    folder.rename(logs / "rlad_sac" / folder.name)  # an OfflineSAC run filed as rlad_sac's
    with pytest.raises(SystemExit) as exit_status:
        evaluate.main(["-f", str(logs), "--algo", "rlad_sac", "--env", PENDULUM_DATASET_ID, "-n", "1"])
    error = capsys.readouterr().err
    assert exit_status.value.code == 2 and error.count("\n") == 1
    assert "was saved by OfflineSAC, not by RLADSAC" in error and "(on the command line: --algo sac)" in error


def test_a_log_folder_that_is_a_file_is_refused_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "logs").write_text("my notes")
    with pytest.raises(SystemExit) as exit_status:
        train.main(["--algo", "sac", "--env", PENDULUM_DATASET_ID, "-f", str(tmp_path / "logs"), "--verbose", "0"])
    assert exit_status.value.code == 2
    assert f"-f/--log-folder {tmp_path / 'logs'} is a file, not a folder" in capsys.readouterr().err
    assert (tmp_path / "logs").read_text() == "my notes"
