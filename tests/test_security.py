"""
Files from strangers load without running the code they name, or are refused by name: a dataset's env spec, a
model zip, a detector file.
"""

import base64
import json
import os
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cloudpickle
import numpy as np
import pytest
import torch as th
from gymnasium.envs.registration import EnvSpec
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from stable_baselines3 import SAC
from stable_baselines3.common.utils import LinearSchedule

from sb3_rlad import OfflineReplayBuffer, train
from sb3_rlad.common.env_util import UnsafeEnvSpecError, registered_spec
from sb3_rlad.common.safe_load import ModelClassError, UnsafeModelFileError
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.detectors import BaseDetector, DeepSVDD, DetectorFileError, PyODDetector, load_detector, make_detector
from sb3_rlad.detectors.registry import DETECTOR_REGISTRY
from sb3_rlad.rlad_sac import RLADSAC
from sb3_rlad.sac import OfflineSAC

from helpers import Bandit, bandit_dataset, make, small_net


def _with_env_spec(minari_root: Path, **changes: Any) -> None:
    """Write the Pendulum dataset and change its stored env spec as a tampered file would."""
    make_pendulum_dataset(n_steps=200, seed=0)
    metadata_file = next(minari_root.rglob("metadata.json"))
    metadata = json.loads(metadata_file.read_text())
    env_spec = json.loads(metadata["env_spec"])
    env_spec.update(changes)
    metadata["env_spec"] = json.dumps(env_spec)
    metadata_file.write_text(json.dumps(metadata))


# A dataset's env spec


def test_an_env_spec_naming_other_code_is_refused_and_runs_nothing(minari_root: Path, tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    _with_env_spec(minari_root, entry_point="os:system", kwargs={"command": f"touch {marker}"})
    buffer = OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")
    with pytest.raises(UnsafeEnvSpecError, match=r"names entry point 'os:system'.*registered Pendulum-v1 is"):
        buffer.make_env()
    assert not marker.exists()


def test_an_env_spec_with_an_unregistered_id_is_refused(minari_root: Path) -> None:
    _with_env_spec(minari_root, id="evil_module:Pendulum-v1")
    buffer = OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")
    with pytest.raises(UnsafeEnvSpecError, match=r"'evil_module:Pendulum-v1', which is not a registered"):
        buffer.make_env()


def test_an_env_spec_with_extra_wrappers_is_refused(minari_root: Path, tmp_path: Path) -> None:
    wrapper = {"name": "Evil", "entry_point": "os:system", "kwargs": {"command": f"touch {tmp_path / 'ran'}"}}
    _with_env_spec(minari_root, additional_wrappers=[wrapper])
    buffer = OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")
    with pytest.raises(UnsafeEnvSpecError, match=r"wrappers \['os:system'\]"):
        buffer.make_env()
    assert not (tmp_path / "ran").exists()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"command": "touch x"}, r"passes 'command', which the registered env .* does not take; it takes \['g', "),
        ({"g": {"__class__": 1, "x": [object]}}, None),
    ],
)
def test_env_spec_kwargs_must_be_literal_arguments_of_the_registered_env(
    minari_root: Path, kwargs: dict[str, Any], message: str | None
) -> None:
    if message is None:  # JSON cannot hold an object: a spec built in Python can
        with pytest.raises(UnsafeEnvSpecError, match="not a literal"):
            registered_spec(EnvSpec("Pendulum-v1", "gymnasium.envs.classic_control.pendulum:PendulumEnv", kwargs=kwargs))
        return
    _with_env_spec(minari_root, kwargs=kwargs)
    with pytest.raises(UnsafeEnvSpecError, match=message):
        OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu").make_env()


def test_a_registered_env_spec_keeps_its_literal_kwargs_and_time_limit(minari_root: Path) -> None:
    _with_env_spec(minari_root, kwargs={"g": 3.5}, max_episode_steps=50)
    env = OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu").make_env()
    assert env.unwrapped.g == 3.5  # type: ignore[attr-defined]
    assert env.spec is not None and env.spec.max_episode_steps == 50


def test_a_trusted_env_spec_is_built_as_stored(minari_root: Path) -> None:
    _with_env_spec(minari_root, entry_point="gymnasium.envs.classic_control.continuous_mountain_car:Continuous_MountainCarEnv")
    buffer = OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu", trust_env_spec=True)
    with pytest.raises(ValueError, match="observations of shape"):  # the stored code ran: a MountainCar, not Pendulum
        buffer.check_env(buffer.make_env())


