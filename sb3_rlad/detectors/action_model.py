"""The Gaussian action model of ``action_features="residual"``: the detector sees ``(s, (a - mu(s)) / sigma(s))``."""

import torch as th
from torch import nn

from sb3_rlad.detectors.inputs import split_pairs
from sb3_rlad.detectors.networks import ActionMixture, action_mixture, mixture_density_network
from sb3_rlad.detectors.training import CHUNK_SIZE

# Hidden widths (ReLU), log-std bounds (standardized action units), and the model's own optimizer settings,
# whatever the detector's
ACTION_MODEL_HIDDEN_SIZES = (256, 256)
ACTION_MODEL_LOG_STD_BOUNDS = (-5.0, 2.0)
ACTION_MODEL_BATCH_SIZE = 256
ACTION_MODEL_LR = 1e-3


class ResidualActionModel(nn.Sequential):
    """
    ``N(mu(s), diag sigma(s)^2)``, an MLP with ``ACTION_MODEL_HIDDEN_SIZES`` (a one-component mixture density
    network), on standardized (s, a) rows; fitted by maximum likelihood (:meth:`loss`).

    :param obs_dim: Observation dimension
    :param action_dim: Action dimension
    """

    def __init__(self, obs_dim: int, action_dim: int) -> None:
        super().__init__(*mixture_density_network(obs_dim, action_dim, ACTION_MODEL_HIDDEN_SIZES, n_components=1))
        self.action_dim = action_dim

    def distribution(self, observations: th.Tensor) -> ActionMixture:
        """The Gaussian (one mixture component) at standardized observations."""
        return action_mixture(self, observations, 1, *ACTION_MODEL_LOG_STD_BOUNDS)

    def loss(self, standardized: th.Tensor) -> th.Tensor:
        """Mean negative log-likelihood of the actions of standardized (s, a) rows."""
        observations, actions = split_pairs(standardized, self.action_dim)
        return -self.distribution(observations).log_likelihood(actions).mean()

    def residuals(self, standardized: th.Tensor) -> th.Tensor:
        """``(a - mu(s)) / sigma(s)`` of standardized (s, a) rows, shape (n, action_dim)."""
        observations, actions = split_pairs(standardized, self.action_dim)
        distribution = self.distribution(observations)
        return (actions - distribution.means[:, 0]) * th.exp(-distribution.log_stds[:, 0])

    @th.no_grad()
    def replace_actions_by_residuals(self, standardized: th.Tensor) -> None:
        """Overwrite the actions of standardized (s, a) rows with their residuals, in place and in chunks."""
        self.eval()
        for chunk in standardized.split(CHUNK_SIZE):
            split_pairs(chunk, self.action_dim)[1].copy_(self.residuals(chunk))
