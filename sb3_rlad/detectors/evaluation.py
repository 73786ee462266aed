"""Detection quality of a fitted detector: AUROC of dataset pairs against synthetic or foreign anomalies."""

from typing import Protocol

import numpy as np
import torch as th
from sklearn.metrics import roc_auc_score

from sb3_rlad.detectors.inputs import ArrayLike
from sb3_rlad.detectors.training import CHUNK_SIZE


class Scorer(Protocol):
    """Anything that scores (observation, action) pairs, higher = more anomalous: a fitted detector, for one."""

    def score(self, observations: th.Tensor, actions: th.Tensor) -> th.Tensor: ...


def chunked_scores(detector: Scorer, observations: th.Tensor, actions: th.Tensor) -> np.ndarray:
    """
    :param detector: A fitted detector (or any ``Scorer``)
    :param observations: Shape (n, obs_dim)
    :param actions: Shape (n, action_dim)
    :return: Scores as a float64 numpy array, computed in chunks to bound memory
    """
    return np.concatenate(
        [
            detector.score(obs_chunk, action_chunk).double().cpu().numpy()
            for obs_chunk, action_chunk in zip(observations.split(CHUNK_SIZE), actions.split(CHUNK_SIZE), strict=True)
        ]
    )


def detection_auroc(
    detector: Scorer,
    observations: ArrayLike,
    actions: ArrayLike,
    action_low: np.ndarray | float = -1.0,
    action_high: np.ndarray | float = 1.0,
    *,
    other: tuple[ArrayLike, ArrayLike] | None = None,
    noise_std: float = 0.3,
    seed: int = 0,
) -> dict[str, float]:
    """
    AUROC (normal = the given pairs, positive = anomalous) against:
    ``"random"``: uniform random actions at the same states; ``"noisy"``: the same actions plus
    N(0, noise_std^2) noise, clipped to the bounds; ``"other"``: the pairs of ``other`` (another dataset).

    :param detector: A fitted detector (or any ``Scorer``)
    :param observations: Normal (held-out) observations, shape (n, obs_dim)
    :param actions: Their actions, shape (n, action_dim)
    :param action_low: Lower bounds of the actions as given: the default suits an ``OfflineReplayBuffer``'s
        actions, which are rescaled to [-1, 1]
    :param action_high: Upper bounds of the actions as given
    :param other: Optional (observations, actions) of another dataset of the same env
    :param noise_std: Standard deviation of the action noise
    :param seed: Seed of the synthetic anomalies
    :return: AUROC per anomaly kind
    """
    generator = th.Generator().manual_seed(seed)
    observations = th.as_tensor(observations, dtype=th.float32).cpu()
    actions = th.as_tensor(actions, dtype=th.float32).cpu()
    low = th.as_tensor(action_low, dtype=th.float32).expand(actions.shape[1:])
    high = th.as_tensor(action_high, dtype=th.float32).expand(actions.shape[1:])
    uniform = th.rand(actions.shape, generator=generator)
    anomalies = {
        "random": (observations, low + uniform * (high - low)),
        "noisy": (observations, (actions + noise_std * th.randn(actions.shape, generator=generator)).clamp(low, high)),
    }
    if other is not None:
        anomalies["other"] = (th.as_tensor(other[0], dtype=th.float32).cpu(), th.as_tensor(other[1], dtype=th.float32).cpu())
    normal_scores = chunked_scores(detector, observations, actions)
    return {kind: _auroc(normal_scores, chunked_scores(detector, *pair)) for kind, pair in anomalies.items()}


def _auroc(normal_scores: np.ndarray, anomaly_scores: np.ndarray) -> float:
    labels = np.concatenate([np.zeros(len(normal_scores)), np.ones(len(anomaly_scores))])
    return float(roc_auc_score(labels, np.concatenate([normal_scores, anomaly_scores])))
