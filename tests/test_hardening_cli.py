"""
The command-line tools refuse what cannot make a run in one line naming the file, field or value at fault, with exit
code 2 and no traceback, before anything is allocated or written: a trained agent's tampered zip, numbers out of
range, paths the file system refuses, a run's edited config (property-based, with Hypothesis).
"""

import errno
import itertools
import json
import shutil
import zipfile
from pathlib import Path
from typing import Any

import pytest
import test_zoo_cli
import torch as th
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from stable_baselines3.common import base_class
from test_hardening import refusal
from test_zoo_cli import SLUG, TINY, train_args

from sb3_rlad import evaluate, train
from sb3_rlad.common.env_util import make_env
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.datasets.writing import DatasetInfo, collect_random_episodes, write_episodes
from sb3_rlad.rlad_sac import RLADSAC
from sb3_rlad.zoo import experiment
from sb3_rlad.zoo.config import MAX_GRADIENT_STEPS, MAX_NETWORK_PARAMETERS

conf = test_zoo_cli.conf  # the fixture: a tiny hyperparameter file for the Pendulum dataset (2,000 transitions)

TRAIN = "python -m sb3_rlad.train: error: "
EVALUATE = "python -m sb3_rlad.evaluate: error: "
ROWS = 2000  # the conf fixture's dataset
# Each example runs the command line up to its refusal, on the function's fixtures
SETTINGS = settings(max_examples=8, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])  # fmt: skip


@pytest.fixture
def no_training(monkeypatch: pytest.MonkeyPatch) -> None:
    """A run that gets as far as training fails at once: the refusal must come before it."""

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the run started training")

    monkeypatch.setattr(experiment, "_learn", refuse)


@pytest.fixture
def no_large_layer(monkeypatch: pytest.MonkeyPatch) -> None:
    """Building a layer beyond the network limit fails at once instead of allocating it."""
    linear_init = th.nn.Linear.__init__

    def checked(layer: th.nn.Linear, in_features: int, out_features: int, *args: Any, **kwargs: Any) -> None:
        assert in_features * out_features <= MAX_NETWORK_PARAMETERS, f"a {in_features} x {out_features} layer was built"
        linear_init(layer, in_features, out_features, *args, **kwargs)

    monkeypatch.setattr(th.nn.Linear, "__init__", checked)


@pytest.fixture
def agent(conf: Path, tmp_path: Path) -> Path:
    """The zip of a finished run of a few gradient steps on the Pendulum dataset, its config.yml beside it."""
    return train.main(train_args(conf, tmp_path / "logs", "-n", "4", "--eval-freq", "0")) / f"{SLUG}.zip"


def continue_args(zip_path: Path, logs: Path, *extra: str) -> list[str]:
    return ["--algo", "rlad_sac", "--env", PENDULUM_DATASET_ID, "-n", "4", "--eval-freq", "0", "--eval-episodes", "2",
            "-f", str(logs), "--seed", "1", "--verbose", "0", "-i", str(zip_path), *extra]  # fmt: skip


def tamper(path: Path, **values: Any) -> None:
    """Set ``values`` in the data entry of a model zip, as a hand-edited copy would."""
    with zipfile.ZipFile(path) as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    entries["data"] = json.dumps({**json.loads(entries["data"]), **values}).encode()
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)


def run_folders(logs: Path) -> list[str]:
    return sorted(path.name for path in (logs / "rlad_sac").iterdir())


# 1. A trained agent (-i) whose zip was edited


@SETTINGS
@given(
    change=st.one_of(
        st.tuples(st.sampled_from(["gamma", "tau"]), st.floats(min_value=1, exclude_min=True)),
        st.tuples(st.sampled_from(["gamma", "tau"]), st.floats(max_value=0).filter(lambda value: value < 0)),
        st.tuples(st.sampled_from(["gamma", "tau"]), st.just(float("nan"))),
        st.tuples(st.just("batch_size"), st.integers(max_value=0)),
        st.tuples(st.just("learning_rate"), st.floats(max_value=0, allow_nan=False)),
    )
)
def test_a_zip_value_that_params_would_refuse_is_refused_naming_the_zip(
    agent: Path, tmp_path_factory: pytest.TempPathFactory, capsys: pytest.CaptureFixture, change: tuple[str, Any]
) -> None:
    """Today's SB3 load() sets the zip's values on the model unchecked: gamma 1.5 trains, batch_size -3 crashes."""
    key, value = change
    copy = tmp_path_factory.mktemp("agent") / "run"
    shutil.copytree(agent.parent, copy)
    tamper(copy / agent.name, **{key: value})
    logs = agent.parents[2]
    message = refusal(train.main, continue_args(copy / agent.name, logs), capsys)
    assert message.startswith(f"{TRAIN}-i/--trained-agent {copy / agent.name}: ")
    assert f"{key}" in message and message.endswith(f"got {value!r}\n")
    assert run_folders(logs) == [f"{SLUG}_1"]


