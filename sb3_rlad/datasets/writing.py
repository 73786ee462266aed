"""Episodes from a policy or from logged transitions, and their all-or-nothing publication as Minari datasets."""

import os
import shutil
import tempfile
import warnings
import zlib
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import minari
import numpy as np
from minari.data_collector import EpisodeBuffer
from minari.dataset.minari_dataset import parse_dataset_id
from minari.namespace import create_namespace, list_local_namespaces
from minari.storage.datasets_root_dir import get_dataset_path

from sb3_rlad.common.env_util import make_env

AUTHOR = "sb3-rlad dataset builder"

Policy = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class DatasetInfo:
    """
    What a dataset's metadata says about it.

    :param env_id: Gymnasium id of the env the data comes from
    :param ref_min_score: Return that normalizes to 0 (random policy)
    :param ref_max_score: Return that normalizes to 100 (expert)
    :param algorithm_name: Policy that collected the data
    :param description: Free text: how the data was made
    """

    env_id: str
    ref_min_score: float
    ref_max_score: float
    algorithm_name: str
    description: str

    def metadata(self) -> dict:
        """:return: The fields as Minari metadata keys"""
        return {
            "ref_min_score": self.ref_min_score,
            "ref_max_score": self.ref_max_score,
            "algorithm_name": self.algorithm_name,
            "description": self.description,
            "author": {AUTHOR},
        }


def seeded_rng(seed: int, stream: str) -> np.random.Generator:
    """
    A generator for one named use of a seed, so that different uses never share random numbers.

    :param seed: The user's seed
    :param stream: Name of the use (e.g. ``"random-policy"``)
    :return: The generator
    """
    return np.random.default_rng([seed, zlib.crc32(stream.encode())])


def collect_episodes(env: gym.Env, policy: Policy, n_steps: int, rng: np.random.Generator) -> list[EpisodeBuffer]:
    """
    Run whole episodes of ``policy`` until at least ``n_steps`` steps are collected.

    Every episode starts from ``env.reset(seed=...)`` with a seed drawn from ``rng`` and stored in the episode.

    :param env: The environment (with its time limit)
    :param policy: Maps an observation to the action to take
    :param n_steps: Minimum number of steps; the last episode is completed, never cut
    :param rng: Source of the episode reset seeds
    :return: The episodes
    """
    episodes = []
    total_steps = 0
    while total_steps < n_steps:
        episode = _run_episode(env, policy, int(rng.integers(2**31)))
        episodes.append(episode)
        total_steps += len(episode)
    return episodes


def collect_random_episodes(env: gym.Env, n_steps: int, seed: int) -> list[EpisodeBuffer]:
    """
    Whole episodes of the uniform-random policy (``env.action_space.sample()``), seeded.

    :param env: The environment
    :param n_steps: Minimum number of steps (rounded up to whole episodes)
    :param seed: Seeds the action sampling and the episode resets
    :return: The episodes
    """
    env.action_space.seed(int(seeded_rng(seed, "random-actions").integers(2**31)))
    return collect_episodes(env, lambda _: env.action_space.sample(), n_steps, seeded_rng(seed, "random-resets"))


def _run_episode(env: gym.Env, policy: Policy, seed: int) -> EpisodeBuffer:
    observation, _ = env.reset(seed=seed)
    observations, actions, rewards, terminations, truncations = [observation], [], [], [], []
    terminated = truncated = False
    while not (terminated or truncated):
        action = policy(observation)
        observation, reward, terminated, truncated, _ = env.step(action)
        observations.append(observation)
        actions.append(action)
        rewards.append(float(reward))
        terminations.append(terminated)
        truncations.append(truncated)
    return EpisodeBuffer(
        seed=seed,
        observations=np.asarray(observations),
        actions=np.asarray(actions, dtype=env.action_space.dtype),
        rewards=rewards,
        terminations=terminations,
        truncations=truncations,
    )


def episodes_from_transitions(
    observations: np.ndarray,
    next_observations: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    terminations: np.ndarray,
    truncations: np.ndarray,
) -> list[EpisodeBuffer]:
    """
    Cut a stream of transitions, in collection order, into episodes at each termination or truncation.

    A final episode that neither terminated nor was truncated is marked truncated at its last step.

    :param observations: Observation at each step, shape ``(n, *obs_shape)``
    :param next_observations: Observation after each step (the true one, also at episode ends)
    :param actions: Action at each step, in the env's action space
    :param rewards: Reward of each step
    :param terminations: Whether the env terminated at each step
    :param truncations: Whether the episode was cut (time limit) at each step
    :return: The episodes
    """
    truncations = truncations.astype(bool)
    if len(truncations) > 0 and not (terminations[-1] or truncations[-1]):
        truncations = truncations.copy()
        truncations[-1] = True
    ends = np.flatnonzero(terminations.astype(bool) | truncations) + 1
    starts = np.concatenate([[0], ends[:-1]])
    return [
        EpisodeBuffer(
            observations=np.concatenate([observations[start:end], next_observations[end - 1 : end]]),
            actions=actions[start:end],
            rewards=rewards[start:end].tolist(),
            terminations=terminations[start:end].astype(bool).tolist(),
            truncations=truncations[start:end].tolist(),
        )
        for start, end in zip(starts, ends, strict=True)
    ]


