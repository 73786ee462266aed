"""
Bad input is refused up front with a message that names what to change: numbers, command lines, run folders and
datasets (property-based, with Hypothesis).
"""

import json
import re
import stat
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import h5py
import numpy as np
import pytest
import test_zoo_cli
import torch as th
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from stable_baselines3.common import base_class
from stable_baselines3.common.monitor import Monitor
from test_zoo_cli import SLUG, Crash, train_args

from sb3_rlad import OfflineReplayBuffer, evaluate, train
from sb3_rlad.common.callbacks import OfflineEvalCallback
from sb3_rlad.common.dataset_loading import MAX_REFERENCE_SCORE
from sb3_rlad.common.files import write_text
from sb3_rlad.common.overrides import ConfigError
from sb3_rlad.common.reference_scores import ReferenceScores
from sb3_rlad.common.update_monitor import DivergenceError
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.detectors import load_detector
from sb3_rlad.rlad_sac import RLADSAC
from sb3_rlad.sac import OfflineSAC
from sb3_rlad.zoo import experiment
from sb3_rlad.zoo.config import resolve_hyperparams
from sb3_rlad.zoo.runs import run_lock

from helpers import ACTION_SPACE, OBS_SPACE, Bandit, bandit_dataset, current_umask, make, small_net


def test_a_file_named_like_a_detector_does_not_replace_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "action_density").write_text("not a detector")
    model = RLADSAC("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5, n=100), device="cpu", policy_kwargs=small_net())
    assert model.detector_name == "action_density" and model.detector is None


def test_a_dataset_without_an_env_says_how_to_give_one() -> None:
    with pytest.raises(ValueError, match=r"names no environment: pass the model an env= \(an environment or its id\)"):
        RLADSAC("MlpPolicy", dataset=bandit_dataset(noise=0.5, n=100), device="cpu")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"normalize_observations": True, "obs_epsilon": 0.0}, "obs_epsilon must be positive"),
        ({"reward_scale": float("nan")}, "reward_scale must be a finite number, got nan"),
        ({"reward_bias": float("inf")}, "reward_bias must be a finite number, got inf"),
        ({"reward_scale": True}, "reward_scale must be a finite number, got True"),
        ({"normalize_observations": "yes"}, "normalize_observations must be True or False, got 'yes'"),
        ({"normalize_observations": True, "obs_epsilon": "0.1"}, "obs_epsilon must be a finite number, got '0.1'"),
    ],
)
def test_dataset_transforms_refuse_numbers_that_make_nan(kwargs: dict[str, Any], message: str) -> None:
    dataset = bandit_dataset(noise=0.5, n=100)
    with pytest.raises(ValueError, match=message):
        OfflineReplayBuffer.from_arrays(
            observations=dataset.observations.numpy(), actions=dataset.actions.numpy(),
            rewards=dataset.rewards.numpy().ravel(), next_observations=dataset.next_observations.numpy(),
            terminations=np.ones(100, bool), truncations=np.zeros(100, bool), observation_space=OBS_SPACE,
            action_space=ACTION_SPACE, device="cpu", **kwargs,
        )  # fmt: skip


def test_a_diverged_model_is_not_evaluated() -> None:
    """The guard runs before every evaluation, not only every divergence_check_interval updates."""
    model = OfflineSAC("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5, n=100), device="cpu", batch_size=16,
                       policy_kwargs=small_net(), max_abs_q=1e-12, divergence_check_interval=1000)  # fmt: skip
    evaluation = OfflineEvalCallback(Monitor(Bandit()), reference_scores=ReferenceScores(-2.0, 0.0, "test"),
                                     n_eval_episodes=1, eval_freq=10, verbose=0)  # fmt: skip
    with pytest.raises(DivergenceError, match="diverged at gradient step 1: a Q-value exceeds max_abs_q"):
        model.learn(50, callback=evaluation)
    assert evaluation.evaluations_timesteps == []