def test_a_trained_agent_records_the_values_its_zip_holds(agent: Path) -> None:
    tamper(agent, gamma=0.95, tau=0.02)
    folder = train.main(continue_args(agent, agent.parents[2]))
    config = yaml.safe_load((folder / "config.yml").read_text())
    assert (config["gamma"], config["tau"]) == (0.95, 0.02)
    assert config["policy_kwargs"] == {"net_arch": [32, 32]}  # the keys of its run's config, not those SB3 adds
    model = RLADSAC.load(folder / f"{SLUG}.zip", device="cpu")
    assert (model.gamma, model.tau, model.num_timesteps) == (0.95, 0.02, 8)


def test_a_zip_whose_network_is_beyond_the_limit_is_refused_before_it_is_built(
    agent: Path, capsys: pytest.CaptureFixture, no_large_layer: None
) -> None:
    """SB3's load() builds the zip's net_arch before it reads the weights (a 40 GB allocation attempt)."""
    tamper(agent, policy_kwargs={"net_arch": [100_000, 100_000], "use_sde": False})
    message = refusal(train.main, continue_args(agent, agent.parents[2]), capsys)
    assert message.startswith(f"{TRAIN}policy_kwargs net_arch [100000, 100000] of rlad_sac makes networks of 10,000,")
    assert run_folders(agent.parents[2]) == [f"{SLUG}_1"]


