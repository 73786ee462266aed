"""Per-sample weighted losses."""

from collections.abc import Iterable

import torch as th
import torch.nn.functional as F


def weighted_mse(prediction: th.Tensor, target: th.Tensor, weights: th.Tensor | None) -> th.Tensor:
    """
    ``mean_b[w_b (prediction_b - target_b)^2]``: the weight multiplies the squared error once.

    :param prediction: Shape (batch, 1)
    :param target: Shape (batch, 1)
    :param weights: Shape (batch, 1), or None for the plain mean squared error
    :return: The loss
    """
    if weights is None:
        return F.mse_loss(prediction, target)
    return (weights * (prediction - target) ** 2).mean()


def weighted_ensemble_mse(predictions: Iterable[th.Tensor], target: th.Tensor, weights: th.Tensor | None) -> th.Tensor:
    """
    :param predictions: Each critic's Q-values, shape (batch, 1) each (or one (n_critics, batch, 1) tensor)
    :param target: Shape (batch, 1)
    :param weights: Shape (batch, 1), or None for the plain mean squared errors
    :return: ``sum_j weighted_mse(predictions_j, target, weights)``, the critic ensemble's loss
    """
    loss = sum(weighted_mse(prediction, target, weights) for prediction in predictions)
    assert isinstance(loss, th.Tensor)
    return loss


def weighted_mean(values: th.Tensor, weights: th.Tensor | None) -> th.Tensor:
    """
    :param values: Per-sample losses, shape (batch, 1), or (batch, ...) with several terms per sample
        (the mean over all of them, as TQC's quantile loss)
    :param weights: Shape (batch, 1), or None for the plain mean
    :return: ``mean_b[w_b values_b]`` (each sample's terms weighted by its weight)
    """
    if weights is None:
        return values.mean()
    return (weights.reshape(-1, *([1] * (values.ndim - 1))) * values).mean()
