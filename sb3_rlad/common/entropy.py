"""The entropy-coefficient step of the SAC family (SAC, TQC, CrossQ)."""

from typing import Protocol

import torch as th

from sb3_rlad.common.fast_step import StepOptimizer, descend
from sb3_rlad.common.validation import is_finite_number


class EntropyRegularized(Protocol):
    """The entropy-coefficient attributes SB3's SAC and sb3-contrib's TQC and CrossQ share."""

    log_ent_coef: th.Tensor | None
    ent_coef_optimizer: th.optim.Adam | None
    ent_coef_tensor: th.Tensor
    target_entropy: str | float


def check_ent_coef(ent_coef: object) -> None:
    """
    Refuse an entropy coefficient that SB3 would take but that cannot work: a fixed one that is not a finite
    number >= 0 (a negative one rewards certainty; 0 drops the entropy term), or a string other than ``"auto"`` /
    ``"auto_<initial value>"``.

    :param ent_coef: The host's ``ent_coef`` argument
    """
    if isinstance(ent_coef, str):
        if not ent_coef.startswith("auto"):
            raise ValueError(f"ent_coef must be 'auto', 'auto_<initial value>' or a number >= 0, got {ent_coef!r}")
    elif not (is_finite_number(ent_coef) and ent_coef >= 0):
        raise ValueError(f"ent_coef must be a finite number >= 0 (0: no entropy term) or 'auto', got {ent_coef!r}")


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


def ent_coef_step(model: EntropyRegularized, log_prob: th.Tensor, optimizer: StepOptimizer | None) -> dict[str, th.Tensor]:
    """
    The hosts' entropy-coefficient step: one :func:`~sb3_rlad.common.fast_step.descend` on
    :func:`entropy_coefficient_loss` when the coefficient is learned.

    :param model: A SAC, TQC, CrossQ or BEAR model
    :param log_prob: Log-probabilities of the actions sampled at the batch's observations, shape (batch, 1)
    :param optimizer: The coefficient's optimizer (as the update steps it); None when the coefficient is fixed
    :return: The detached ``ent_coef_loss``, if the coefficient is learned
    """
    if optimizer is None:
        return {}
    assert model.log_ent_coef is not None
    ent_coef_loss = entropy_coefficient_loss(model.log_ent_coef, log_prob, model.target_entropy)
    descend(ent_coef_loss, optimizer)
    return {"ent_coef_loss": ent_coef_loss.detach()}