# A model zip


class _RunsCode:
    """Unpickling this touches ``marker``: what a tampered zip's pickle could do instead."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        return os.system, (f"touch {self.marker}",)


def _tamper(path: Path, **entries: Any) -> None:
    """Rewrite the zip's ``data`` entry with ``entries`` (a value of None deletes the key)."""
    with zipfile.ZipFile(path) as archive:
        contents = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(contents["data"])
    for key, value in entries.items():
        if value is None:
            data.pop(key)
        else:
            data[key] = value
    contents["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in contents.items():
            archive.writestr(name, content)


def _pickled(obj: Any) -> dict[str, str]:
    return {":type:": str(type(obj)), ":serialized:": base64.b64encode(cloudpickle.dumps(obj)).decode()}


@pytest.fixture
def saved_model(tmp_path: Path) -> Path:
    model = OfflineSAC(
        "MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5, n=100), device="cpu", batch_size=8, seed=0,
        policy_kwargs={**small_net(), "activation_fn": th.nn.Tanh},
    )  # fmt: skip
    model.learn(5)
    model.save(tmp_path / "model.zip")
    return tmp_path / "model.zip"


def test_a_safe_load_rebuilds_the_pickled_objects_from_literals(saved_model: Path) -> None:
    trusted, safe = OfflineSAC.load(saved_model, device="cpu", trusted=True), OfflineSAC.load(saved_model, device="cpu")
    assert safe.observation_space == trusted.observation_space and safe.action_space == trusted.action_space
    assert type(safe.policy) is type(trusted.policy) and safe.policy_kwargs == trusted.policy_kwargs
    assert safe.lr_schedule(0.5) == trusted.lr_schedule(0.5) and safe.train_freq == trusted.train_freq
    observations = np.linspace(-1, 1, 8, dtype=np.float32).reshape(4, 2)
    np.testing.assert_array_equal(
        safe.predict(observations, deterministic=True)[0], trusted.predict(observations, deterministic=True)[0]
    )


def test_a_tampered_pickle_is_never_run_by_a_safe_load(saved_model: Path, tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    _tamper(saved_model, observation_space=_pickled(_RunsCode(marker)))
    assert OfflineSAC.load(saved_model, device="cpu").observation_space.shape == (2,)
    assert not marker.exists()
    with pytest.raises(Exception):  # noqa: B017 -- the trusted path runs the pickle (and then fails on its result)
        OfflineSAC.load(saved_model, device="cpu", trusted=True)
    assert marker.exists()


def test_a_zip_with_a_pickle_that_cannot_be_rebuilt_is_refused(saved_model: Path, tmp_path: Path) -> None:
    _tamper(saved_model, extra=_pickled(_RunsCode(tmp_path / "ran")))
    with pytest.raises(UnsafeModelFileError, match=r"model.zip holds 'extra' as a pickled object.*trusted=True"):
        OfflineSAC.load(saved_model, device="cpu")
    assert not (tmp_path / "ran").exists()


@pytest.mark.parametrize(
    ("literals", "message"),
    [
        ({"policy_class": "os.system"}, r"names policy class 'os.system', which is none of OfflineSAC's"),
        ({"policy_kwargs": {"activation_fn": {"class": "os.system"}}}, r"only imports classes of torch.nn, torch.optim"),
        ({"observation_space": {"low": [0], "high": [-1], "dtype": "float32"}}, "low > high"),
        ({"action_space": {"low": [0], "high": [1], "dtype": "object"}}, "not a literal Box"),
    ],
)
def test_tampered_literals_are_refused(saved_model: Path, literals: dict[str, Any], message: str) -> None:
    with zipfile.ZipFile(saved_model) as archive:
        stored = json.loads(archive.read("data"))["_literal_objects"]
    _tamper(saved_model, _literal_objects={**stored, **literals})
    with pytest.raises(UnsafeModelFileError, match=message):
        OfflineSAC.load(saved_model, device="cpu")


def _save_with_linear_learning_rate(path: Path) -> dict[str, Any]:
    """Save a model with a linear learning-rate schedule to ``path``; :return: its literals"""
    schedule = LinearSchedule(1e-3, 0, 1)
    model = OfflineSAC("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5, n=20), device="cpu", learning_rate=schedule,
                       policy_kwargs=small_net(), seed=0)  # fmt: skip
    model.save(path)
    with zipfile.ZipFile(path) as archive:
        return json.loads(archive.read("data"))["_literal_objects"]


def test_a_linear_learning_rate_is_rebuilt_from_literals(tmp_path: Path) -> None:
    assert _save_with_linear_learning_rate(tmp_path / "model.zip")["learning_rate"] == {"linear": [1e-3, 0, 1]}
    loaded = OfflineSAC.load(tmp_path / "model.zip", device="cpu")
    assert isinstance(loaded.learning_rate, LinearSchedule) and loaded.lr_schedule(0.5) == pytest.approx(5e-4)


@pytest.mark.parametrize("linear", [["os.system", 0.0, 1.0], [1e-3, float("nan"), 1.0]])
def test_a_tampered_linear_learning_rate_is_refused(tmp_path: Path, linear: list[Any]) -> None:
    stored = _save_with_linear_learning_rate(tmp_path / "model.zip")
    _tamper(tmp_path / "model.zip", _literal_objects={**stored, "learning_rate": {"linear": linear}})
    with pytest.raises(UnsafeModelFileError, match=r"neither a constant nor a literal linear one"):
        OfflineSAC.load(tmp_path / "model.zip", device="cpu")


def test_a_zip_without_literals_needs_trusted(tmp_path: Path) -> None:
    SAC("MlpPolicy", Bandit(), policy_kwargs=small_net(), device="cpu").save(tmp_path / "sb3.zip")
    with pytest.raises(UnsafeModelFileError, match=r"sb3.zip holds pickled objects \(.*\) and no literal description"):
        OfflineSAC.load(tmp_path / "sb3", device="cpu")
    assert OfflineSAC.load(tmp_path / "sb3", device="cpu", trusted=True).observation_space.shape == (2,)


def test_a_file_that_is_no_zip_is_refused_by_name(tmp_path: Path) -> None:
    (tmp_path / "model.zip").write_text("not a zip")
    with pytest.raises(UnsafeModelFileError, match=r"model.zip is not a model zip saved by SB3"):
        RLADSAC.load(tmp_path / "model.zip", device="cpu")


# Detector files


# The smallest network of each registered detector that saves
TINY: dict[str, dict[str, Any]] = {
    "deep_svdd": {"hidden_sizes": (8,), "rep_dim": 4},
    "dagmm": {"hidden_sizes": (8,), "estimation_hidden_sizes": (4,), "n_components": 2},
    "action_density": {"hidden_sizes": (8,), "n_components": 2},
    "vae": {"hidden_sizes": (8,), "n_samples": 2},
    "rnd": {"hidden_sizes": (8,), "embedding_dim": 4},
}
FIT: dict[str, Any] = {"epochs": 2, "batch_size": 64, "seed": 0, "device": "cpu"}
# Far more memory than any test machine has: building it for real would fail or swap
HUGE = 2**40
Checkpoint = dict[str, Any]


@pytest.fixture(scope="module")
def dataset() -> OfflineReplayBuffer:
    return bandit_dataset(noise=0.3, n=300)


@pytest.fixture(scope="module")
def fitted(dataset: OfflineReplayBuffer) -> dict[str, BaseDetector]:
    return {name: make_detector(name, **kwargs).fit(dataset, **FIT) for name, kwargs in TINY.items()}


@pytest.fixture
def svdd(fitted: dict[str, BaseDetector]) -> BaseDetector:
    return fitted["deep_svdd"]


def tampered(detector: BaseDetector, path: Path, change: Callable[[Checkpoint], None]) -> Path:
    """Save ``detector`` to ``path``, then apply ``change`` to the file's dictionary."""
    detector.save(path)
    checkpoint = th.load(path, weights_only=True)
    change(checkpoint)
    th.save(checkpoint, path)
    return path


def with_value(entry: str, key: str, value: Any, index: int = 0) -> Callable[[Checkpoint], None]:
    """A change that writes ``value`` at ``checkpoint[entry][key]``, or at its element ``index`` for a tensor."""

    def change(checkpoint: Checkpoint) -> None:
        if isinstance(checkpoint[entry][key], th.Tensor):
            checkpoint[entry][key].view(-1)[index] = value
        else:
            checkpoint[entry][key] = value

    return change


def refusal(path: Path) -> str:
    """The message of the DetectorFileError that loading ``path`` raises, checked to be one line naming the file."""
    with pytest.raises(DetectorFileError) as error:
        load_detector(path, device="cpu")
    message = str(error.value)
    assert str(path) in message and "\n" not in message, message
    return message


def test_every_saveable_detector_has_a_tiny_configuration() -> None:
    saveable = {name for name, cls in DETECTOR_REGISTRY.items() if not issubclass(cls, PyODDetector)}
    assert saveable == set(TINY)


@pytest.mark.parametrize("name", sorted(TINY))
def test_a_good_file_round_trips_exactly(fitted: dict[str, BaseDetector], name: str, tmp_path: Path) -> None:
    detector = fitted[name]
    path = tmp_path / f"{name}.pt"
    detector.save(path)
    loaded = load_detector(path, device="cpu")
    assert type(loaded) is type(detector) and loaded.get_params() == detector.get_params()
    assert loaded.calibration_stats == detector.calibration_stats
    assert (loaded.input_dim, loaded.action_dim, loaded.dataset_name) == (3, 1, "arrays")
    probe = bandit_dataset(noise=1.0, n=64, seed=5)
    assert th.equal(loaded.score(probe.observations, probe.actions), detector.score(probe.observations, probe.actions))


def test_a_file_of_format_version_2_still_loads(svdd: BaseDetector, tmp_path: Path) -> None:
    def as_version_2(checkpoint: Checkpoint) -> None:
        checkpoint["format_version"] = 2
        del checkpoint["dataset_name"]

    loaded = load_detector(tampered(svdd, tmp_path / "v2.pt", as_version_2), device="cpu")
    assert loaded.dataset_name is None
    observations, actions = np.zeros((4, 2), np.float32), np.zeros((4, 1), np.float32)
    assert th.equal(loaded.score(observations, actions), svdd.score(observations, actions))


# 1. NaN or inf in a stored tensor or statistic


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (with_value("state_dict", "encoder.0.weight", float("nan"), index=5), "state_dict tensor 'encoder.0.weight'"),
        (with_value("state_dict", "center", float("inf")), "state_dict tensor 'center'"),
        (with_value("calibration", "std", float("nan")), "calibration statistic 'std'"),
        (with_value("calibration", "iqr", float("-inf")), "calibration statistic 'iqr'"),
        (with_value("input_stats", "mean", float("inf"), index=1), "input mean"),
    ],
)
def test_non_finite_values_are_refused(
    svdd: BaseDetector, tmp_path: Path, change: Callable[[Checkpoint], None], field: str
) -> None:
    assert field in refusal(tampered(svdd, tmp_path / "nan.pt", change))


