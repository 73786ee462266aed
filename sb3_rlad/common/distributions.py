"""Squashed Gaussian sampling for the hot training loop, without building torch Distribution objects."""

import math
from typing import TypeAlias

import torch as th
from sb3_contrib.crossq.policies import Actor as CrossQActor
from sb3_contrib.tqc.policies import Actor as TQCActor
from stable_baselines3.sac.policies import Actor as SACActor

# The squashed Gaussian actors of SAC, TQC and CrossQ
SquashedGaussianActor: TypeAlias = SACActor | TQCActor | CrossQActor

# Same constant as SB3's SquashedDiagGaussianDistribution
TANH_LOG_PROB_EPSILON = 1e-6
_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


def sample_squashed_gaussian(
    mean: th.Tensor, log_std: th.Tensor, noise: th.Tensor | None = None
) -> tuple[th.Tensor, th.Tensor]:
    """
    Reparametrized tanh(N(mean, std)) sample and its log-probability.

    Draws the same random numbers and does the same arithmetic as SB3's
    ``SquashedDiagGaussianDistribution.log_prob_from_params``, so results are bit-identical.

    :param mean: Gaussian means, shape (batch, action_dim)
    :param log_std: Gaussian log standard deviations, same shape
    :param noise: The standard normal draws, same shape; None: drawn here (``th.empty_like(mean).normal_()``)
    :return: Actions in (-1, 1) and their log-probabilities, shape (batch,)
    """
    std = log_std.exp()
    noise = th.empty_like(mean).normal_() if noise is None else noise
    gaussian_actions = mean + noise * std
    actions = th.tanh(gaussian_actions)
    return actions, _squashed_log_prob(gaussian_actions, actions, mean, std)


def _squashed_log_prob(gaussian_actions: th.Tensor, actions: th.Tensor, mean: th.Tensor, std: th.Tensor) -> th.Tensor:
    """:return: ``log N(gaussian_actions; mean, std)`` summed over the action dimensions, less the tanh's log-Jacobian"""
    gaussian_log_prob = -((gaussian_actions - mean) ** 2) / (2 * std**2) - std.log() - _LOG_SQRT_2PI
    return gaussian_log_prob.sum(dim=1) - th.log(1 - actions**2 + TANH_LOG_PROB_EPSILON).sum(dim=1)


def squashed_gaussian_log_prob(mean: th.Tensor, log_std: th.Tensor, actions: th.Tensor) -> th.Tensor:
    """
    Log-probability of given actions under tanh(N(mean, std)): the arithmetic of SB3's
    ``SquashedDiagGaussianDistribution.log_prob(actions)`` (atanh of the actions clipped one float epsilon inside
    (-1, 1)), bit for bit, without its stateful distribution object (a compiled step keeps no tensors on it).

    :param mean: Gaussian means, shape (batch, action_dim)
    :param log_std: Gaussian log standard deviations, same shape
    :param actions: Actions in [-1, 1], same shape
    :return: The log-probabilities, shape (batch,)
    """
    std = log_std.exp()
    epsilon = th.finfo(actions.dtype).eps
    clipped = actions.clamp(min=-1.0 + epsilon, max=1.0 - epsilon)
    gaussian_actions = 0.5 * (clipped.log1p() - (-clipped).log1p())
    return _squashed_log_prob(gaussian_actions, actions, mean, std)


def actor_log_prob(
    actor: SquashedGaussianActor, observations: th.Tensor, noise: th.Tensor | None = None, n_samples: int = 1
) -> tuple[th.Tensor, th.Tensor]:
    """
    ``actor.action_log_prob(observations)`` with the fast sampler (gSDE actors keep SB3's path).

    :param actor: An SB3 SAC, TQC or CrossQ actor
    :param observations: Shape (batch, obs_dim)
    :param noise: Standard normal draws of shape (batch * n_samples, action_dim), drawn beforehand (a compiled step
        takes them from outside its graph to use the same random numbers as the eager one); None: drawn here
    :param n_samples: Actions per observation, consecutive rows of the result (the actor runs once per observation:
        the same actions as ``observations.repeat_interleave(n_samples, 0)`` would give, at 1 / n_samples the cost)
    :return: Actions and log-probabilities of shape (batch * n_samples, 1)
    """
    if actor.use_sde:
        actions, log_prob = actor.action_log_prob(observations.repeat_interleave(n_samples, 0))
    else:
        mean, log_std, _ = actor.get_action_dist_params(observations)
        if n_samples > 1:
            mean, log_std = mean.repeat_interleave(n_samples, 0), log_std.repeat_interleave(n_samples, 0)
        actions, log_prob = sample_squashed_gaussian(mean, log_std, noise)
    return actions, log_prob.reshape(-1, 1)
