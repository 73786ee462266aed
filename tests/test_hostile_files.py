"""
Tiny hostile files: each is refused in one line naming the file and the field at fault, in memory bounded by what
the file holds (measured with tracemalloc), and no evaluation runs for ever.
"""

import io
import json
import pickle
import re
import struct
import tracemalloc
import warnings
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
import test_hardening
import test_security
import torch as th
from gymnasium.envs.registration import EnvSpec
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from stable_baselines3.common.monitor import Monitor
from test_hardening import N_ROWS, _write_d4rl
from test_security import _tamper, _with_env_spec

from sb3_rlad import OfflineReplayBuffer, train
from sb3_rlad.common import dataset_loading, env_util
from sb3_rlad.common.callbacks import EvaluationBudgetError, OfflineEvalCallback, read_evaluations
from sb3_rlad.common.dataset_loading import MINARI_FIELDS, DatasetFileError
from sb3_rlad.common.env_util import MAX_EPISODE_STEPS, UnsafeEnvSpecError, make_env
from sb3_rlad.common.files import FileContentError
from sb3_rlad.common.reference_scores import ReferenceScores
from sb3_rlad.common.safe_load import MAX_DATA_BYTES, ModelFileError
from sb3_rlad.datasets import PENDULUM_DATASET_ID
from sb3_rlad.sac import OfflineSAC
from sb3_rlad.zoo.experiment import UNTRUSTED_FILE_ERRORS

from helpers import Bandit, bandit_dataset, small_net

# Fixtures of the other hostile-input tests: a Pendulum dataset's two files, a small saved OfflineSAC zip
pendulum_files = test_hardening.pendulum_files
saved_model = test_security.saved_model
# Each example rewrites the files of a function-scoped fixture
EXAMPLES = settings(max_examples=12, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])  # fmt: skip
# Peak of traced allocations a refused file may cost (a few copies of the small files these tests write)
SMALL_PEAK = 2**21


@contextmanager
def traced_peak() -> Iterator[list[int]]:
    """Trace the Python and numpy allocations of the block; the list holds their peak in bytes once it ends."""
    peak: list[int] = []
    tracemalloc.start()
    try:
        yield peak
    finally:
        peak.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()


@pytest.fixture
def fresh_pendulum(pendulum_files: tuple[Path, Path]) -> Callable[[], tuple[Path, Path]]:
    """:return: What writes the Pendulum dataset's files back as they were made (for each example), and gives them"""
    made = {path: path.read_bytes() for path in pendulum_files}

    def restored() -> tuple[Path, Path]:
        for path, content in made.items():
            path.write_bytes(content)
        return pendulum_files

    return restored


def one_line(error: pytest.ExceptionInfo[BaseException], name: Any) -> str:
    """:return: The error's message, checked to be one line naming ``name`` and one the command line reports so"""
    message = str(error.value)
    assert "\n" not in message and str(name) in message, message
    assert isinstance(error.value, UNTRUSTED_FILE_ERRORS)
    return message


# 1. A stored time limit that makes evaluations run for ever


@settings(max_examples=25, deadline=None, derandomize=True, database=None)
@given(steps=st.one_of(st.integers(MAX_EPISODE_STEPS + 1, 2**62), st.integers(-(2**62), 0), st.floats(1e6, 1e15)),
       trust_spec=st.booleans())  # fmt: skip
def test_a_time_limit_beyond_the_longest_episode_is_refused(steps: int | float, trust_spec: bool) -> None:
    """Pendulum never ends its episodes: a stored max_episode_steps of 1e12 made the first evaluation never end."""
    spec = EnvSpec("Pendulum-v1", "gymnasium.envs.classic_control.pendulum:PendulumEnv", max_episode_steps=steps)  # type: ignore[arg-type]
    with pytest.raises(UnsafeEnvSpecError, match=rf"has max_episode_steps {re.escape(repr(steps))}, not a whole number"):
        make_env(spec, trust_spec=trust_spec)