def mean_return(episodes: Sequence[EpisodeBuffer]) -> float:
    """
    :param episodes: Episodes with rewards
    :return: The mean undiscounted episode return
    """
    return float(np.mean([np.sum(episode.rewards) for episode in episodes]))


def dataset_exists(dataset_id: str) -> bool:
    """
    :param dataset_id: A Minari dataset id
    :return: Whether a dataset with that id is in the local Minari root
    """
    return get_dataset_path(dataset_id).joinpath("data").exists()


def write_episodes(
    dataset_id: str, episodes: Sequence[EpisodeBuffer], info: DatasetInfo, overwrite: bool
) -> minari.MinariDataset:
    """
    Write episodes as a Minari dataset with ``minari.create_dataset_from_buffers``, all or nothing.

    :param dataset_id: Id of the new dataset
    :param episodes: Its episodes
    :param info: Its metadata
    :param overwrite: Replace a dataset with the same id instead of refusing to
    :return: The dataset, loaded from its final place
    """
    env = make_env(info.env_id)

    def create() -> None:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=r"`(code_permalink|author_email)` is set to None")
            minari.create_dataset_from_buffers(
                dataset_id,
                list(episodes),
                env=env,
                eval_env=info.env_id,
                algorithm_name=info.algorithm_name,
                author=AUTHOR,
                ref_min_score=info.ref_min_score,
                ref_max_score=info.ref_max_score,
                description=info.description,
            )

    try:
        return _publish(dataset_id, create, overwrite)
    finally:
        env.close()


def write_combination(
    dataset_id: str, datasets: Sequence[minari.MinariDataset], info: DatasetInfo, overwrite: bool
) -> minari.MinariDataset:
    """
    Write the concatenation of datasets (``minari.combine_datasets``) with its own metadata, all or nothing.

    :param dataset_id: Id of the new dataset
    :param datasets: Datasets whose episodes it holds, in this order
    :param info: Its metadata
    :param overwrite: Replace a dataset with the same id instead of refusing to
    :return: The dataset, loaded from its final place
    """

    def create() -> None:
        _ensure_namespace(dataset_id)
        combined = minari.combine_datasets(list(datasets), dataset_id)
        combined.storage.update_metadata(info.metadata())

    return _publish(dataset_id, create, overwrite)


def _publish(dataset_id: str, create: Callable[[], None], overwrite: bool) -> minari.MinariDataset:
    """Run ``create`` against a private Minari root, then move the finished dataset folder into the real root."""
    final_path = get_dataset_path(dataset_id)
    if final_path.exists() and not overwrite:
        raise FileExistsError(
            f"Dataset '{dataset_id}' already exists at {final_path}; pass overwrite=True (--overwrite) to replace it"
        )
    # A hidden folder (ignored by Minari's listing) on the same filesystem, so the final move is a rename.
    private_root = Path(tempfile.mkdtemp(prefix=".incomplete-", dir=get_dataset_path()))
    try:
        with _minari_root(private_root):
            create()
        _ensure_namespace(dataset_id)
        _replace_dir(private_root / dataset_id, final_path)
    finally:
        shutil.rmtree(private_root, ignore_errors=True)
    return minari.load_dataset(dataset_id)


@contextmanager
def _minari_root(root: Path) -> Iterator[None]:
    """Point Minari at ``root`` (``MINARI_DATASETS_PATH``) for the duration of the block."""
    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if previous is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = previous


def _ensure_namespace(dataset_id: str) -> None:
    """Create the dataset's namespace (with its metadata file) in the current Minari root if it is missing."""
    namespace = parse_dataset_id(dataset_id)[0]
    if namespace is not None and namespace not in list_local_namespaces():
        create_namespace(namespace)


def _replace_dir(source: Path, destination: Path) -> None:
    """Move ``source`` to ``destination``, replacing an existing folder only once the new one is complete."""
    destination.parent.mkdir(parents=True, exist_ok=True)
    if not destination.exists():
        os.replace(source, destination)
        return
    old = Path(tempfile.mkdtemp(prefix=".replaced-", dir=destination.parent))
    os.replace(destination, old / destination.name)
    os.replace(source, destination)
    shutil.rmtree(old)