@pytest.mark.parametrize(
    ("ent_coef", "message"),
    [
        (-1.0, r"ent_coef must be a finite number >= 0 \(0: no entropy term\) or 'auto', got -1.0"),
        (True, r"ent_coef must be a finite number >= 0 \(0: no entropy term\) or 'auto', got True"),
        (float("nan"), r"ent_coef must be a finite number >= 0 \(0: no entropy term\) or 'auto', got nan"),
        ("0.05", r"ent_coef must be 'auto', 'auto_<initial value>' or a number >= 0, got '0.05'"),
    ],
)
def test_an_entropy_coefficient_that_cannot_work_is_refused(ent_coef: Any, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        RLADSAC("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5, n=100), device="cpu", ent_coef=ent_coef)
    model = RLADSAC("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5, n=100), device="cpu", ent_coef="auto_0.5",
                    policy_kwargs=small_net())  # fmt: skip
    assert model.log_ent_coef is not None and float(model.log_ent_coef.detach().exp()) == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"batch_size": 0}, r"batch_size must be a whole number >= 1, got 0"),
        ({"batch_size": True}, r"batch_size must be a whole number >= 1, got True"),
        # SB3 builds a network with a layer of width 0 and trains it to a constant
        ({"policy_kwargs": {"net_arch": [256, 0]}}, r"policy_kwargs net_arch must hold whole numbers >= 1 .*, got \[256, 0\]"),
        ({"policy_kwargs": {"net_arch": {"pi": [64], "qf": [-1]}}}, r"policy_kwargs net_arch\['qf'\] must hold whole"),
        ({"gamma": 2.0}, r"gamma must be a number in \[0, 1\], got 2.0"),
        ({"gamma": float("nan")}, r"gamma must be a number in \[0, 1\], got nan"),
        ({"tau": -0.1}, r"tau must be a number in \[0, 1\], got -0.1"),
        ({"detector": "deep_svd"}, r"Unknown detector 'deep_svd': choose a registered one \[.*'deep_svdd'.*\] or a .pt file"),
        ({"detector": "vae", "detector_kwargs": {"latent": 4}}, r"Unknown hyperparameters \['latent'\] of detector 'vae'"),
        # the detector's own values and its fit()'s, refused before learn() fits it
        (
            {"detector": "action_density", "detector_kwargs": {"hidden_sizes": (0,)}},
            r"detector 'action_density': hidden_sizes must hold whole numbers >= 1 \(layer widths\), got \(0,\)",
        ),
        ({"detector": "dagmm", "detector_kwargs": {"n_components": 0}}, "detector 'dagmm': n_components must be a whole"),
        ({"detector_fit_kwargs": {"epochs": -1}}, "detector_fit_kwargs: epochs must be a whole number >= 1, got -1"),
        ({"detector_fit_kwargs": {"lr": 0.0}}, "detector_fit_kwargs: lr must be a number > 0, got 0.0"),
        ({"detector_fit_kwargs": {"epoch": 3}}, r"detector_fit_kwargs: Unknown arguments \['epoch'\] of a detector's fit\(\)"),
    ],
)
def test_arguments_that_cannot_train_are_refused_at_construction(kwargs: dict[str, Any], message: str) -> None:
    """Refused before the detector is fitted or any step is taken, where SB3 or a fit would fail later."""
    with pytest.raises(ValueError, match=message):
        RLADSAC("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5, n=100), device="cpu", **kwargs)


@pytest.mark.parametrize("total_timesteps", [-5, 2.5])
def test_learn_refuses_a_step_count_that_is_not_a_whole_number(total_timesteps: Any) -> None:
    model = RLADSAC("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5, n=100), device="cpu", policy_kwargs=small_net())
    with pytest.raises(ValueError, match=rf"learn\(\): total_timesteps must be a whole number .* got {total_timesteps}"):
        model.learn(total_timesteps)
    assert model.num_timesteps == 0 and model.detector is None
    model.learn(2.0)  # type: ignore[arg-type]  # a float of whole value, as SB3 users write learn(1e5)
    assert model.num_timesteps == 2


@pytest.mark.parametrize("n_timesteps", ["0", "-5"])
def test_a_run_of_no_gradient_steps_is_refused(n_timesteps: str) -> None:
    args = train.make_parser().parse_args(["--algo", "rlad_sac", "--env", PENDULUM_DATASET_ID, "-n", n_timesteps])
    with pytest.raises(
        ConfigError, match=rf"-n/--n-timesteps must be a positive number of gradient steps .*got {n_timesteps}"
    ):
        experiment.run_hyperparams(args)
    with pytest.raises(ConfigError, match=r"'n_timesteps' of rlad_sac on .* must be a positive number of gradient steps"):
        resolve_hyperparams("rlad_sac", PENDULUM_DATASET_ID, None, {"n_timesteps": int(n_timesteps)})


def test_actions_outside_the_action_space_are_refused() -> None:
    dataset = bandit_dataset(noise=0.5, n=100)
    actions = dataset.actions.numpy().copy()
    actions[7, 0] = 2.96
    with pytest.raises(
        ValueError,
        match=r"Dataset arrays: 1 actions lie outside \[-1, 1\], the first at row 7, column 0: 2.96; are they another "
        r"space's actions, or unclipped ones\?",
    ):
        OfflineReplayBuffer.from_arrays(
            observations=dataset.observations.numpy(), actions=actions, rewards=dataset.rewards.numpy().ravel(),
            next_observations=dataset.next_observations.numpy(), terminations=np.ones(100, bool),
            truncations=np.zeros(100, bool), observation_space=OBS_SPACE, action_space=ACTION_SPACE, device="cpu",
        )  # fmt: skip


# The command-line tools, on the tiny Pendulum runs of test_zoo_cli.py

conf = test_zoo_cli.conf  # the fixture: a tiny hyperparameter file for the Pendulum dataset


def interrupt(monkeypatch: pytest.MonkeyPatch, argv: list[str], at_step: int) -> None:
    """Run ``train.main(argv)`` until it crashes at gradient step ``at_step``, after that step's checkpoint if any."""
    checkpoint_step = experiment.AtomicCheckpointCallback._on_step

    def crash_after_checkpoint(callback: experiment.AtomicCheckpointCallback) -> bool:
        checkpoint_step(callback)
        if callback.num_timesteps == at_step:
            raise Crash
        return True

    with monkeypatch.context() as patch:
        patch.setattr(experiment.AtomicCheckpointCallback, "_on_step", crash_after_checkpoint)
        with pytest.raises(Crash):
            train.main(argv)


def refusal(main: Callable[[list[str]], Any], argv: list[str], capsys: pytest.CaptureFixture) -> str:
    """:return: The message of a command that is refused with exit code 2, one line without a traceback"""
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    message = capsys.readouterr().err
    assert message.count("\n") == 1, message
    return message


def evaluation_settings(folder: Path) -> dict[str, Any]:
    arguments = yaml.safe_load((folder / "args.yml").read_text())
    return {key: arguments[key] for key in ("eval_freq", "eval_episodes")}


# A run continued with other evaluation settings


def test_a_resume_keeps_the_evaluation_settings_of_its_run(
    conf: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    """
    The choice: a run resumed (or continued with -i) with another --eval-episodes or --eval-freq continues with the
    value its evaluations.npz was written with, and says so in one line; args.yml keeps that value. Refusing would
    make "the same command again" fail on a changed default.
    """
    argv = train_args(conf, tmp_path, "-n", "300", "--save-freq", "200")
    interrupt(monkeypatch, argv, at_step=250)
    capsys.readouterr()
    folder = train.main([*argv, "--eval-episodes", "3"])
    partial = tmp_path / "rlad_sac" / f"{SLUG}_1.partial"
    assert capsys.readouterr().err == (
        f"Warning: --eval-episodes 3 differs from the 2 in {partial / 'args.yml'}, whose evaluations this run continues: "
        "using 2\n"
    )
    assert np.load(folder / "evaluations.npz")["results"].shape == (3, 2)
    assert evaluation_settings(folder) == {"eval_freq": 100, "eval_episodes": 2}


def test_a_trained_agent_keeps_the_evaluation_settings_of_its_run(
    conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """-i continues the agent's evaluations with its run's --eval-freq and --eval-episodes, a warning line for each."""
    first = train.main(train_args(conf, tmp_path))
    capsys.readouterr()
    second = train.main(["--algo", "rlad_sac", "--env", PENDULUM_DATASET_ID, "-n", "100", "--eval-freq", "50",
                         "--eval-episodes", "3", "-f", str(tmp_path), "--seed", "1", "--verbose", "0",
                         "-i", str(first / f"{SLUG}.zip")])  # fmt: skip
    continued = f"in {first / 'args.yml'}, whose evaluations this run continues"
    assert capsys.readouterr().err.splitlines() == [
        f"Warning: --eval-freq 50 differs from the 100 {continued}: using 100",
        f"Warning: --eval-episodes 3 differs from the 2 {continued}: using 2",
    ]
    evaluations = np.load(second / "evaluations.npz")
    np.testing.assert_array_equal(evaluations["timesteps"], [100, 200, 300])
    assert evaluations["results"].shape == (3, 2)
    assert evaluation_settings(second) == {"eval_freq": 100, "eval_episodes": 2}


# Files and arguments the command-line tools refuse: one line naming what is wrong, exit code 2


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        (
            'default:\n  policy: !!python/object/apply:os.system ["true"]\n',
            r"holds a tag that is not read \(plain YAML only\): could not determine a constructor for the tag "
            r"'tag:yaml.org,2002:python/object/apply:os.system' \(line 2, column 11\)",
        ),
        # libyaml's wording, or PyYAML's without it
        (
            "default: {n_timesteps: 1\n",
            r"is not valid YAML: (did not find expected ',' or '}'|expected ',' or '}', but got '<stream end>') "
            r"\(line 2, column 1\)",
        ),
    ],
)
def test_an_unreadable_hyperparameter_file_is_named(
    text: str, problem: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    path = tmp_path / "bad.yml"
    path.write_text(text)
    message = refusal(train.main, ["--algo", "rlad_sac", "-conf", str(path), "-f", str(tmp_path)], capsys)
    assert re.fullmatch(rf"python -m sb3_rlad.train: error: {re.escape(str(path))} {problem}\n", message)


def test_a_missing_dataset_is_named_without_a_traceback(conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    message = refusal(train.main, train_args(conf, tmp_path, "--env", "nowhere/hopper/none-v0"), capsys)
    assert message.startswith(
        "python -m sb3_rlad.train: error: Minari dataset 'nowhere/hopper/none-v0' is not in the local Minari root"
    )
    assert not (tmp_path / "rlad_sac").exists()


def test_evaluate_refuses_a_run_folder_without_its_config(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder = tmp_path / "rlad_sac" / f"{SLUG}_1"
    folder.mkdir(parents=True)
    (folder / f"{SLUG}.zip").write_bytes(b"")
    message = refusal(evaluate.main, ["-f", str(tmp_path), "--algo", "rlad_sac", "--env", PENDULUM_DATASET_ID], capsys)
    assert message == (
        f"python -m sb3_rlad.evaluate: error: The run folder {folder} has no config.yml, which names its dataset and "
        "transforms\n"
    )


def test_evaluate_refuses_a_thread_count_of_0(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    message = refusal(evaluate.main, ["-f", str(tmp_path), "--num-threads", "0"], capsys)
    assert (
        message
        == "python -m sb3_rlad.evaluate: error: --num-threads must be a whole number >= 1, or -1 for torch's default, got 0\n"
    )


@pytest.mark.parametrize("n_episodes", ["0", "-3"])
def test_evaluate_refuses_no_episodes(n_episodes: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    message = refusal(evaluate.main, ["-f", str(tmp_path), "-n", n_episodes], capsys)
    assert (
        message
        == f"python -m sb3_rlad.evaluate: error: -n/--n-episodes must be a positive number of episodes, got {n_episodes}\n"
    )


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--eval-episodes", "0"], "--eval-episodes must be a positive number of episodes, got 0"),
        (["--log-interval", "0"], "--log-interval must be a whole number >= 1, or -1 for the default, got 0"),
        (["--num-threads", "-4"], "--num-threads must be a whole number >= 1, or -1 for torch's default, got -4"),
    ],
)
def test_train_refuses_counts_that_cannot_be_used(
    flags: list[str], message: str, conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """Refused before any run folder is made (no episodes gave NaN scores, a log interval of 0 a traceback)."""
    assert refusal(train.main, train_args(conf, tmp_path, *flags), capsys) == f"python -m sb3_rlad.train: error: {message}\n"
    assert not (tmp_path / "rlad_sac").exists()


# Run folders


def test_a_run_that_cannot_start_leaves_no_folder(conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    missing = tmp_path / "missing.pt"
    message = refusal(train.main, train_args(conf, tmp_path, "--detector", str(missing)), capsys)
    assert message.startswith("python -m sb3_rlad.train: error: ") and str(missing) in message
    message = refusal(train.main, train_args(conf, tmp_path, "-params", "batch_size:0"), capsys)
    assert message == "python -m sb3_rlad.train: error: rlad_sac: batch_size must be a whole number >= 1, got 0\n"
    assert not (tmp_path / "rlad_sac").exists()  # not even the algorithm's folder


def test_tensorboard_events_are_named_as_the_finished_run(conf: Path, tmp_path: Path) -> None:
    pytest.importorskip("tensorboard")
    train.main(train_args(conf, tmp_path / "logs", "-n", "100", "-tb", str(tmp_path / "tb")))
    assert [path.name for path in (tmp_path / "tb" / SLUG).iterdir()] == [f"{SLUG}_1"]


def test_a_written_file_gets_the_permissions_of_a_plain_write(tmp_path: Path) -> None:
    # The atomic write's temporary file is private (mkstemp): renamed as it is, results would be unreadable to others
    fresh, existing = tmp_path / "fresh.txt", tmp_path / "existing.txt"
    existing.write_text("old")
    existing.chmod(0o640)
    write_text(fresh, "new")
    write_text(existing, "new")
    assert stat.S_IMODE(fresh.stat().st_mode) == 0o666 & ~current_umask()
    assert stat.S_IMODE(existing.stat().st_mode) == 0o640
    assert existing.read_text() == "new"


def test_an_interrupted_save_leaves_the_zip_that_was_there(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    model = make(OfflineSAC, bandit_dataset(noise=0.1, n=500))
    model.save(tmp_path / "agent")  # as in SB3: a name without an ending gets ".zip"
    saved = (tmp_path / "agent.zip").read_bytes()
    assert stat.S_IMODE((tmp_path / "agent.zip").stat().st_mode) == 0o666 & ~current_umask()

    def interrupted(save_path: Any, **_: Any) -> None:
        Path(save_path).write_bytes(saved[:100])
        raise KeyboardInterrupt

    monkeypatch.setattr(base_class, "save_to_zip_file", interrupted)
    with pytest.raises(KeyboardInterrupt):
        model.save(tmp_path / "agent.zip")
    assert (tmp_path / "agent.zip").read_bytes() == saved
    assert [file.name for file in tmp_path.iterdir()] == ["agent.zip"]


def test_a_run_started_over_keeps_the_users_files(conf: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    argv = train_args(conf, tmp_path, "--save-freq", "1000")
    interrupt(monkeypatch, argv, at_step=150)  # before any checkpoint
    partial = tmp_path / "rlad_sac" / f"{SLUG}_1.partial"
    (partial / "notes.txt").write_text("why this run")
    (partial / "plots").mkdir()
    # The temporaries of a checkpoint save killed midway (the model's atomic save inside the run's)
    leftovers = [".rl_model_100_steps.zip.k9x.zip", "..rl_model_100_steps.zip.k9x.zip.q2w.zip"]
    for name in leftovers:
        (partial / name).write_bytes(b"PK")
    folder = train.main(argv)
    assert (folder / "notes.txt").read_text() == "why this run" and (folder / "plots").is_dir()
    assert not [name for name in leftovers if (folder / name).exists()]
    np.testing.assert_array_equal(np.load(folder / "evaluations.npz")["timesteps"], [100, 200])


def test_a_corrupt_checkpoint_falls_back_to_the_one_before(
    conf: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    argv = train_args(conf, tmp_path, "-n", "300", "--save-freq", "100")
    interrupt(monkeypatch, argv, at_step=250)
    partial = tmp_path / "rlad_sac" / f"{SLUG}_1.partial"
    first, latest = partial / "rl_model_100_steps.zip", partial / "rl_model_200_steps.zip"
    readable = first.read_bytes()
    for path in (first, latest):
        path.write_bytes(b"truncated")
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        train.main(argv)
    assert exit_info.value.code == 2
    *skipped, error = capsys.readouterr().err.splitlines()
    assert len(skipped) == 2
    for line, path in zip(skipped, (latest, first), strict=True):
        assert line.startswith(f"Warning: the checkpoint {path} cannot be loaded, skipped: ")
    assert error == (
        f"python -m sb3_rlad.train: error: None of the checkpoints of {partial} can be loaded (see the warnings): "
        "move them away to start over"
    )

    # The first restored, the latest whole but beside another detector (a save killed between its two files)
    first.write_bytes(readable)
    latest.write_bytes(readable)
    other = load_detector(partial / "rl_model_100_steps.detector.pt")
    with th.no_grad():
        next(other.parameters()).add_(0.01)
    other.save(partial / "rl_model_200_steps.detector.pt")
    folder = train.main(argv)
    [warning] = capsys.readouterr().err.splitlines()
    assert warning.startswith(f"Warning: the checkpoint {latest} cannot be loaded, skipped: The detector file ")
    assert "is not the one" in warning
    np.testing.assert_array_equal(np.load(folder / "evaluations.npz")["timesteps"], [100, 200, 300])


def test_a_run_folder_is_locked_before_its_files_are_removed(
    conf: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Another process locks the interrupted run between its lookup and this one's lock: its files stay."""
    taken = tmp_path / "rlad_sac" / f"{SLUG}_1.partial"
    taken.mkdir(parents=True)
    (taken / "config.yml").write_text("the other process's run")
    found = iter([taken])
    monkeypatch.setattr(experiment, "find_run", lambda *args, **kwargs: next(found, None))
    with run_lock(taken):
        folder = train.main(train_args(conf, tmp_path, "-n", "100"))
    assert folder.name == f"{SLUG}_2"
    assert (taken / "config.yml").read_text() == "the other process's run"


# Bad datasets, generated with Hypothesis: refused at load, naming the file, field and row at fault


N_ROWS = 16
FIELDS = ("observations", "next_observations", "actions", "rewards")
SETTINGS = settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


def _arrays(seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "observations": rng.uniform(-1, 1, (N_ROWS, 2)),
        "next_observations": rng.uniform(-1, 1, (N_ROWS, 2)),
        "actions": rng.uniform(-1, 1, (N_ROWS, 1)),
        "rewards": rng.normal(size=N_ROWS),
        "terminations": np.zeros(N_ROWS, bool),
        "truncations": np.zeros(N_ROWS, bool),
    }


def _from_arrays(**arrays: Any) -> OfflineReplayBuffer:
    return OfflineReplayBuffer.from_arrays(**arrays, observation_space=OBS_SPACE, action_space=ACTION_SPACE, device="cpu")


@SETTINGS
@given(
    field=st.sampled_from(FIELDS),
    row=st.integers(0, N_ROWS - 1),
    value=st.one_of(
        st.sampled_from([np.nan, np.inf, -np.inf]),
        st.floats(min_value=3.5e38, max_value=1e308),
        st.floats(min_value=-1e308, max_value=-3.5e38),
    ),
)
def test_a_value_that_is_not_a_finite_float32_is_refused_by_field_and_row(field: str, row: int, value: float) -> None:
    arrays = _arrays()
    arrays[field][row] = value
    with pytest.raises(ValueError, match=rf"arrays: '{field}' holds .* at row {row}$"):
        _from_arrays(**arrays)


@SETTINGS
@given(field=st.sampled_from(("terminations", "truncations")), row=st.integers(0, N_ROWS - 1),
       value=st.one_of(st.just(np.nan), st.floats(allow_nan=False).filter(lambda v: v not in (0.0, 1.0))))  # fmt: skip
def test_a_flag_that_is_not_0_or_1_is_refused_instead_of_becoming_true(field: str, row: int, value: float) -> None:
    arrays = _arrays()
    flags = np.zeros(N_ROWS)
    flags[row] = value
    arrays[field] = flags
    with pytest.raises(ValueError, match=rf"arrays: '{field}' holds .* at row {row}; flags must be 0/1"):
        _from_arrays(**arrays)


@pytest.mark.parametrize("rewards", [[None] * N_ROWS, ["1.0"] * N_ROWS], ids=["none", "strings"])
def test_rewards_that_are_not_numbers_are_refused(rewards: list[Any]) -> None:
    with pytest.raises(ValueError, match=r"arrays: 'rewards' has dtype (object|<U3), expected numbers"):
        _from_arrays(**{**_arrays(), "rewards": np.asarray(rewards)})


@SETTINGS
@given(obs_dim=st.integers(1, 4), action_dim=st.integers(1, 3), rows=st.integers(1, 6), extra=st.integers(1, 3))
def test_a_field_of_the_wrong_shape_is_refused_with_both_shapes(obs_dim: int, action_dim: int, rows: int, extra: int) -> None:
    observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
    action_space = gym.spaces.Box(-1, 1, (action_dim,), np.float32)
    arrays: dict[str, Any] = {
        "observations": np.zeros((rows, obs_dim)),
        "next_observations": np.zeros((rows, obs_dim)),
        "actions": np.zeros((rows, action_dim + extra)),
        "rewards": np.zeros(rows),
        "terminations": np.zeros(rows, bool),
        "truncations": np.zeros(rows, bool),
    }
    expected = rf"'actions' has shape \({rows}, {action_dim + extra}\), expected \({rows}, {action_dim}\)"
    with pytest.raises(ValueError, match=expected):
        OfflineReplayBuffer.from_arrays(**arrays, observation_space=observation_space, action_space=action_space)


def test_a_huge_observation_cannot_make_normalized_observations_nan() -> None:
    arrays = _arrays()
    arrays["observations"][3, 1] = 1e300
    with pytest.raises(ValueError, match=r"'observations' holds 1e\+300, beyond float32's range .* at row 3"):
        _from_arrays(**arrays, normalize_observations=True)


# Dataset files


def _write_d4rl(path: Path, **changes: np.ndarray) -> Path:
    arrays = _arrays()
    fields = {
        "observations": arrays["observations"], "actions": arrays["actions"], "rewards": arrays["rewards"],
        "terminals": arrays["terminations"], "timeouts": arrays["truncations"], **changes,
    }  # fmt: skip
    with h5py.File(path, "w") as file:
        for key, value in fields.items():
            file[key] = value
    return path


def test_d4rl_rewards_with_two_columns_are_refused_by_shape(tmp_path: Path) -> None:
    path = _write_d4rl(tmp_path / "hopper_medium-v2.hdf5", rewards=np.zeros((N_ROWS, 2)))
    with pytest.raises(
        ValueError, match=rf"hopper_medium-v2.hdf5: 'rewards' has shape \({N_ROWS}, 2\), expected \({N_ROWS},\)"
    ):
        OfflineReplayBuffer.from_d4rl_hdf5(path, device="cpu")


def test_d4rl_nan_terminal_is_refused(tmp_path: Path) -> None:
    terminals = np.zeros(N_ROWS)
    terminals[5] = np.nan
    path = _write_d4rl(tmp_path / "hopper_medium-v2.hdf5", terminals=terminals)
    with pytest.raises(ValueError, match=r"hopper_medium-v2.hdf5: 'terminals' holds nan at row 5"):
        OfflineReplayBuffer.from_d4rl_hdf5(path, device="cpu")


@SETTINGS
@given(data=st.binary(max_size=2048), keep=st.floats(0.0, 0.95))
def test_a_corrupt_d4rl_file_is_refused_by_name(tmp_path_factory: pytest.TempPathFactory, data: bytes, keep: float) -> None:
    good = _write_d4rl(tmp_path_factory.mktemp("d4rl") / "hopper_medium-v2.hdf5").read_bytes()
    path = tmp_path_factory.mktemp("bad") / "hopper_medium-v2.hdf5"
    path.write_bytes(good[: int(keep * len(good))] + data)
    with pytest.raises(ValueError, match=rf"{path}"):
        OfflineReplayBuffer.from_d4rl_hdf5(path, device="cpu")


@pytest.fixture
def pendulum_files(minari_root: Path) -> tuple[Path, Path]:
    make_pendulum_dataset(n_steps=200, seed=0)
    return next(minari_root.rglob("main_data.hdf5")), next(minari_root.rglob("metadata.json"))


@pytest.mark.parametrize("corruption", ["truncated", "garbage"])
def test_a_corrupt_minari_file_is_refused_with_its_folder(pendulum_files: tuple[Path, Path], corruption: str) -> None:
    data_file, _ = pendulum_files
    content = data_file.read_bytes()
    data_file.write_bytes(content[: len(content) // 2] if corruption == "truncated" else b"garbage" * 100)
    with pytest.raises(
        ValueError, match=rf"Minari dataset '{PENDULUM_DATASET_ID}' in {data_file.parent} \(truncated or corrupt"
    ):
        OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")


def test_a_corrupt_minari_metadata_file_is_named(pendulum_files: tuple[Path, Path]) -> None:
    _, metadata_file = pendulum_files
    metadata_file.write_text('{"total_episodes": ')
    with pytest.raises(ValueError, match=rf"{metadata_file} is not valid JSON"):
        OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")


def test_a_minari_nan_termination_is_refused_by_episode(pendulum_files: tuple[Path, Path]) -> None:
    data_file, metadata_file = pendulum_files
    with h5py.File(data_file, "r+") as file:
        episode = file["episode_0"]
        terminations = np.zeros(len(episode["terminations"]))
        terminations[7] = np.nan
        del episode["terminations"]
        episode["terminations"] = terminations
    assert json.loads(metadata_file.read_text())["total_episodes"] >= 1
    with pytest.raises(ValueError, match=rf"{PENDULUM_DATASET_ID} episode 0: 'terminations' holds nan at row 7"):
        OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")


# Each example rewrites the same two fields of the fixture's file
@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])  # fmt: skip
@given(low=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=5), st.booleans()))
def test_reference_scores_that_normalize_nothing_are_refused_by_field(pendulum_files: tuple[Path, Path], low: Any) -> None:
    _, metadata_file = pendulum_files
    metadata = json.loads(metadata_file.read_text())
    usable = isinstance(low, float) and abs(low) <= MAX_REFERENCE_SCORE
    metadata["ref_min_score"] = low
    metadata["ref_max_score"] = low if usable else -150.0
    metadata_file.write_text(json.dumps(metadata))
    message = "normalizes no score" if usable else "ref_min_score must be a finite number of at most 1e\\+09"
    with pytest.raises(ValueError, match=rf"^Minari dataset '{PENDULUM_DATASET_ID}': .*{message}"):
        OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")


@SETTINGS
@given(
    bound=st.sampled_from([float("inf"), 0.0]),
    dimension=st.integers(0, 2),
)
def test_action_spaces_a_policy_cannot_squash_into_are_refused_up_front(bound: float, dimension: int) -> None:
    """Infinite or equal bounds in one dimension (low = -bound, high = bound; gymnasium itself refuses NaN)."""
    low, high = -np.ones(3, np.float32), np.ones(3, np.float32)
    low[dimension], high[dimension] = -bound, bound
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium's own warning about such bounds
        space = gym.spaces.Box(low, high, dtype=np.float32)
    arrays: dict[str, Any] = _arrays()
    arrays["actions"] = np.zeros((len(arrays["actions"]), 3), np.float32)
    with pytest.raises(ValueError, match=r"^arrays: the action space .* must have at least one dimension and finite bounds"):
        OfflineReplayBuffer.from_arrays(**arrays, observation_space=OBS_SPACE, action_space=space, device="cpu")


def test_an_observation_space_without_dimensions_is_refused_up_front() -> None:
    arrays: dict[str, Any] = _arrays()
    arrays["observations"] = arrays["next_observations"] = np.zeros((len(arrays["actions"]), 0), np.float32)
    with pytest.raises(ValueError, match=r"^arrays: the observation space .* has no dimension$"):
        OfflineReplayBuffer.from_arrays(
            **arrays, observation_space=gym.spaces.Box(-1, 1, (0,)), action_space=ACTION_SPACE, device="cpu"
        )
