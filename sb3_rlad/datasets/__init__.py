"""Minari datasets for offline RL: the embedded Pendulum default and D4RL's recipe for any Gymnasium env."""

from sb3_rlad.datasets.d4rl_protocol import LEVELS, build_d4rl_datasets, dataset_id, env_short_name
from sb3_rlad.datasets.pendulum import (
    PENDULUM_DATASET_ID,
    PENDULUM_EXPERT_RETURN,
    ensure_pendulum_dataset,
    make_pendulum_dataset,
)

__all__ = [
    "LEVELS",
    "PENDULUM_DATASET_ID",
    "PENDULUM_EXPERT_RETURN",
    "build_d4rl_datasets",
    "dataset_id",
    "ensure_pendulum_dataset",
    "env_short_name",
    "make_pendulum_dataset",
]
