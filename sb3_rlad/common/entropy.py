"""The entropy-coefficient step of the SAC family (SAC, TQC, CrossQ)."""

from typing import Protocol

import torch as th


class EntropyRegularized(Protocol):
    """The entropy-coefficient attributes SB3's SAC and sb3-contrib's TQC and CrossQ share."""

    log_ent_coef: th.Tensor | None
    ent_coef_optimizer: th.optim.Adam | None
    ent_coef_tensor: th.Tensor
    target_entropy: str | float


def current_ent_coef(model: EntropyRegularized) -> th.Tensor:
    """
    :param model: A SAC, TQC or CrossQ model
    :return: The entropy coefficient, detached
    """
    return model.ent_coef_tensor if model.log_ent_coef is None else th.exp(model.log_ent_coef.detach())


def entropy_coefficient_loss(log_ent_coef: th.Tensor, log_prob: th.Tensor, target_entropy: str | float) -> th.Tensor:
    """
    :param log_ent_coef: The learned log entropy coefficient
    :param log_prob: Log-probabilities of the actions sampled at the batch's observations, shape (batch, 1)
    :param target_entropy: The target entropy
    :return: SB3's ``-mean(log_alpha (log_prob + target_entropy))``
    """
    # TQC keeps the target entropy as a numpy float32, SAC and CrossQ as a float: the same value.
    return -(log_ent_coef * (log_prob + float(target_entropy)).detach()).mean()
