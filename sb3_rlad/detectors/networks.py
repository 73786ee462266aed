"""Network pieces shared by the detectors: plain MLPs and mixture density networks of the action given the state."""

import itertools
import math
from typing import NamedTuple

import torch as th
import torch.nn.functional as F
from torch import nn

LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)


def mlp(sizes: list[int], activation: type[nn.Module] = nn.Tanh, dropout: float = 0.0) -> nn.Sequential:
    """
    :param sizes: Input width, hidden widths, output width
    :param activation: Activation between the layers
    :param dropout: Dropout after each activation (0: none)
    :return: Linear layers with the activation (and dropout) between them and a linear output layer
    """
    layers: list[nn.Module] = []
    for n_in, n_out in itertools.pairwise(sizes[:-1]):
        layers += [nn.Linear(n_in, n_out), activation()]
        if dropout > 0:
            layers.append(nn.Dropout(dropout))
    layers.append(nn.Linear(sizes[-2], sizes[-1]))
    return nn.Sequential(*layers)


class ActionMixture(NamedTuple):
    """A diagonal Gaussian mixture over actions, one per state of a batch."""

    log_weights: th.Tensor  # (n, n_components), log-softmax normalized
    means: th.Tensor  # (n, n_components, action_dim)
    log_stds: th.Tensor  # (n, n_components, action_dim)

    def log_likelihood(self, actions: th.Tensor) -> th.Tensor:
        """``log p(a | s)`` of one action per state, shape (n, action_dim) -> (n,)."""
        z = (actions.unsqueeze(1) - self.means) * th.exp(-self.log_stds)
        component_log_likelihoods = -(0.5 * z.square() + self.log_stds + LOG_SQRT_2PI).sum(dim=2)
        return th.logsumexp(self.log_weights + component_log_likelihoods, dim=1)


def mixture_density_network(obs_dim: int, action_dim: int, hidden_sizes: tuple[int, ...], n_components: int) -> nn.Sequential:
    """
    :param obs_dim: Observation dimension
    :param action_dim: Action dimension
    :param hidden_sizes: Widths of the hidden layers (ReLU)
    :param n_components: Number of mixture components
    :return: The network whose output ``action_mixture()`` reads
    """
    return mlp([obs_dim, *hidden_sizes, n_components * (1 + 2 * action_dim)], activation=nn.ReLU)


def action_mixture(
    network: nn.Module, observations: th.Tensor, n_components: int, min_log_std: float, max_log_std: float
) -> ActionMixture:
    """
    :param network: A ``mixture_density_network()``
    :param observations: Standardized observations, shape (n, obs_dim)
    :param n_components: The network's number of components
    :param min_log_std: Lower bound of the log standard deviations
    :param max_log_std: Upper bound of the log standard deviations
    :return: The mixture p(a | s) at each observation
    """
    output = network(observations)
    action_dim = (output.shape[1] // n_components - 1) // 2
    logits, means, log_stds = output.split([n_components, n_components * action_dim, n_components * action_dim], dim=1)
    return ActionMixture(
        log_weights=F.log_softmax(logits, dim=1),
        means=means.view(-1, n_components, action_dim),
        log_stds=log_stds.view(-1, n_components, action_dim).clamp(min_log_std, max_log_std),
    )
