"""A dataset of any trained SB3 agent's behaviour, with Gaussian noise on its actions (D4RL's noisy recipes)."""

from pathlib import Path

import gymnasium as gym
import minari
import numpy as np
from stable_baselines3 import SAC
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_rlad.common.env_util import make_env
from sb3_rlad.common.reference_scores import ReferenceScores, d4rl_reference_scores
from sb3_rlad.common.safe_load import load_pickled
from sb3_rlad.datasets.writing import DatasetInfo, Policy, collect_episodes, seeded_rng, write_episodes


def noisy_policy(model: BaseAlgorithm, action_space: gym.spaces.Box, noise: float, rng: np.random.Generator) -> Policy:
    """
    The agent's deterministic action with Gaussian noise of std ``noise`` added in the policy's [-1, 1] scale.

    :param model: A trained SB3 agent with a Box action space
    :param action_space: The env's action space
    :param noise: Standard deviation of the noise, as a fraction of half the action range (0: the greedy policy)
    :param rng: Source of the noise
    :return: Maps an observation to the action to take, in the env's units and within its bounds
    """
    half_range = (action_space.high - action_space.low) / 2.0

    def act(observation: np.ndarray) -> np.ndarray:
        action = model.predict(observation, deterministic=True)[0]
        noisy = action + noise * half_range * rng.standard_normal(action.shape)
        return np.clip(noisy, action_space.low, action_space.high).astype(action_space.dtype)

    return act


def build_policy_dataset(
    policy_path: str | Path,
    env_id: str,
    dataset_id: str,
    n_steps: int,
    noise: float = 0.0,
    seed: int = 0,
    trusted: bool = False,
    overwrite: bool = False,
    reference: ReferenceScores | None = None,
) -> minari.MinariDataset:
    """
    Collect whole episodes of a trained SB3 SAC agent, its actions perturbed by Gaussian noise, as a Minari dataset.

    :param policy_path: The agent's zip (SB3's ``SAC.save()``)
    :param env_id: Gymnasium id of the env to collect on
    :param dataset_id: Id of the new dataset
    :param n_steps: Minimum number of steps (rounded up to whole episodes)
    :param noise: Action noise std, as a fraction of half the action range
    :param seed: Seeds the noise and the episode resets
    :param trusted: Must be True: SB3's ``SAC.load()`` unpickles the zip, so only load files you trust
    :param overwrite: Replace a dataset with the same id
    :param reference: Reference returns of the normalized score (default: D4RL's for the env's family)
    :return: The written dataset
    """
    if not np.isfinite(noise) or noise < 0:
        raise ValueError(f"noise must be a finite number >= 0, got {noise}")
    if n_steps < 1:
        raise ValueError(f"n_steps must be at least 1, got {n_steps}")
    if not Path(policy_path).is_file():
        raise ValueError(f"No policy file {policy_path}")
    reference = reference or d4rl_reference_scores(env_id)
    if reference is None:
        raise ValueError(f"D4RL has no reference scores for {env_id!r}: pass reference=ReferenceScores(min, max, source)")
    model = load_pickled(SAC, policy_path, "cpu", trusted)
    env = make_env(env_id)
    try:
        if not isinstance(env.action_space, gym.spaces.Box) or env.action_space.shape != model.action_space.shape:
            raise ValueError(f"{policy_path} acts in {model.action_space}, {env_id} in {env.action_space}")
        policy = noisy_policy(model, env.action_space, noise, seeded_rng(seed, "policy-noise"))
        episodes = collect_episodes(env, policy, n_steps, seeded_rng(seed, "policy-resets"))
    finally:
        env.close()
    description = (
        f"{env_id}, the deterministic actions of {Path(policy_path).name} plus Gaussian noise of std {noise}, seed "
        f"{seed}; reference scores: {reference.source}"
    )
    info = DatasetInfo(env_id, reference.min, reference.max, f"SB3 SAC ({Path(policy_path).name})", description)
    return write_episodes(dataset_id, episodes, info, overwrite)
