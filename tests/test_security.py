"""Files from strangers: a dataset's env spec and a model zip load without running the code they name."""

import base64
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import cloudpickle
import numpy as np
import pytest
import torch as th
from gymnasium.envs.registration import EnvSpec
from stable_baselines3 import SAC

from sb3_rlad import OfflineReplayBuffer
from sb3_rlad.common.env_util import UnsafeEnvSpecError, registered_spec
from sb3_rlad.common.safe_load import UnsafeModelFileError
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.rlad_sac import RLADSAC
from sb3_rlad.sac import OfflineSAC

from helpers import Bandit, bandit_dataset, small_net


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


def test_a_zip_without_literals_needs_trusted(tmp_path: Path) -> None:
    SAC("MlpPolicy", Bandit(), policy_kwargs=small_net(), device="cpu").save(tmp_path / "sb3.zip")
    with pytest.raises(UnsafeModelFileError, match=r"sb3.zip holds pickled objects \(.*\) and no literal description"):
        OfflineSAC.load(tmp_path / "sb3", device="cpu")
    assert OfflineSAC.load(tmp_path / "sb3", device="cpu", trusted=True).observation_space.shape == (2,)


def test_a_file_that_is_no_zip_is_refused_by_name(tmp_path: Path) -> None:
    (tmp_path / "model.zip").write_text("not a zip")
    with pytest.raises(UnsafeModelFileError, match=r"model.zip is not a model zip saved by SB3"):
        RLADSAC.load(tmp_path / "model.zip", device="cpu")