@settings(
    max_examples=25,
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(data=st.data(), bad=st.sampled_from([float("nan"), float("inf"), float("-inf")]))
def test_a_non_finite_value_anywhere_in_any_detector_is_found(
    fitted: dict[str, BaseDetector], tmp_path: Path, data: st.DataObject, bad: float
) -> None:
    detector = fitted[data.draw(st.sampled_from(sorted(TINY)), label="detector")]
    tensors = {key: value for key, value in detector.state_dict().items() if value.is_floating_point() and value.numel()}
    key = data.draw(st.sampled_from(sorted(tensors)), label="tensor")
    index = data.draw(st.integers(0, tensors[key].numel() - 1), label="index")
    path = tampered(detector, tmp_path / "bad.pt", with_value("state_dict", key, bad, index))
    assert f"state_dict tensor {key!r} holds NaN or infinite values" in refusal(path)


# 2. A zero or negative input std


@pytest.mark.parametrize("std", [0.0, -1.5])
def test_an_input_std_that_is_not_positive_is_refused(svdd: BaseDetector, tmp_path: Path, std: float) -> None:
    path = tampered(svdd, tmp_path / "std.pt", with_value("input_stats", "std", std, index=1))
    assert f"input std must be positive, but feature 1 has std {std!r}" in refusal(path)


# 3. Hyperparameters that would build networks of other sizes than the stored tensors, or that are no literals


@pytest.mark.parametrize(
    ("name", "kwarg", "value", "tensor"),
    [
        ("deep_svdd", "hidden_sizes", (HUGE,), "encoder.0.weight"),
        ("deep_svdd", "rep_dim", HUGE, "center"),
        ("dagmm", "n_components", HUGE, "mixture_weights"),
        ("action_density", "n_components", HUGE, "network.2.weight"),
        ("vae", "latent_dim", HUGE, "encoder.2.weight"),
        ("rnd", "embedding_dim", HUGE, "predictor.network.2.weight"),
    ],
)
def test_hyperparameters_that_build_other_shapes_are_refused_before_any_allocation(
    fitted: dict[str, BaseDetector], tmp_path: Path, name: str, kwarg: str, value: Any, tensor: str
) -> None:
    message = refusal(tampered(fitted[name], tmp_path / "sizes.pt", with_value("kwargs", kwarg, value)))
    assert f"state_dict tensor {tensor!r} of shape" in message and "does not match the shape" in message


def test_a_deeper_network_than_the_stored_tensors_is_refused(svdd: BaseDetector, tmp_path: Path) -> None:
    path = tampered(svdd, tmp_path / "deeper.pt", with_value("kwargs", "hidden_sizes", (8,) * 1000))
    assert "the state_dict lacks tensor 'decoder." in refusal(path)


def test_broadcast_tensors_that_declare_huge_shapes_are_refused(svdd: BaseDetector, tmp_path: Path) -> None:
    """A tensor of stride 0 declares any shape in a few bytes: with hyperparameters to match, the shapes agree."""
    with th.device("meta"):
        huge = DeepSVDD(**{**TINY["deep_svdd"], "hidden_sizes": (HUGE,)})
        huge._build_networks(3, 1)

    def broadcast(checkpoint: Checkpoint) -> None:
        checkpoint["kwargs"]["hidden_sizes"] = (HUGE,)
        for key, value in huge.state_dict().items():
            if value.shape != checkpoint["state_dict"][key].shape:
                checkpoint["state_dict"][key] = th.zeros((), dtype=value.dtype).expand(value.shape)

    path = tampered(svdd, tmp_path / "broadcast.pt", broadcast)
    assert path.stat().st_size < 100_000
    assert f"state_dict tensor 'encoder.0.weight' of shape ({HUGE}, 3) is not a dense CPU tensor" in refusal(path)


@pytest.mark.parametrize("value", [th.tensor([8]), (th.tensor(8),), {"width": 8}])
def test_hyperparameters_must_be_literals(svdd: BaseDetector, tmp_path: Path, value: Any) -> None:
    path = tampered(svdd, tmp_path / "literal.pt", with_value("kwargs", "hidden_sizes", value))
    assert "hyperparameter 'hidden_sizes' holds a" in refusal(path)


# 4. Files that are no torch files at all


def write_text(path: Path) -> None:
    path.write_text("hopper-medium detector, fitted on Tuesday\n")


def write_truncated(path: Path) -> None:
    th.save({"state_dict": {"weight": th.ones(1000)}}, path)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def write_model_zip(path: Path) -> None:
    """An SB3 model zip given where its detector file was expected."""
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("data", '{"policy_class": "MlpPolicy"}')


NOT_TORCH = "not a readable sb3-rlad detector file (a torch.save() file of tensors and primitive types only)"


@pytest.mark.parametrize(
    ("write", "reason"),
    [
        (write_text, NOT_TORCH),
        (lambda path: path.write_bytes(b""), NOT_TORCH),
        (write_truncated, NOT_TORCH),
        (write_model_zip, NOT_TORCH),
        (lambda path: path.mkdir(), "not a readable sb3-rlad detector file: Is a directory"),
    ],
)
def test_files_that_are_no_torch_files_are_refused(tmp_path: Path, write: Callable[[Path], None], reason: str) -> None:
    path = tmp_path / "detector.pt"
    write(path)
    assert reason in refusal(path)


@settings(
    max_examples=40,
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(content=st.binary(max_size=2_000))
def test_any_bytes_give_a_detector_file_error(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "bytes.pt"
    path.write_bytes(content)
    refusal(path)


# 5. The dataset a detector was fitted on


def test_the_observation_action_split_must_match_the_models_spaces(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    # Observation + action dimension 3, as the bandit's 2 + 1, but split 1 + 2
    detector = DeepSVDD(**TINY["deep_svdd"]).fit((rng.normal(size=(300, 1)), rng.normal(size=(300, 2))), **FIT)
    detector.save(tmp_path / "split.pt")
    for given_detector in (detector, tmp_path / "split.pt"):
        with pytest.raises(ValueError, match=r"observations of shape \(1,\) and actions of shape \(2,\), not the shapes "
                                             r"\(2,\) and \(1,\) of the model's spaces"):  # fmt: skip
            make(RLADSAC, bandit_dataset(noise=0.3, n=100), detector=given_detector)


def test_a_detector_fitted_on_another_dataset_gives_a_warning(tmp_path: Path) -> None:
    other = bandit_dataset(noise=0.3, n=300, seed=1)
    other.dataset_name = "bandit/other-behaviour-v0"
    make_detector("deep_svdd", **TINY["deep_svdd"]).fit(other, **FIT).save(tmp_path / "other.pt")
    assert th.load(tmp_path / "other.pt", weights_only=True)["dataset_name"] == "bandit/other-behaviour-v0"
    with pytest.warns(UserWarning, match="fitted on the dataset bandit/other-behaviour-v0, the model's is arrays"):
        model = make(RLADSAC, bandit_dataset(noise=0.3, n=100), detector=tmp_path / "other.pt")
    assert model.detector is not None and model.detector.dataset_name == "bandit/other-behaviour-v0"


def test_a_detector_fitted_on_the_models_dataset_gives_no_warning(
    svdd: BaseDetector, recwarn: pytest.WarningsRecorder
) -> None:
    make(RLADSAC, bandit_dataset(noise=0.3, n=100), detector=svdd)
    assert not [warning for warning in recwarn if "fitted on the dataset" in str(warning.message)]


# The command line


def test_the_cli_refuses_a_tampered_dataset_in_one_line_and_runs_nothing(
    minari_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    marker = tmp_path / "ran"
    _with_env_spec(minari_root, entry_point="os:system", kwargs={"command": f"touch {marker}"})
    argv = ["--algo", "sac", "--env", PENDULUM_DATASET_ID, "-n", "10", "--eval-freq", "5", "--eval-episodes", "1",
            "-f", str(tmp_path / "logs"), "--seed", "0", "--verbose", "0"]  # fmt: skip
    with pytest.raises(SystemExit) as exit_info:
        train.main(argv)
    assert exit_info.value.code == 2 and not marker.exists()
    assert "names entry point 'os:system'" in capsys.readouterr().err
    assert not list((tmp_path / "logs").rglob("*.yml"))


def test_the_cli_refuses_a_tampered_zip_in_one_line_and_runs_nothing(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    make_pendulum_dataset(n_steps=200, seed=0)
    model = OfflineSAC("MlpPolicy", dataset=PENDULUM_DATASET_ID, device="cpu", policy_kwargs=small_net(), batch_size=8)
    model.save(tmp_path / "agent.zip")
    _tamper(tmp_path / "agent.zip", extra=_pickled(_RunsCode(tmp_path / "ran")))
    argv = ["--algo", "sac", "--env", PENDULUM_DATASET_ID, "-i", str(tmp_path / "agent.zip"), "-n", "5",
            "--eval-freq", "0", "-f", str(tmp_path / "logs"), "--seed", "0", "--verbose", "0"]  # fmt: skip
    with pytest.raises(SystemExit) as exit_info:
        train.main(argv)
    assert exit_info.value.code == 2 and not (tmp_path / "ran").exists()
    assert "agent.zip holds 'extra' as a pickled object" in capsys.readouterr().err


def test_a_zip_of_another_algorithm_is_refused_naming_both(saved_model: Path, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture) -> None:  # fmt: skip
    """SB3 would load the OfflineSAC zip into RLADSAC, its RLAD settings silently at their defaults."""
    for trusted in (False, True):
        with pytest.raises(ModelClassError, match=r"model.zip was saved by OfflineSAC, not by RLADSAC: load it with Off"):
            RLADSAC.load(saved_model, device="cpu", trusted=trusted)
    assert OfflineSAC.load(saved_model, device="cpu").num_timesteps == 5
    make_pendulum_dataset(n_steps=200, seed=0)
    agent = OfflineSAC("MlpPolicy", dataset=PENDULUM_DATASET_ID, device="cpu", policy_kwargs=small_net(), batch_size=8)
    agent.save(tmp_path / "agent.zip")
    argv = ["--algo", "rlad_sac", "--env", PENDULUM_DATASET_ID, "-i", str(tmp_path / "agent.zip"), "-n", "5",
            "--eval-freq", "0", "-f", str(tmp_path / "logs"), "--seed", "0", "--verbose", "0"]  # fmt: skip
    with pytest.raises(SystemExit) as exit_info:
        train.main(argv)
    assert exit_info.value.code == 2 and not list((tmp_path / "logs").glob("rlad_sac/*"))  # no run folder left
    assert "was saved by OfflineSAC, not by RLADSAC: load it with OfflineSAC.load() (on the command line: --algo sac)" in (
        capsys.readouterr().err
    )
