"""The embedded default dataset: uniform-random Pendulum-v1 (the paper's section 5.2)."""

from collections.abc import Sequence

import minari

from sb3_rlad.common.env_util import make_env
from sb3_rlad.common.names import PENDULUM_DATASET_ID
from sb3_rlad.datasets.writing import DatasetInfo, collect_random_episodes, mean_return, write_episodes

PENDULUM_ENV_ID = "Pendulum-v1"
PENDULUM_EXPERT_RETURN = -150.0
"""
Expert reference return of Pendulum-v1 (normalized score 100): about what a converged online SAC reaches.

Source: RL Baselines3 Zoo, ``benchmark.md`` (trained agents, 750 deterministic evaluation episodes):
SAC -157.0 +- 88.7, TD3 -151.9, DDPG -152.1 on Pendulum-v1; -150 rounds these up.
"""


def make_pendulum_dataset(
    dataset_id: str = PENDULUM_DATASET_ID, n_steps: int = 50_000, seed: int = 0, overwrite: bool = False
) -> minari.MinariDataset:
    """
    Build the uniform-random Pendulum-v1 dataset: whole 200-step episodes, truncated at the time limit.

    Reference scores: ``ref_min_score`` is the mean return of the dataset's own episodes,
    ``ref_max_score`` is :data:`PENDULUM_EXPERT_RETURN`.

    :param dataset_id: Minari id to write
    :param n_steps: Number of steps (rounded up to whole episodes)
    :param seed: Seeds the episode resets and the action sampling; the same seed gives the same data
    :param overwrite: Replace an existing dataset with the same id
    :return: The dataset
    """
    if n_steps < 1:
        raise ValueError(f"n_steps must be at least 1, got {n_steps}")
    env = make_env(PENDULUM_ENV_ID)
    try:
        episodes = collect_random_episodes(env, n_steps, seed)
    finally:
        env.close()
    info = DatasetInfo(
        env_id=PENDULUM_ENV_ID,
        ref_min_score=mean_return(episodes),
        ref_max_score=PENDULUM_EXPERT_RETURN,
        algorithm_name="uniform random policy",
        description=f"Pendulum-v1, uniform-random actions, seed {seed}; ref_max_score: converged online SAC",
    )
    return write_episodes(dataset_id, episodes, info, overwrite)


def ensure_pendulum_dataset(dataset_ids: Sequence[str]) -> None:
    """
    Build the embedded Pendulum dataset (its default recipe, seconds) when it is among ``dataset_ids`` and not yet
    in the Minari root: the command lines' first example works on a fresh install.

    :param dataset_ids: The Minari ids a command is about to load
    """
    if PENDULUM_DATASET_ID in dataset_ids and PENDULUM_DATASET_ID not in minari.list_local_datasets():
        make_pendulum_dataset()
