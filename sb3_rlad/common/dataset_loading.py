"""Reading offline datasets (Minari, D4RL HDF5, arrays, SB3 replay buffers) into checked chunks of transitions."""

import json
import os
import warnings
from collections.abc import Sequence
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

from sb3_rlad.common.reference_scores import D4RL_GYMNASIUM_ENVS, ReferenceScores, d4rl_reference_scores, env_family

D4RL_REQUIRED_KEYS = ("observations", "actions", "rewards", "terminals", "timeouts")
# The D4RL fields with one number per row
D4RL_SCALAR_KEYS = ("rewards", "terminals", "timeouts")
FLOAT32_MAX = float(np.finfo(np.float32).max)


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
        return minari.load_dataset(dataset_id)
    except FileNotFoundError:
        raise
    except json.JSONDecodeError as error:
        raise ValueError(
            f"Minari dataset '{dataset_id}': {get_dataset_path(dataset_id) / 'data' / 'metadata.json'} is not valid "
            f"JSON ({error}); delete the dataset's folder and download or write it again"
        ) from error
    except (OSError, KeyError, ValueError) as error:
        raise _unreadable(dataset_id, get_dataset_path(dataset_id) / "data", error) from error


def _unreadable(dataset_id: str, folder: Any, error: Exception) -> ValueError:
    return ValueError(f"Cannot read Minari dataset '{dataset_id}' in {folder} (truncated or corrupt?): {error}")


def minari_source(dataset: minari.MinariDataset) -> DataSource:
    name = dataset.spec.dataset_id
    raw_obs_space, raw_action_space = dataset.observation_space, dataset.action_space
    obs_space, action_space = check_spaces(name, raw_obs_space, raw_action_space)
    try:
        chunks = [_minari_chunk(episode, name, raw_obs_space, raw_action_space) for episode in dataset.iterate_episodes()]
    except OSError as error:
        raise _unreadable(name, dataset.storage.data_path, error) from error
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
    """:return: A reference return of a dataset's metadata, refused unless it is a finite number"""
    value = metadata[key]
    number = float(value) if isinstance(value, int | float) and not isinstance(value, bool) else float("nan")
    if not np.isfinite(number):
        raise ValueError(f"Minari dataset '{name}': {key} must be a finite number, got {value!r}")
    return number


def _minari_chunk(
    episode: minari.EpisodeData, name: str, obs_space: spaces.Space, action_space: spaces.Space
) -> TransitionChunk:
    label = f"{name} episode {episode.id}"
    observations = flatten_items(episode.observations, obs_space, label)
    actions = flatten_items(episode.actions, action_space, label)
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
                raise ValueError(
                    f"{path} is not a D4RL dataset: it lacks {', '.join(missing)} (it holds {', '.join(sorted(file.keys()))})"
                )
            keys = [*D4RL_REQUIRED_KEYS, *(["next_observations"] if "next_observations" in file else [])]
            return {key: np.asarray(file[key][()]) for key in keys}
    except OSError as error:
        raise ValueError(f"Cannot read D4RL HDF5 file {path} (truncated or corrupt?): {error}") from error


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
    return array.reshape(len(array), -1)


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
