"""What the detectors see: concatenated (observation, action) rows, their standardization and the atanh of the actions."""

from typing import TYPE_CHECKING, NamedTuple, Union

import numpy as np
import torch as th

if TYPE_CHECKING:
    from sb3_rlad.common.offline_buffer import OfflineReplayBuffer

ArrayLike = np.ndarray | th.Tensor
DetectorData = Union[tuple[ArrayLike, ArrayLike], "OfflineReplayBuffer"]

# Features with a smaller standard deviation are only centred, not scaled
MIN_INPUT_STD = 1e-6
# atanh_actions=True: actions are clipped to this bound before the atanh (atanh(1 - 1e-6) = 7.25)
ATANH_BOUND = 1.0 - 1e-6


class TrainingData(NamedTuple):
    """The (observation, action) pairs a detector is fitted on."""

    inputs: th.Tensor  # (n, obs_dim + action_dim), float32
    action_dim: int
    dataset_name: str | None  # the OfflineReplayBuffer's, None for arrays


def training_data(data: DetectorData, device: th.device) -> TrainingData:
    """
    :param data: An ``OfflineReplayBuffer`` or an ``(observations, actions)`` pair of 2-D arrays or tensors
    :param device: Device of the concatenated pairs
    :return: The pairs concatenated, checked to be at least two and finite
    """
    if isinstance(data, tuple | list):
        if len(data) != 2:
            raise ValueError(f"Expected an (observations, actions) pair, got a sequence of length {len(data)}")
        (observations, actions), dataset_name = data, None
    else:
        observations, actions = data.observations[: data.size()], data.actions[: data.size()]
        dataset_name = data.dataset_name
    inputs = concat_pair(observations, actions, device)
    if len(inputs) < 2:
        raise ValueError(f"Need at least 2 (observation, action) pairs to fit a detector, got {len(inputs)}")
    if not bool(th.isfinite(inputs).all()):
        raise ValueError("The training data contains NaN or infinite values")
    return TrainingData(inputs, int(th.as_tensor(actions).shape[1]), dataset_name)


def concat_pair(observations: ArrayLike, actions: ArrayLike, device: th.device) -> th.Tensor:
    """``cat([observations, actions], 1)`` as float32 on ``device``, with a clear error on bad shapes."""
    observations = th.as_tensor(observations, dtype=th.float32, device=device)
    actions = th.as_tensor(actions, dtype=th.float32, device=device)
    if observations.ndim != 2 or actions.ndim != 2 or len(observations) != len(actions):
        raise ValueError(
            "Expected observations of shape (n, obs_dim) and actions of shape (n, action_dim), "
            f"got {tuple(observations.shape)} and {tuple(actions.shape)}"
        )
    return th.cat((observations, actions), dim=1)


def split_pairs(inputs: th.Tensor, action_dim: int) -> tuple[th.Tensor, th.Tensor]:
    """(observations, actions) columns (views) of concatenated rows whose last ``action_dim`` columns are the action."""
    n_obs = inputs.shape[1] - action_dim
    return inputs[:, :n_obs], inputs[:, n_obs:]


def standardization(inputs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """
    :param inputs: Rows of features
    :return: Per-feature mean and std (computed in float64, returned in float32); a std below ``MIN_INPUT_STD``
        is replaced by 1
    """
    std, mean = th.std_mean(inputs.double(), dim=0)
    return mean.float(), th.where(std < MIN_INPUT_STD, th.ones_like(std), std).float()


def atanh_of_actions(inputs: th.Tensor, action_dim: int, check_range: bool = False) -> th.Tensor:
    """
    :param inputs: Concatenated (observation, action) rows
    :param action_dim: Dimension of the actions (the last columns)
    :param check_range: Refuse actions outside [-1, 1] (training data), naming the column
    :return: The rows with ``atanh`` of the actions clipped to +-``ATANH_BOUND``
    """
    observations, actions = split_pairs(inputs, action_dim)
    if check_range:
        largest, column = actions.abs().max(dim=0).values.max(dim=0)
        if largest > 1.0 + 1e-6:
            raise ValueError(
                "atanh_actions=True needs actions in [-1, 1] (an OfflineReplayBuffer's rescaled actions), "
                f"but action column {int(column)} reaches {float(largest):.4g}"
            )
    return th.cat((observations, th.atanh(actions.clamp(-ATANH_BOUND, ATANH_BOUND))), dim=1)