def test_the_cli_refuses_a_dataset_asking_for_endless_episodes_in_one_line(
    minari_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    _with_env_spec(minari_root, max_episode_steps=10**12)
    argv = ["--algo", "sac", "--env", PENDULUM_DATASET_ID, "-n", "2", "--eval-freq", "0", "-f", str(tmp_path / "logs"),
            "--seed", "0", "--verbose", "0", "-params", "batch_size:8"]  # fmt: skip
    message = test_hardening.refusal(train.main, argv, capsys)
    assert "has max_episode_steps 1000000000000, not a whole number of steps in [1, 1,000,000]" in message
    assert not list((tmp_path / "logs").rglob("*.yml"))


def test_an_env_without_a_time_limit_ends_its_episodes_at_the_step_budget(
    minari_root: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A stored max_episode_steps of null: the env has no time limit, the buffer's env ends episodes at the budget."""
    _with_env_spec(minari_root, max_episode_steps=None)
    monkeypatch.setattr(env_util, "MAX_EPISODE_STEPS", 30)
    buffer = OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")
    model = OfflineSAC("MlpPolicy", dataset=buffer, device="cpu", batch_size=8, seed=0, policy_kwargs=small_net())
    evaluation = OfflineEvalCallback(buffer, n_eval_episodes=2, eval_freq=5, verbose=0, max_episode_steps=30)
    with pytest.warns(UserWarning, match=r"An episode of Pendulum-v1 reached 30 steps without ending: truncated there"):
        model.learn(5, callback=evaluation)
    assert evaluation.evaluations_length == [[30, 30]]


class EndlessBandit(Bandit):
    """The bandit, whose episodes never end."""

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        observation, reward, _, _, info = super().step(action)
        return observation, reward, False, False, info


def test_an_evaluation_episode_beyond_the_step_budget_is_an_error_not_a_hang() -> None:
    model = OfflineSAC("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5, n=100), device="cpu", batch_size=8,
                       policy_kwargs=small_net())  # fmt: skip
    evaluation = OfflineEvalCallback(Monitor(EndlessBandit()), reference_scores=ReferenceScores(-2.0, 0.0, "test"),
                                     n_eval_episodes=1, eval_freq=5, verbose=0, max_episode_steps=20)  # fmt: skip
    with pytest.raises(EvaluationBudgetError, match=r"An evaluation episode ran 20 steps \(max_episode_steps\) without"):
        model.learn(5, callback=evaluation)


# 2. Tiny files that declare huge data


@EXAMPLES
@given(field=st.sampled_from(["observations", "actions", "rewards", "terminals", "timeouts", "next_observations"]),
       rows=st.integers(5 * 10**5, 2 * 10**6), width=st.integers(8, 16),
       layout=st.sampled_from(["contiguous", "chunked", "gzip"]))  # fmt: skip
def test_a_d4rl_file_declaring_data_it_does_not_store_is_refused_in_bounded_memory(
    tmp_path_factory: pytest.TempPathFactory, field: str, rows: int, width: int, layout: str
) -> None:
    """A few kilobytes that declare 32 MB to 256 MB: unwritten (reading gives the fill value), chunked or compressed."""
    path = _write_d4rl(tmp_path_factory.mktemp("d4rl") / "hopper_medium-v2.hdf5")
    with h5py.File(path, "r+") as file:
        file.pop(field, None)
        options = {"chunks": True} if layout == "chunked" else {"compression": "gzip"} if layout == "gzip" else {}
        file.create_dataset(field, shape=(rows, width), dtype=np.float64, **options)
    assert path.stat().st_size < 20_000
    with traced_peak() as peak, pytest.raises(DatasetFileError) as error:
        OfflineReplayBuffer.from_d4rl_hdf5(path, device="cpu")
    assert f"'{field}' of shape ({rows}, {width}) the largest) but the file stores" in one_line(error, path)
    assert peak[0] < SMALL_PEAK


def test_a_d4rl_file_of_compressed_zeros_is_refused_and_one_of_compressed_data_loads(tmp_path: Path) -> None:
    """gzip stores a million rows of zeros in 1/1000 of their size, real observations in most of theirs."""
    rng = np.random.default_rng(0)
    n_rows = 10**6
    zeros = _write_d4rl(tmp_path / "hopper_medium-v2.hdf5")
    with h5py.File(zeros, "r+") as file:
        for key in ("observations", "actions", "rewards", "terminals", "timeouts"):
            del file[key]
            file.create_dataset(key, data=np.zeros((n_rows, 11) if key == "observations" else (n_rows,)), compression="gzip")
    with traced_peak() as peak, pytest.raises(DatasetFileError, match=r"less than 1/100 \(MAX_HDF5_INFLATION\)"):
        OfflineReplayBuffer.from_d4rl_hdf5(zeros, device="cpu")
    assert peak[0] < SMALL_PEAK
    real = tmp_path / "real" / "hopper_medium-v2.hdf5"
    real.parent.mkdir()
    with h5py.File(real, "w") as file:
        for key, value in {"observations": rng.normal(size=(5000, 11)), "actions": rng.uniform(-1, 1, (5000, 3)),
                           "rewards": rng.normal(size=5000), "terminals": np.zeros(5000, bool),
                           "timeouts": np.arange(5000) % 1000 == 999}.items():  # fmt: skip
            file.create_dataset(key, data=value, compression="gzip", shuffle=True)
    assert len(OfflineReplayBuffer.from_d4rl_hdf5(real, device="cpu").rewards) == 5000 - 5  # the timed-out rows


def test_a_d4rl_field_kept_in_another_file_is_refused(tmp_path: Path) -> None:
    """An external dataset reads whatever file it names: a dataset file must hold its data itself."""
    (tmp_path / "elsewhere").write_bytes(bytes(8 * N_ROWS))
    path = _write_d4rl(tmp_path / "hopper_medium-v2.hdf5")
    with h5py.File(path, "r+") as file:
        del file["rewards"]
        file.create_dataset(
            "rewards", shape=(N_ROWS,), dtype=np.float64, external=[(str(tmp_path / "elsewhere"), 0, 8 * N_ROWS)]
        )
    with pytest.raises(DatasetFileError) as error:
        OfflineReplayBuffer.from_d4rl_hdf5(path, device="cpu")
    assert one_line(error, path) == f"{path}: 'rewards' keeps its data outside the file (an external or virtual dataset)"


@EXAMPLES
@given(rows=st.integers(10_001, 10**6))
def test_a_file_declaring_more_transitions_than_the_limit_is_refused(
    tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch, rows: int
) -> None:
    monkeypatch.setattr(dataset_loading, "MAX_TRANSITIONS", 10_000)
    path = _write_d4rl(tmp_path_factory.mktemp("d4rl") / "hopper_medium-v2.hdf5")
    with h5py.File(path, "r+") as file:
        del file["rewards"]
        file.create_dataset("rewards", shape=(rows,), dtype=np.float32)
    with traced_peak() as peak, pytest.raises(DatasetFileError) as error:
        OfflineReplayBuffer.from_d4rl_hdf5(path, device="cpu")
    assert f"declares {rows:,} transitions, more than MAX_TRANSITIONS (10,000)" in one_line(error, path)
    assert peak[0] < SMALL_PEAK


@EXAMPLES
@given(field=st.sampled_from(MINARI_FIELDS), rows=st.integers(5 * 10**5, 2 * 10**6), width=st.integers(8, 16))
def test_a_minari_episode_declaring_data_it_does_not_store_is_refused_in_bounded_memory(
    fresh_pendulum: Callable[[], tuple[Path, Path]], field: str, rows: int, width: int
) -> None:
    data_file, _ = fresh_pendulum()
    with h5py.File(data_file, "r+") as file:
        del file[f"episode_0/{field}"]
        file.create_dataset(f"episode_0/{field}", shape=(rows, width), dtype=np.float64)
    with traced_peak() as peak, pytest.raises(DatasetFileError) as error:
        OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")
    assert f"episode 0 '{field}' of shape ({rows}, {width}) the largest" in one_line(error, data_file)
    assert peak[0] < SMALL_PEAK


@EXAMPLES
@given(key=st.sampled_from(["total_episodes", "total_steps"]),
       value=st.one_of(st.integers(10**7 + 1, 10**15), st.integers(-(10**12), -1),
                       st.sampled_from([1e12, 5e7, "1e12", None])))  # fmt: skip
def test_a_minari_metadata_declaring_huge_counts_is_refused_in_bounded_memory(
    fresh_pendulum: Callable[[], tuple[Path, Path]], key: str, value: Any
) -> None:
    """total_episodes 1e12 raised a MemoryError, 5e7 took 724 MB before a KeyError: Minari allocates the episode ids."""
    _, metadata_file = fresh_pendulum()
    metadata = json.loads(metadata_file.read_text())
    metadata[key] = value
    metadata_file.write_text(json.dumps(metadata))
    with traced_peak() as peak, pytest.raises(DatasetFileError) as error:
        OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")
    assert f"gives {key} {value!r}, not a whole number in [0, 10,000,000]" in one_line(error, metadata_file)
    assert peak[0] < SMALL_PEAK


@EXAMPLES
@given(total_episodes=st.integers(2, 5 * 10**6))
def test_a_minari_metadata_declaring_more_episodes_than_its_file_holds_is_refused(
    fresh_pendulum: Callable[[], tuple[Path, Path]], total_episodes: int
) -> None:
    data_file, metadata_file = fresh_pendulum()
    metadata = json.loads(metadata_file.read_text())
    metadata["total_episodes"] = total_episodes
    metadata_file.write_text(json.dumps(metadata))
    with traced_peak() as peak, pytest.raises(DatasetFileError) as error:
        OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")
    assert f"gives total_episodes {total_episodes:,} but {data_file} holds 1 episodes" in one_line(error, metadata_file)
    assert peak[0] < SMALL_PEAK


def _declaring(archive: bytes, entry: str, size: int) -> bytes:
    """:return: The zip with the decompressed size of ``entry`` in its central directory (what readers trust) set"""
    patched = bytearray(archive)
    header = patched.find(b"PK\x01\x02")
    while header >= 0:
        name_length = struct.unpack_from("<H", patched, header + 28)[0]
        if patched[header + 46 : header + 46 + name_length] == entry.encode():
            struct.pack_into("<I", patched, header + 24, size)
            return bytes(patched)
        header = patched.find(b"PK\x01\x02", header + 46)
    raise AssertionError(f"no entry {entry}")


@pytest.fixture
def inflating_model(saved_model: Path) -> tuple[Path, bytes]:
    """The saved zip, its JSON ``data`` padded with 64 MiB of spaces (still valid JSON): 64 KiB compressed."""
    with zipfile.ZipFile(saved_model) as archive:
        contents = {name: archive.read(name) for name in archive.namelist()}
    contents["data"] += b" " * (64 * 2**20)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, content in contents.items():
            archive.writestr(name, content)
    return saved_model, buffer.getvalue()


@EXAMPLES
@given(declared=st.one_of(st.none(), st.integers(0, 2**32 - 1)))
def test_a_model_zip_whose_data_inflates_beyond_the_limit_is_refused_in_bounded_memory(
    inflating_model: tuple[Path, bytes], declared: int | None
) -> None:
    """A 4.3 MB zip whose data inflated to 1.5 GB took 3.5 GB; its declared size (None: the true one) may lie."""
    path, archive = inflating_model
    path.write_bytes(archive if declared is None else _declaring(archive, "data", declared))
    assert path.stat().st_size < 2**20
    with traced_peak() as peak, pytest.raises(ModelFileError) as error:
        OfflineSAC.load(path, device="cpu")
    one_line(error, path)
    assert peak[0] < 2 * MAX_DATA_BYTES + 2**22  # a lying size is read up to its declared one


# 3. A compile that fails


def test_a_failed_compile_falls_back_to_the_eager_update_with_one_warning(monkeypatch: pytest.MonkeyPatch) -> None:
    """What a killed compile left: two empty .so files in inductor's cache, and the next run's compile failing."""
    calls = []

    def poisoned_compile(step: Any, **_: Any) -> Any:
        def compiled(*args: Any) -> Any:
            calls.append(args)
            raise RuntimeError("InductorError: OSError: cxy.so: file too short")

        return compiled

    monkeypatch.setattr(th, "compile", poisoned_compile)
    dataset = bandit_dataset(noise=0.5, n=200)
    models = [OfflineSAC("MlpPolicy", Bandit(), dataset=dataset, device="cpu", batch_size=16, seed=0,
                         policy_kwargs=small_net(), compile_update=compiled) for compiled in (True, False)]  # fmt: skip
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for model in models:
            th.manual_seed(1)
            model.learn(6)
    failures = [warning for warning in caught if "torch.compile of the gradient step failed" in str(warning.message)]
    assert len(failures) == 1 and "file too short" in str(failures[0].message)
    assert len(calls) == 1  # never compiled again
    compiled, eager = (model.policy.state_dict() for model in models)
    for (name, ours), theirs in zip(compiled.items(), eager.values(), strict=True):
        th.testing.assert_close(ours, theirs, msg=name)
    assert models[0].num_timesteps == 6


# 4. Files that lack what loading needs


@EXAMPLES
@given(lengths=st.fixed_dictionaries({field: st.integers(0, 3) for field in MINARI_FIELDS}))
def test_a_minari_episode_of_any_lengths_loads_whole_or_is_refused_by_episode(
    fresh_pendulum: Callable[[], tuple[Path, Path]], lengths: dict[str, int]
) -> None:
    """A length 0 raised "cannot reshape array of size 0"; lengths that disagree are named with their field."""
    data_file, _ = fresh_pendulum()
    with h5py.File(data_file, "r+") as file:
        for field, length in lengths.items():
            values = file[f"episode_0/{field}"][:length]
            del file[f"episode_0/{field}"]
            file[f"episode_0/{field}"] = values
    n_steps = lengths["actions"]
    consistent = n_steps >= 1 and lengths["observations"] == n_steps + 1
    consistent &= all(lengths[field] == n_steps for field in ("rewards", "terminations", "truncations"))
    if consistent:
        assert OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu").buffer_size == n_steps
        return
    with pytest.raises(DatasetFileError, match=rf"^{PENDULUM_DATASET_ID} episode 0(:| has no steps)") as error:
        OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")
    one_line(error, PENDULUM_DATASET_ID)


@pytest.mark.parametrize("field", MINARI_FIELDS)
def test_a_minari_episode_without_a_field_is_refused_naming_it(pendulum_files: tuple[Path, Path], field: str) -> None:
    data_file, _ = pendulum_files
    with h5py.File(data_file, "r+") as file:
        del file[f"episode_0/{field}"]
    with pytest.raises(DatasetFileError) as error:
        OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")
    assert one_line(error, data_file) == f"{PENDULUM_DATASET_ID} episode 0 has no '{field}' in {data_file}"


def test_the_cli_refuses_a_minari_episode_without_rewards_in_one_line(
    pendulum_files: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    data_file, _ = pendulum_files
    with h5py.File(data_file, "r+") as file:
        del file["episode_0/rewards"]
    argv = ["--algo", "sac", "--env", PENDULUM_DATASET_ID, "-n", "2", "-f", str(tmp_path), "--verbose", "0"]
    message = test_hardening.refusal(train.main, argv, capsys)
    assert message.endswith(f"error: {PENDULUM_DATASET_ID} episode 0 has no 'rewards' in {data_file}\n")


def test_the_cli_refuses_a_minari_episode_of_actions_outside_its_space_in_one_line(
    pendulum_files: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    data_file, _ = pendulum_files
    with h5py.File(data_file, "r+") as file:
        file["episode_0/actions"][3, 0] = 7.5  # Pendulum's torque lies in [-2, 2]
    argv = ["--algo", "sac", "--env", PENDULUM_DATASET_ID, "-n", "2", "-f", str(tmp_path), "--verbose", "0"]
    message = test_hardening.refusal(train.main, argv, capsys)
    assert "1 actions lie outside [-2, 2], the first at row 3, column 0: 7.5" in message


def _rezipped(path: Path, change: dict[str, bytes | None]) -> None:
    """Rewrite the zip with entries replaced (None: removed)."""
    with zipfile.ZipFile(path) as archive:
        contents: dict[str, bytes | None] = {name: archive.read(name) for name in archive.namelist()}
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in {**contents, **change}.items():
            if content is not None:
                archive.writestr(name, content)


@pytest.mark.parametrize(
    ("key", "entry", "message"),
    [
        ("observation_space", None, "its 'data' entry lacks observation_space, which loading needs"),
        ("policy_class", None, "its 'data' entry lacks policy_class, which loading needs"),
        (None, "policy.pth", "has no 'policy.pth' entry (the policy's weights)"),
        (None, "critic.optimizer.pth", "cannot be loaded by OfflineSAC: Names of parameters do not match"),
    ],
)
def test_a_model_zip_without_what_loading_needs_is_refused_naming_it(
    saved_model: Path, key: str | None, entry: str | None, message: str
) -> None:
    """Each raised a KeyError from SB3's load()."""
    if key is not None:
        _tamper(saved_model, **{key: None})
    if entry is not None:
        _rezipped(saved_model, {entry: None})
    for trusted in (False, True):
        with pytest.raises(ModelFileError) as error:
            OfflineSAC.load(saved_model, device="cpu", trusted=trusted)
        assert message in one_line(error, saved_model)


class _Pickled:
    """Unpickling it calls a function: what weights_only refuses."""

    def __reduce__(self) -> tuple[Any, ...]:
        return print, ("ran",)


@pytest.mark.parametrize(
    "content",
    [pickle.dumps(_Pickled()), b"\x80\x04garbage", b"", b"PK\x03\x04 not a zip"],
    ids=["pickle", "garbage", "empty", "broken-zip"],
)
def test_weights_that_are_no_weights_only_torch_file_are_refused_in_one_line(saved_model: Path, content: bytes) -> None:
    """torch's UnpicklingError is eight lines that name no file."""
    _rezipped(saved_model, {"policy.pth": content})
    with pytest.raises(ModelFileError) as error:
        OfflineSAC.load(saved_model, device="cpu")
    assert "entry 'policy.pth' is not a torch file of tensors and primitive types" in one_line(error, saved_model)


@EXAMPLES
@given(data=st.data())
def test_any_entry_missing_or_garbled_loads_or_is_refused_in_one_line(saved_model: Path, data: st.DataObject) -> None:
    with zipfile.ZipFile(saved_model) as archive:
        names = archive.namelist()
    entry = data.draw(st.sampled_from(names), label="entry")
    content = data.draw(st.one_of(st.none(), st.binary(max_size=64)), label="content")
    original = saved_model.read_bytes()
    _rezipped(saved_model, {entry: content})
    try:
        OfflineSAC.load(saved_model, device="cpu")
    except ModelFileError as error:
        assert "\n" not in str(error) and str(saved_model) in str(error)
    finally:
        saved_model.write_bytes(original)


def _evaluations(path: Path, **arrays: Any) -> Path:
    defaults = {"timesteps": np.array([100, 200]), "results": np.zeros((2, 3)), "ep_lengths": np.ones((2, 3), int),
                "normalized_scores": np.zeros((2, 3)), "online_timesteps": np.zeros(2, int)}  # fmt: skip
    np.savez(path, **{**defaults, **arrays})
    return path


@pytest.mark.parametrize(
    ("arrays", "problem"),
    [
        ({"results": np.array([[1.0, "x", None]] * 2, dtype=object)}, r"'results.npy' holds Python objects"),
        ({"ep_lengths": np.ones((3, 3))}, r"'ep_lengths' holds float64 of shape \(3, 3\), expected numbers of shape \(2, 3\)"),
        ({"timesteps": np.array(["a", "b"])}, r"'timesteps' holds <U1 of shape \(2,\)"),
    ],
)
def test_an_evaluations_file_of_other_arrays_is_refused_by_name(tmp_path: Path, arrays: dict[str, Any], problem: str) -> None:
    """An object array raised numpy's ValueError, which names no file."""
    path = _evaluations(tmp_path / "evaluations.npz", **arrays)
    evaluation = OfflineEvalCallback(Monitor(Bandit()), reference_scores=ReferenceScores(-2.0, 0.0, "test"), verbose=0)
    with pytest.raises(FileContentError, match=problem) as error:
        evaluation.restore_evaluations(str(path), until=100)
    one_line(error, path)


@EXAMPLES
@given(rows=st.integers(10**6, 10**8))
def test_an_evaluations_file_declaring_a_huge_array_is_refused_in_bounded_memory(
    tmp_path_factory: pytest.TempPathFactory, rows: int
) -> None:
    path = _evaluations(tmp_path_factory.mktemp("run") / "evaluations.npz")
    with zipfile.ZipFile(path) as archive:
        contents = {name: archive.read(name) for name in archive.namelist()}
    header = contents["timesteps.npy"]
    declared = header.replace(b"(2,), }", f"({rows},), }}".encode()).replace(b" " * (len(str(rows)) - 1) + b"\n", b"\n", 1)
    assert len(declared) == len(header)
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in {**contents, "timesteps.npy": declared}.items():
            archive.writestr(name, content)
    with traced_peak() as peak, pytest.raises(FileContentError) as error:
        read_evaluations(path)
    assert f"'timesteps.npy' declares shape ({rows},)" in one_line(error, path)
    assert peak[0] < SMALL_PEAK
