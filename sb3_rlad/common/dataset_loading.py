"""Reading offline datasets (Minari, D4RL HDF5, arrays, SB3 replay buffers) into checked chunks of transitions."""

import json
import os
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import h5py
import minari
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from minari.storage.datasets_root_dir import get_dataset_path
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.preprocessing import is_image_space

from sb3_rlad.common.files import FileContentError
from sb3_rlad.common.reference_scores import D4RL_GYMNASIUM_ENVS, ReferenceScores, d4rl_reference_scores, env_family
from sb3_rlad.common.validation import is_whole_number

D4RL_REQUIRED_KEYS = ("observations", "actions", "rewards", "terminals", "timeouts")
# The D4RL fields with one number per row
D4RL_SCALAR_KEYS = ("rewards", "terminals", "timeouts")
# The fields of a Minari episode, and the file that holds the episodes of an HDF5 dataset
MINARI_FIELDS = ("observations", "actions", "rewards", "terminations", "truncations")
MINARI_DATA_FILE = "main_data.hdf5"
FLOAT32_MAX = float(np.finfo(np.float32).max)

# Limits on what a dataset file may ask for, checked before anything is allocated:
# the transitions of one dataset (the largest D4RL and Minari datasets hold 2 million)
MAX_TRANSITIONS = 10_000_000
# the size of a Minari dataset's metadata.json
MAX_METADATA_BYTES = 2**24
# the magnitude of a reference return (D4RL's largest is about 12,000)
MAX_REFERENCE_SCORE = 1e9
# the bytes an HDF5 file's shapes may declare for the data read, per byte it stores for them, beyond the first
# HDF5_FREE_BYTES: reading allocates what the shapes declare, and unwritten or compressed data (gzip reaches 1000x on
# zeros) would let a file of kilobytes declare gigabytes
MAX_HDF5_INFLATION = 100
HDF5_FREE_BYTES = 2**24


class DatasetFileError(FileContentError):
    """A dataset file that cannot be used: corrupt, beyond a limit or lacking a field; the message names it."""


class TransitionChunk(NamedTuple):
    """Consecutive transitions of one source, as flat arrays; an episode ends where it terminates or is truncated."""

    observations: np.ndarray
    next_observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    label: str


@dataclass
class DataSource:
    """One dataset before concatenation."""

    name: str
    chunks: list[TransitionChunk]
    observation_space: spaces.Box
    action_space: spaces.Box
    env_spec: EnvSpec | str | None
    reference_scores: ReferenceScores | None
    # The actions are SB3's, rescaled to [-1, 1] already (a replay buffer's), not in the action space's units
    scaled_actions: bool = False


# Loading