@pytest.mark.parametrize("content", [b"not a zip", b"PK\x03\x04 truncated"], ids=["garbage", "truncated"])
def test_a_trained_agent_that_is_no_zip_is_refused_by_name(
    content: bytes, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    path = tmp_path / "agent.zip"
    path.write_bytes(content)
    message = refusal(train.main, continue_args(path, tmp_path / "logs"), capsys)
    assert message.startswith(TRAIN) and str(path) in message
    assert not (tmp_path / "logs").exists()  # not even the algorithm's folder


def test_a_zip_of_another_algorithm_is_refused_by_its_algo_before_its_values(
    agent: Path, capsys: pytest.CaptureFixture
) -> None:
    """Its values (RLADSAC's entropy coefficient) would be refused in the terms of the --algo given."""
    argv = [*continue_args(agent, agent.parents[2]), "--algo", "rlad_td3"]
    message = refusal(train.main, argv, capsys)
    assert message.endswith(
        "was saved by RLADSAC, not by RLADTD3: load it with RLADSAC.load() (on the command line: --algo rlad_sac)\n"
    )
    assert not (agent.parents[2] / "rlad_td3").exists()


def test_a_trained_agent_continues_on_the_env_dataset_and_says_so(agent: Path, capsys: pytest.CaptureFixture) -> None:
    """As RL Zoo continues a loaded agent on the --env given; the run is filed under that dataset's name."""
    other = "sb3-rlad/pendulum/other-v0"
    make_pendulum_dataset(other, n_steps=400, seed=1)
    capsys.readouterr()
    with pytest.warns(UserWarning, match=f"The detector was fitted on the dataset {PENDULUM_DATASET_ID}, the model's is"):
        folder = train.main([*continue_args(agent, agent.parents[2]), "--env", other])
    assert capsys.readouterr().err == (
        f"Warning: -i/--trained-agent {agent} was trained on {PENDULUM_DATASET_ID}: this run continues it on {other}, "
        f"the dataset of --env {other}\n"
    )
    assert folder.name == "sb3-rlad-pendulum-other-v0_1"
    assert yaml.safe_load((folder / "config.yml").read_text())["dataset"] == other
    with pytest.warns(UserWarning, match="The detector was fitted on the dataset"):  # the agent's detector, kept
        assert RLADSAC.load(folder / "sb3-rlad-pendulum-other-v0.zip", device="cpu").dataset_name == other


def test_a_trained_agent_whose_spaces_differ_from_the_env_dataset_is_refused_naming_both(
    agent: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    other, env_id = "test/mountaincar/random-v0", "MountainCarContinuous-v0"
    env = make_env(env_id)
    episodes = collect_random_episodes(env, 10, seed=0)
    env.close()
    write_episodes(other, episodes, DatasetInfo(env_id, -100.0, 90.0, "random", "random actions"), overwrite=False)
    message = refusal(train.main, [*continue_args(agent, tmp_path / "other-logs"), "--env", other], capsys)
    assert message.startswith(
        f"{TRAIN}-i/--trained-agent {agent}, trained on {PENDULUM_DATASET_ID}, cannot be continued on {other}: "
    )
    assert not (tmp_path / "other-logs").exists()


# 2. Numbers that cannot make a run, refused up front naming the number


def _params_refusal(conf: Path, logs: Path, capsys: pytest.CaptureFixture, *params: str) -> str:
    message = refusal(train.main, train_args(conf, logs, "-params", *params), capsys)
    assert not logs.exists()
    return message


@SETTINGS
@given(value=st.floats(max_value=0, allow_nan=False, allow_infinity=False))
def test_a_learning_rate_that_changes_nothing_is_refused(
    conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture, no_training: None, value: float
) -> None:
    message = _params_refusal(conf, tmp_path / "logs", capsys, f"learning_rate:{value!r}")
    assert message == f"{TRAIN}Hyperparameter 'learning_rate' of rlad_sac must be a number > 0, got {value!r}\n"


@pytest.mark.parametrize("value", ["0", "0.0", "-0.0"])
def test_a_reward_scale_of_0_is_refused(
    value: str, conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture, no_training: None
) -> None:
    message = _params_refusal(conf, tmp_path / "logs", capsys, f"dataset_kwargs:dict(reward_scale={value})")
    assert (
        message == f"{TRAIN}dataset_kwargs reward_scale of rlad_sac must not be 0, which makes every reward the same, got 0\n"
    )
    message = _params_refusal(conf, tmp_path / "logs", capsys, f"reward_scale:{value}")
    assert message.endswith("It transforms the dataset: set it in dataset_kwargs (dict(reward_scale=...)).\n")


@settings(SETTINGS, max_examples=3)  # each trains a gradient step
@given(batch_size=st.integers(ROWS + 1, 3 * ROWS))
def test_a_batch_larger_than_the_dataset_is_named_with_both_sizes(
    conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture, batch_size: int
) -> None:
    """A warning, not a refusal: a zoo batch on a small dataset trains; 100,000 on 5,000 rows is a typo seen at once."""
    train.main(train_args(conf, tmp_path / "logs", "-n", "1", "--eval-freq", "0", "-params", f"batch_size:{batch_size}"))
    assert capsys.readouterr().err == (
        f"Warning: batch_size {batch_size:,} is larger than the {ROWS:,} transitions of {PENDULUM_DATASET_ID}: each "
        f"batch draws every transition {batch_size / ROWS:.3g} times on average, at the cost of a batch that large\n"
    )


@SETTINGS
@given(
    steps=st.one_of(
        st.integers(MAX_GRADIENT_STEPS + 1, 10**30).map(str), st.integers(10, 300).map(lambda exponent: f"1e{exponent}")
    )
)
def test_a_step_count_beyond_the_limit_is_refused(
    conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture, no_training: None, steps: str
) -> None:
    """-n 1e20 is read as SB3 users write learn(1e6), then refused by the limit: not an argparse error of two lines."""
    message = refusal(train.main, train_args(conf, tmp_path / "logs", "-n", steps), capsys)
    shown = f"{int(steps):,}" if steps.isdigit() else f"{float(steps):g}"
    assert message == (
        f"{TRAIN}-n/--n-timesteps asks for {shown} gradient steps, more than the limit of 1,000,000,000 (MAX_GRADIENT_STEPS)\n"
    )
    assert not (tmp_path / "logs").exists()


@pytest.mark.parametrize("steps", ["2.5", "inf", "nan"])
def test_a_step_count_that_is_not_whole_is_refused(
    steps: str, conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    message = refusal(train.main, train_args(conf, tmp_path / "logs", "-n", steps), capsys)
    assert (
        message == f"{TRAIN}-n/--n-timesteps must be a positive number of gradient steps (or -1: the config's), got {steps}\n"
    )


def test_a_config_step_count_beyond_the_limit_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture, no_training: None
) -> None:
    path = tmp_path / "long.yml"
    path.write_text(yaml.safe_dump({"default": {**TINY, "n_timesteps": 10**12}}))
    message = refusal(train.main, ["--algo", "rlad_sac", "-conf", str(path), "-f", str(tmp_path / "logs")], capsys)
    assert message == (
        f"{TRAIN}'n_timesteps' of rlad_sac on {PENDULUM_DATASET_ID} asks for 1,000,000,000,000 gradient steps, more than the "
        "limit of 1,000,000,000 (MAX_GRADIENT_STEPS)\n"
    )


def _layers(widths: list[int]) -> list[tuple[int, int]]:
    """:return: The (inputs, outputs) of the layers of net_arch ``widths`` on Pendulum: 3 observations and 1 action
    in, an action's mean and log-std out"""
    sizes = [3 + 1, *widths, 2]
    return list(itertools.pairwise(sizes))


@SETTINGS
@given(
    widths=st.lists(st.integers(1, 10**6), min_size=1, max_size=3).filter(
        lambda widths: max(fan_in * fan_out for fan_in, fan_out in _layers(widths)) > MAX_NETWORK_PARAMETERS
    )
)
def test_a_network_beyond_the_parameter_limit_is_refused_before_it_is_built(
    conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture, no_large_layer: None, widths: list[int]
) -> None:
    """A 10^5 x 10^5 layer was a 40 GB allocation attempt: its parameters are counted against the limit first."""
    message = _params_refusal(conf, tmp_path / "logs", capsys, f"policy_kwargs:dict(net_arch={widths})")
    parameters = sum((fan_in + 1) * fan_out for fan_in, fan_out in _layers(widths))
    assert message == (
        f"{TRAIN}policy_kwargs net_arch {widths!r} of rlad_sac makes networks of {parameters:,} parameters, more than the "
        "limit of 100,000,000 (MAX_NETWORK_PARAMETERS)\n"
    )


# 3. Errors of the operating system and of edited files: one line, not a traceback


@pytest.mark.parametrize("path", ["x" * 300, "/".join(["y" * 250] * 20)], ids=["long-name", "long-path"])
def test_a_log_folder_the_file_system_refuses_is_named(
    path: str, conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    folder = tmp_path / path
    message = refusal(train.main, train_args(conf, folder), capsys)
    assert message == f"{TRAIN}{folder}: File name too long\n"
    message = refusal(evaluate.main, ["-f", str(folder)], capsys)
    assert message == f"{EVALUATE}{folder / 'rlad_sac'}: File name too long\n"
    assert sorted(item.name for item in tmp_path.iterdir()) == ["tiny.yml"]


def test_a_full_disk_is_named_and_the_run_resumes_once_there_is_space(
    conf: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    argv = train_args(conf, tmp_path, "-n", "10", "--eval-freq", "0", "--save-freq", "5")
    partial = tmp_path / "rlad_sac" / f"{SLUG}_1.partial"
    save_to_zip_file = base_class.save_to_zip_file

    def full_disk_for_the_final_model(save_path: Any, **kwargs: Any) -> None:
        if not Path(save_path).name.startswith(".rl_model_"):  # the checkpoints' temporaries get written
            raise OSError(errno.ENOSPC, "No space left on device")
        save_to_zip_file(save_path, **kwargs)

    with monkeypatch.context() as patch:
        patch.setattr(base_class, "save_to_zip_file", full_disk_for_the_final_model)
        message = refusal(train.main, argv, capsys)
    assert message == f"{TRAIN}{partial / f'{SLUG}.zip'}: No space left on device\n"
    checkpoints = {path.name: path.read_bytes() for path in partial.glob("rl_model_*")}
    assert sorted(checkpoints) == [
        f"rl_model_{steps}_steps.{ending}" for steps in (10, 5) for ending in ("detector.pt", "zip")
    ]
    assert not [path.name for path in partial.iterdir() if path.name.startswith(".") and path.name != ".lock"]
    folder = train.main(argv)  # the same command, once there is space: it resumes from its checkpoint
    assert RLADSAC.load(folder / f"{SLUG}.zip", device="cpu").num_timesteps == 10
    assert all((folder / name).read_bytes() == content for name, content in checkpoints.items())


@pytest.fixture
def finished_run(conf: Path, tmp_path: Path) -> Path:
    """The config.yml of a finished run of a few gradient steps."""
    return train.main(train_args(conf, tmp_path / "logs", "-n", "4", "--eval-freq", "0")) / "config.yml"


def _edit(path: Path, **values: Any) -> None:
    path.write_text(yaml.safe_dump({**yaml.safe_load(path.read_text()), **values}))


@SETTINGS
@given(
    dataset=st.one_of(
        st.none(), st.booleans(), st.integers(), st.floats(allow_nan=False), st.just([]),
        st.lists(st.integers(), min_size=1, max_size=2), st.dictionaries(st.text("ab", max_size=2), st.integers(), max_size=2),
    )
)  # fmt: skip
def test_evaluate_refuses_a_malformed_dataset_field_naming_the_config(
    finished_run: Path, capsys: pytest.CaptureFixture, dataset: Any
) -> None:
    _edit(finished_run, dataset=dataset)
    message = refusal(evaluate.main, ["-f", str(finished_run.parents[2]), "-n", "1"], capsys)
    written = yaml.safe_load(finished_run.read_text())["dataset"]
    assert message == f"{EVALUATE}{finished_run}: 'dataset' must be a Minari dataset id or a list of them, got {written!r}\n"


@SETTINGS
@given(dataset=st.from_regex(r"[a-z]{1,6}/[a-z]{1,6}/[a-z]{1,6}-v[0-9]", fullmatch=True))
def test_evaluate_names_the_config_whose_dataset_does_not_exist(
    finished_run: Path, capsys: pytest.CaptureFixture, dataset: str
) -> None:
    _edit(finished_run, dataset=dataset)
    message = refusal(evaluate.main, ["-f", str(finished_run.parents[2]), "-n", "1"], capsys)
    assert message.startswith(f"{EVALUATE}{finished_run}: Minari dataset '{dataset}' is not in the local Minari root")


@pytest.mark.parametrize("transforms", [None, [1], {"reward_scal": 2.0}], ids=["none", "list", "unknown-key"])
def test_evaluate_refuses_malformed_transforms_naming_the_config(
    transforms: Any, finished_run: Path, capsys: pytest.CaptureFixture
) -> None:
    _edit(finished_run, dataset_kwargs=transforms)
    message = refusal(evaluate.main, ["-f", str(finished_run.parents[2]), "-n", "1"], capsys)
    assert message.startswith(f"{EVALUATE}{finished_run}: 'dataset_kwargs' must be a mapping of some of ")
    assert message.endswith(f"got {transforms!r}\n")


def test_an_unknown_optimizer_keyword_is_refused_and_leaves_no_folder(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """The constructor's TypeError was a traceback, after the run folder and its algorithm folder were made."""
    make_pendulum_dataset(n_steps=400, seed=0)
    path = tmp_path / "optimizer.yml"
    path.write_text(yaml.safe_dump({"default": {**TINY, "policy_kwargs": {"optimizer_kwargs": {"bogus": 1}}}}))
    logs = tmp_path / "new" / "logs"
    message = refusal(train.main, ["--algo", "rlad_sac", "-conf", str(path), "-f", str(logs), "--verbose", "0"], capsys)
    assert message == f"{TRAIN}rlad_sac: Adam.__init__() got an unexpected keyword argument 'bogus'\n"
    assert sorted(item.name for item in tmp_path.iterdir()) == ["optimizer.yml"]  # not even -f's folders


def test_a_failed_start_keeps_an_algorithm_folder_other_runs_use(
    conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    first = train.main(train_args(conf, tmp_path, "-n", "4", "--eval-freq", "0"))
    refusal(train.main, train_args(conf, tmp_path, "-params", "batch_size:0"), capsys)
    assert run_folders(tmp_path) == [first.name]