def load_minari(dataset_id: str, download: bool) -> minari.MinariDataset:
    try:
        return _open_minari(dataset_id)
    except FileNotFoundError:
        pass
    offline = os.environ.get("HF_HUB_OFFLINE", "0").lower() in ("1", "true", "yes", "on")
    if download and not offline:
        try:
            minari.download_dataset(dataset_id)
        except Exception as error:
            raise ValueError(f"Could not download Minari dataset '{dataset_id}': {error}") from error
        return _open_minari(dataset_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        local_ids = sorted(minari.list_local_datasets())
    root = os.environ.get("MINARI_DATASETS_PATH", "unset, so ~/.minari/datasets")
    advice = (
        "download=True cannot fetch it because HF_HUB_OFFLINE is set"
        if download
        else f"download it with `minari download {dataset_id}` or from_minari(..., download=True)"
    )
    raise FileNotFoundError(
        f"Minari dataset '{dataset_id}' is not in the local Minari root (MINARI_DATASETS_PATH: {root}). "
        f"Local datasets: {', '.join(local_ids) or 'none'}. To use it, {advice}, "
        "or point MINARI_DATASETS_PATH at a folder that holds it."
    )


def _open_minari(dataset_id: str) -> minari.MinariDataset:
    """``minari.load_dataset`` with errors that name the dataset's folder and the file at fault."""
    try:
        check_minari_metadata(dataset_id, get_dataset_path(dataset_id) / "data")
        return minari.load_dataset(dataset_id)
    except (FileNotFoundError, DatasetFileError):
        raise
    except json.JSONDecodeError as error:
        raise DatasetFileError(
            f"Minari dataset '{dataset_id}': {get_dataset_path(dataset_id) / 'data' / 'metadata.json'} is not valid "
            f"JSON ({error}); delete the dataset's folder and download or write it again"
        ) from error
    except (OSError, KeyError, ValueError) as error:
        raise _unreadable(dataset_id, get_dataset_path(dataset_id) / "data", error) from error


def _unreadable(dataset_id: str, folder: Any, error: Exception) -> DatasetFileError:
    return DatasetFileError(f"Cannot read Minari dataset '{dataset_id}' in {folder} (truncated or corrupt?): {error}")


def check_minari_metadata(dataset_id: str, folder: Path) -> None:
    """
    Refuse a Minari dataset's ``metadata.json`` that asks for more than its data holds, before Minari allocates
    what it declares: its size, its episode count (that of the episodes in the HDF5 file) and its step count.

    :param dataset_id: The dataset
    :param folder: Its ``data`` folder (one without a ``metadata.json`` is left to Minari's own error)
    :raise DatasetFileError: For a count or size beyond :data:`MAX_METADATA_BYTES` and :data:`MAX_TRANSITIONS`
    """
    path = folder / "metadata.json"
    if not path.is_file():
        return
    if path.stat().st_size > MAX_METADATA_BYTES:
        raise DatasetFileError(
            f"Minari dataset '{dataset_id}': {path} holds more than MAX_METADATA_BYTES ({MAX_METADATA_BYTES:,})"
        )
    metadata = json.loads(path.read_bytes())
    counts = metadata if isinstance(metadata, dict) else {}
    for key in ("total_episodes", "total_steps"):
        if not (is_whole_number(counts.get(key), 0) and counts[key] <= MAX_TRANSITIONS):
            raise DatasetFileError(
                f"Minari dataset '{dataset_id}': {path} gives {key} {counts.get(key)!r}, not a whole number in "
                f"[0, {MAX_TRANSITIONS:,}] (MAX_TRANSITIONS)"
            )
    data_file = folder / MINARI_DATA_FILE
    if counts.get("data_format") == "hdf5" and data_file.is_file():
        with h5py.File(data_file, "r") as file:
            n_episodes = len(file)
        if counts["total_episodes"] != n_episodes:
            raise DatasetFileError(
                f"Minari dataset '{dataset_id}': {path} gives total_episodes {counts['total_episodes']:,} but "
                f"{data_file} holds {n_episodes:,} episodes"
            )


def minari_source(dataset: minari.MinariDataset) -> DataSource:
    """
    :param dataset: A Minari dataset
    :return: Its episodes, checked
    :raise DatasetFileError: For a file whose content cannot be used, naming the episode and field at fault
    """
    with _file_errors():
        return _minari_source(dataset)


def _minari_source(dataset: minari.MinariDataset) -> DataSource:
    name = dataset.spec.dataset_id
    raw_obs_space, raw_action_space = dataset.observation_space, dataset.action_space
    obs_space, action_space = check_spaces(name, raw_obs_space, raw_action_space)
    try:
        check_minari_episodes(dataset)
        # Read to the end first: Minari's reader holds the file open until then, also after an error of a chunk
        episodes = list(dataset.iterate_episodes())
    except (OSError, KeyError) as error:
        raise _unreadable(name, dataset.storage.data_path, error) from error
    chunks = [_minari_chunk(episode, name, raw_obs_space, raw_action_space) for episode in episodes]
    for chunk in chunks:
        check_chunk(chunk, obs_space, action_space)
    metadata = dataset.storage.metadata
    reference_scores = None
    if metadata.get("ref_min_score") is not None and metadata.get("ref_max_score") is not None:
        low, high = (_reference_score(name, metadata, key) for key in ("ref_min_score", "ref_max_score"))
        if low == high:
            raise ValueError(
                f"Minari dataset '{name}': ref_min_score and ref_max_score are both {low:g}, which normalizes no score"
            )
        reference_scores = ReferenceScores(low, high, f"Minari metadata of {name}")
    return DataSource(name, chunks, obs_space, action_space, dataset.spec.env_spec, reference_scores)


def _reference_score(name: str, metadata: dict[str, Any], key: str) -> float:
    """:return: A reference return of a dataset's metadata, refused unless a number of at most MAX_REFERENCE_SCORE"""
    value = metadata[key]
    number = float(value) if isinstance(value, int | float) and not isinstance(value, bool) else float("nan")
    if not abs(number) <= MAX_REFERENCE_SCORE:
        raise ValueError(
            f"Minari dataset '{name}': {key} must be a finite number of at most {MAX_REFERENCE_SCORE:g} in magnitude "
            f"(MAX_REFERENCE_SCORE), got {value!r}"
        )
    return number


def check_minari_episodes(dataset: minari.MinariDataset) -> None:
    """
    Refuse, before anything is read, an episode of an HDF5 Minari dataset that lacks a field, and episodes whose
    declared shapes hold more than the file stores (:func:`check_stored_sizes`) or than :data:`MAX_TRANSITIONS`.

    :param dataset: A Minari dataset (one in another format than HDF5 is not checked)
    :raise DatasetFileError: Naming the episode and field at fault
    """
    if dataset.storage.metadata.get("data_format") != "hdf5":
        return
    name, path = dataset.spec.dataset_id, dataset.storage.data_path / MINARI_DATA_FILE
    datasets: dict[str, h5py.Dataset] = {}
    n_transitions = 0
    with h5py.File(path, "r") as file:
        for episode_id in dataset.episode_indices:
            label = f"{name} episode {episode_id}"
            group = file.get(f"episode_{episode_id}")
            missing = [field for field in MINARI_FIELDS if not isinstance(group, h5py.Group) or field not in group]
            if missing:
                raise DatasetFileError(f"{label} has no {', '.join(map(repr, missing))} in {path}")
            n_transitions += len(group["rewards"]) if isinstance(group["rewards"], h5py.Dataset) else 0
            datasets |= _datasets_in(group, label)
        check_transitions(name, n_transitions)
        check_stored_sizes(path, datasets)


def _datasets_in(group: h5py.Group, label: str) -> dict[str, h5py.Dataset]:
    """:return: The datasets under ``group``, by their names in messages (``label`` and their path in the group)"""
    datasets: dict[str, h5py.Dataset] = {}

    def collect(name: str, item: Any) -> None:
        if isinstance(item, h5py.Dataset):
            datasets[f"{label} '{name}'"] = item

    group.visititems(collect)
    return datasets


def _minari_chunk(
    episode: minari.EpisodeData, name: str, obs_space: spaces.Space, action_space: spaces.Space
) -> TransitionChunk:
    label = f"{name} episode {episode.id}"
    observations = flatten_items(episode.observations, obs_space, label)
    actions = flatten_items(episode.actions, action_space, label)
    if len(actions) == 0:
        raise ValueError(f"{label} has no steps (no actions)")
    if len(observations) != len(actions) + 1:
        raise ValueError(f"{label}: {len(observations)} observations for {len(actions)} actions (expected one more)")
    return TransitionChunk(
        observations[:-1],
        observations[1:],
        actions,
        np.asarray(episode.rewards),
        as_flags(episode.terminations, label, "terminations"),
        as_flags(episode.truncations, label, "truncations"),
        label,
    )


def d4rl_source(path: Path, env_id: str | None, reference_scores: ReferenceScores | None) -> DataSource:
    """
    :param path: A D4RL HDF5 file
    :param env_id: Its env; default: the one of its file name's env family
    :param reference_scores: Its reference returns; default: D4RL's of its env family
    :return: Its transitions, checked
    :raise DatasetFileError: For a file whose content cannot be used, naming the field at fault
    """
    with _file_errors():
        return _d4rl_source(path, env_id, reference_scores)


def _d4rl_source(path: Path, env_id: str | None, reference_scores: ReferenceScores | None) -> DataSource:
    arrays = read_d4rl_arrays(path)
    name = str(path)
    observations, actions = arrays["observations"], arrays["actions"]
    n_rows = len(observations)
    for key, array in arrays.items():
        if len(array) != n_rows:
            shapes = ", ".join(f"{k} {v.shape}" for k, v in arrays.items())
            raise ValueError(f"{name}: '{key}' has {len(array)} rows but 'observations' has {n_rows} ({shapes})")
        if key in D4RL_SCALAR_KEYS and array.shape not in ((n_rows,), (n_rows, 1)):
            raise ValueError(f"{name}: '{key}' has shape {array.shape}, expected ({n_rows},): one value per row")
    terminations = as_flags(arrays["terminals"].reshape(-1), name, "terminals")
    truncations = as_flags(arrays["timeouts"].reshape(-1), name, "timeouts") & ~terminations
    if "next_observations" in arrays:
        next_observations, keep = arrays["next_observations"], np.ones(n_rows, dtype=bool)
    else:
        next_observations = np.concatenate([observations[1:], observations[-1:]])
        next_observations[terminations] = observations[terminations]
        # A timed-out row (and the file's last row) has no recorded successor.
        keep = ~truncations
        keep[-1] &= terminations[-1]
    family = env_family(path.stem)
    env_id = env_id or D4RL_GYMNASIUM_ENVS.get(family)
    reference_scores = reference_scores or d4rl_reference_scores(family)
    obs_space, action_space = check_spaces(
        name, spaces.Box(-np.inf, np.inf, observations.shape[1:], np.float32), infer_action_space(name, actions)
    )
    chunk = TransitionChunk(
        observations[keep],
        next_observations[keep],
        actions[keep],
        arrays["rewards"].reshape(-1)[keep],
        terminations[keep],
        truncations[keep],
        name,
    )
    check_chunk(chunk, obs_space, action_space)
    return DataSource(name, [chunk], obs_space, action_space, env_id, reference_scores)


def read_d4rl_arrays(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise FileNotFoundError(f"D4RL HDF5 file {path} does not exist")
    try:
        with h5py.File(path, "r") as file:
            missing = [key for key in D4RL_REQUIRED_KEYS if key not in file]
            if missing:
                raise DatasetFileError(
                    f"{path} is not a D4RL dataset: it lacks {', '.join(missing)} (it holds {', '.join(sorted(file.keys()))})"
                )
            keys = [*D4RL_REQUIRED_KEYS, *(["next_observations"] if "next_observations" in file else [])]
            datasets = {f"'{key}'": file[key] for key in keys}
            for label, item in datasets.items():
                if not isinstance(item, h5py.Dataset) or item.ndim == 0:
                    raise DatasetFileError(f"{path}: {label} is not an array but {item}")
                check_transitions(str(path), item.shape[0])
            check_stored_sizes(path, datasets)
            return {key: np.asarray(item[()]) for key, item in zip(keys, datasets.values(), strict=True)}
    except OSError as error:
        raise DatasetFileError(f"Cannot read D4RL HDF5 file {path} (truncated or corrupt?): {error}") from error


def check_transitions(name: str, n_transitions: int) -> None:
    """
    :param name: A dataset
    :param n_transitions: The transitions its file declares
    :raise DatasetFileError: When they are more than :data:`MAX_TRANSITIONS`
    """
    if n_transitions > MAX_TRANSITIONS:
        raise DatasetFileError(
            f"{name}: declares {n_transitions:,} transitions, more than MAX_TRANSITIONS ({MAX_TRANSITIONS:,}) of "
            "sb3_rlad.common.dataset_loading"
        )


def check_stored_sizes(path: Path, datasets: dict[str, h5py.Dataset]) -> None:
    """
    Refuse HDF5 datasets that reading would allocate far more memory for than the file stores: shapes that declare
    more than :data:`MAX_HDF5_INFLATION` times the bytes stored for them (beyond :data:`HDF5_FREE_BYTES`: unwritten
    or extremely compressed data), and data kept outside the file (external or virtual datasets).

    :param path: The HDF5 file
    :param datasets: The datasets to be read, by their names in messages
    :raise DatasetFileError: Naming the largest dataset
    """
    declared: dict[str, int] = {}
    stored = 0
    for label, item in datasets.items():
        layout = item.id.get_create_plist()
        if layout.get_layout() == h5py.h5d.VIRTUAL or layout.get_external_count() > 0:
            raise DatasetFileError(f"{path}: {label} keeps its data outside the file (an external or virtual dataset)")
        declared[label] = item.size * item.dtype.itemsize
        stored += item.id.get_storage_size()
    if sum(declared.values()) > max(MAX_HDF5_INFLATION * stored, HDF5_FREE_BYTES):
        largest = max(declared, key=lambda label: declared[label])
        raise DatasetFileError(
            f"{path}: its shapes declare {sum(declared.values()):,} bytes ({largest} of shape {datasets[largest].shape} "
            f"the largest) but the file stores {stored:,} bytes of them, less than 1/{MAX_HDF5_INFLATION} "
            "(MAX_HDF5_INFLATION): unwritten or inflating data"
        )


@contextmanager
def _file_errors() -> Iterator[None]:
    """Raise the ValueErrors of checking a file's content as :class:`DatasetFileError`: one line on the command line."""
    try:
        yield
    except DatasetFileError:
        raise
    except ValueError as error:
        raise DatasetFileError(str(error)) from error


def infer_action_space(name: str, actions: np.ndarray) -> spaces.Box:
    """D4RL files store no spaces; their MuJoCo and Adroit actions all lie in [-1, 1]."""
    if actions.ndim != 2:
        raise ValueError(f"{name}: 'actions' must have shape (n, action_dim), got {actions.shape}")
    if len(actions) and (actions.min() < -1.0 or actions.max() > 1.0):
        warnings.warn(f"{name}: actions exceed [-1, 1]; using the data's bounds as the action space")
        return spaces.Box(actions.min(axis=0), actions.max(axis=0), dtype=np.float32)
    return spaces.Box(-1.0, 1.0, actions.shape[1:], np.float32)


# Validation


def check_spaces(name: str, observation_space: spaces.Space, action_space: spaces.Space) -> tuple[spaces.Box, spaces.Box]:
    """:return: The flat observation and action spaces the buffer holds"""
    if not isinstance(action_space, spaces.Box):
        raise ValueError(f"{name}: only continuous Box action spaces are supported, got {action_space}")
    low, high = action_space.low, action_space.high
    if action_space.shape in ((), (0,)) or not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(low < high)):
        raise ValueError(
            f"{name}: the action space {action_space} must have at least one dimension and finite bounds with low < high "
            "in each (the policies squash their actions into them)"
        )
    if isinstance(observation_space, spaces.Box) and int(np.prod(observation_space.shape)) == 0:
        raise ValueError(f"{name}: the observation space {observation_space} has no dimension")
    if isinstance(observation_space, spaces.Dict):
        for key, subspace in observation_space.spaces.items():
            if not isinstance(subspace, spaces.Box | spaces.Dict) or is_image_space(subspace, check_channels=False):
                raise ValueError(f"{name}: observation '{key}' ({subspace}) cannot be flattened into a vector")
        flat = spaces.flatten_space(observation_space)
        assert isinstance(flat, spaces.Box)
        return flat, action_space
    if not isinstance(observation_space, spaces.Box) or is_image_space(observation_space, check_channels=False):
        raise ValueError(
            f"{name}: observation space {observation_space} is not supported; OfflineReplayBuffer holds flat vector "
            "observations (Box, or a Dict of Box spaces, which it flattens)"
        )
    if len(observation_space.shape) != 1:
        flat = spaces.flatten_space(observation_space)
        assert isinstance(flat, spaces.Box)
        return flat, action_space
    return observation_space, action_space


def flatten_items(data: Any, space: spaces.Space, label: str) -> np.ndarray:
    """Stack a sequence of observations or actions of ``space`` into an array of shape (length, flat_dim)."""
    if isinstance(space, spaces.Dict):
        parts = [flatten_items(data[key], subspace, f"{label} '{key}'") for key, subspace in space.spaces.items()]
        return np.concatenate(parts, axis=1)
    array = np.asarray(data)
    return array.reshape(len(array), int(np.prod(array.shape[1:])))


def as_flags(values: Any, label: str, field: str) -> np.ndarray:
    """
    :return: ``values`` as a boolean array, refusing anything but booleans and the numbers 0 and 1 (a NaN or a
        2 is no termination flag, and ``astype(bool)`` would make it True)
    """
    array = np.asarray(values)
    if array.dtype == bool:
        return array
    if array.dtype.kind not in "biuf":
        raise ValueError(f"{label}: '{field}' has dtype {array.dtype}, expected booleans")
    bad = np.flatnonzero((array != 0) & (array != 1))
    if len(bad):
        raise ValueError(f"{label}: '{field}' holds {array.flat[bad[0]]} at row {bad[0]}; flags must be 0/1 or booleans")
    return array.astype(bool)


def check_chunk(chunk: TransitionChunk, obs_space: spaces.Box, action_space: spaces.Box) -> None:
    expected = {
        "observations": (obs_space.shape[0],),
        "next_observations": (obs_space.shape[0],),
        "actions": action_space.shape,
        "rewards": (),
        "terminations": (),
        "truncations": (),
    }
    n_rows = len(chunk.rewards)
    for field, row_shape in expected.items():
        shape = getattr(chunk, field).shape
        if shape != (n_rows, *row_shape):
            raise ValueError(f"{chunk.label}: '{field}' has shape {shape}, expected {(n_rows, *row_shape)}")
        values = getattr(chunk, field)
        if values.dtype.kind not in "biuf":
            raise ValueError(f"{chunk.label}: '{field}' has dtype {values.dtype}, expected numbers")
        _check_float32(values.reshape(n_rows, int(np.prod(row_shape))), chunk.label, field)


def _check_float32(values: np.ndarray, label: str, field: str) -> None:
    """Refuse NaN, inf and values that only float32 (the buffer's storage) would turn into inf."""
    if values.dtype.kind not in "iuf":
        return
    bad = ~np.isfinite(values) | (np.abs(values) > FLOAT32_MAX)
    if bad.any():
        row, column = np.argwhere(bad)[0]
        value = values[row, column]
        problem = "NaN or inf" if not np.isfinite(value) else f"{value:g}, beyond float32's range (|x| <= {FLOAT32_MAX:.3g})"
        raise ValueError(f"{label}: '{field}' holds {problem} at row {row}")


def check_compatible(sources: Sequence[DataSource]) -> DataSource:
    """Raise if concatenated sources differ in spaces, env or reference scores; return the first."""
    if not sources:
        raise ValueError("No dataset given")
    first = sources[0]
    for other in sources[1:]:
        if other.observation_space.shape != first.observation_space.shape:
            raise ValueError(
                f"Cannot concatenate {first.name} (observations {first.observation_space.shape}) and "
                f"{other.name} (observations {other.observation_space.shape})"
            )
        if not same_box(other.action_space, first.action_space):
            raise ValueError(
                f"Cannot concatenate {first.name} (actions {describe_box(first.action_space)}) and "
                f"{other.name} (actions {describe_box(other.action_space)})"
            )
        first_env, other_env = spec_id(first.env_spec), spec_id(other.env_spec)
        if first_env and other_env and first_env != other_env:
            raise ValueError(f"Cannot concatenate {first.name} (env {first_env}) and {other.name} (env {other_env})")
        if other.scaled_actions != first.scaled_actions:
            raise ValueError(f"Cannot concatenate {first.name} and {other.name}: one holds scaled actions, the other not")
        if first.reference_scores and other.reference_scores and first.reference_scores[:2] != other.reference_scores[:2]:
            raise ValueError(
                f"Cannot concatenate {first.name} (reference scores {first.reference_scores[:2]}) and "
                f"{other.name} (reference scores {other.reference_scores[:2]})"
            )
    return first


def same_box(space: spaces.Box, other: spaces.Box) -> bool:
    return space.shape == other.shape and bool(np.allclose(space.low, other.low) and np.allclose(space.high, other.high))


def describe_box(space: spaces.Box) -> str:
    return f"of shape {space.shape} with low {space.low.tolist()} and high {space.high.tolist()}"


def spec_id(spec: EnvSpec | str | None) -> str | None:
    return spec.id if isinstance(spec, EnvSpec) else spec


# Assembly


def fill_columns(data: np.ndarray, chunks: Sequence[TransitionChunk], columns: tuple[int, ...]) -> np.ndarray:
    """
    Write every chunk into ``data``'s column blocks.

    :return: Boolean array, true at the last transition of each episode
    """
    bounds = np.cumsum((0, *columns))
    episode_ends = np.empty(len(data), dtype=bool)
    row = 0
    for chunk in chunks:
        end = row + len(chunk.rewards)
        fields = (chunk.observations, chunk.next_observations, chunk.actions, chunk.rewards, chunk.terminations)
        for block, values in enumerate(fields):
            data[row:end, bounds[block] : bounds[block + 1]] = values.reshape(end - row, -1)
        episode_ends[row:end] = chunk.terminations | chunk.truncations
        episode_ends[end - 1] = True
        row = end
    return episode_ends


def sb3_transitions(buffer: ReplayBuffer) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    The transitions an SB3 replay buffer holds, oldest first, one env's after another; the last transition of each
    env's stream ends its episode (a truncation: it keeps bootstrapping) when the env had not finished it.

    :param buffer: The replay buffer
    :return: Observations, next observations, actions (as stored: in [-1, 1]), rewards, terminations, truncations
    :raise ValueError: For a buffer that is not a plain ``ReplayBuffer`` of Box spaces, or that holds nothing
    """
    name = type(buffer).__name__
    if not isinstance(buffer, ReplayBuffer) or not isinstance(buffer.observation_space, spaces.Box):
        raise ValueError(
            f"from_sb3: {name} with observations {getattr(buffer, 'observation_space', None)} cannot be loaded: it takes "
            "an SB3 ReplayBuffer of Box observations (flatten Dict observations before collecting)"
        )
    if not isinstance(buffer.action_space, spaces.Box):
        raise ValueError(f"from_sb3: the buffer's actions {buffer.action_space} are not a Box")
    if buffer.optimize_memory_usage:
        raise ValueError(
            "from_sb3: a buffer with optimize_memory_usage=True overwrites the observation of its oldest transition: "
            "collect with optimize_memory_usage=False"
        )
    size = buffer.buffer_size if buffer.full else buffer.pos
    if size == 0:
        raise ValueError("from_sb3: the replay buffer holds no transition")
    order = (np.arange(size) + (buffer.pos if buffer.full else 0)) % buffer.buffer_size

    def by_env(array: np.ndarray) -> np.ndarray:
        """(size, n_envs, ...) in time order -> (n_envs * size, ...), env after env"""
        return np.swapaxes(array[order], 0, 1).reshape(buffer.n_envs * size, *array.shape[2:])

    dones = by_env(buffer.dones).astype(bool)
    timeouts = by_env(buffer.timeouts).astype(bool) if buffer.handle_timeout_termination else np.zeros_like(dones)
    truncations = dones & timeouts
    truncations[size - 1 :: size] |= ~dones[size - 1 :: size]
    return (
        by_env(buffer.observations),
        by_env(buffer.next_observations),
        by_env(buffer.actions),
        by_env(buffer.rewards),
        dones & ~timeouts,
        truncations,
    )
