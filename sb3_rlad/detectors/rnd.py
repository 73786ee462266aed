"""
Random network distillation with an action-conditioned predictor, as in SAC-RND (Nikulin et al. 2023,
"Anti-Exploration by Random Network Distillation", https://arxiv.org/abs/2301.13616).
"""

from typing import Any, ClassVar

import torch as th
import torch.nn.functional as F
from torch import nn

from sb3_rlad.common.validation import check_sizes
from sb3_rlad.detectors.base import BaseDetector
from sb3_rlad.detectors.networks import mlp
from sb3_rlad.detectors.training import TrainingConfig


def bilinear_features(actions: th.Tensor, observations: th.Tensor) -> th.Tensor:
    """
    :param actions: Shape (n, action_dim)
    :param observations: Shape (n, obs_dim)
    :return: ``(a, s, a ⊗ s)``, shape ``(n, action_dim + obs_dim + action_dim * obs_dim)``
    """
    products = (actions.unsqueeze(2) * observations.unsqueeze(1)).flatten(1)
    return th.cat((actions, observations, products), dim=1)


class BilinearFirstNetwork(nn.Module):
    """
    An MLP whose first layer is bilinear in the action and the state, with linear terms: a linear layer on
    ``bilinear_features(a, s)`` (SAC-RND's predictor, whose bilinear layer has no linear terms; without them
    the network cannot tell ``(s, a)`` from ``(-s, -a)``, so it cannot fit the target on data that is
    symmetric under this sign flip of the standardized pairs).

    :param action_dim: Action dimension
    :param obs_dim: Observation dimension
    :param hidden_sizes: Widths of the hidden layers (ReLU)
    :param output_dim: Width of the output (linear)
    """

    def __init__(self, action_dim: int, obs_dim: int, hidden_sizes: tuple[int, ...], output_dim: int) -> None:
        super().__init__()
        n_features = action_dim + obs_dim + action_dim * obs_dim
        self.network = mlp([n_features, *hidden_sizes, output_dim], activation=nn.ReLU)

    def forward(self, actions: th.Tensor, observations: th.Tensor) -> th.Tensor:
        """Outputs at (n, action_dim) actions and (n, obs_dim) observations, shape (n, output_dim)."""
        return self.network(bilinear_features(actions, observations))


class FiLMLastNetwork(nn.Module):
    """
    An MLP on the action whose last hidden layer is modulated by the state, ``relu(gamma(s) * h(a) + beta(s))``
    (FiLM, Perez et al. 2018; SAC-RND's target network).

    :param action_dim: Action dimension
    :param obs_dim: Observation dimension
    :param hidden_sizes: Widths of the hidden layers (ReLU); the state modulates the last
    :param output_dim: Width of the output (linear)
    """

    def __init__(self, action_dim: int, obs_dim: int, hidden_sizes: tuple[int, ...], output_dim: int) -> None:
        super().__init__()
        self.body = mlp([action_dim, *hidden_sizes], activation=nn.ReLU)
        self.film = nn.Linear(obs_dim, 2 * hidden_sizes[-1])
        self.head = nn.Linear(hidden_sizes[-1], output_dim)

    def forward(self, actions: th.Tensor, observations: th.Tensor) -> th.Tensor:
        """Outputs at (n, action_dim) actions and (n, obs_dim) observations, shape (n, output_dim)."""
        gamma, beta = self.film(observations).chunk(2, dim=1)
        return self.head(F.relu(th.addcmul(beta, gamma, self.body(actions))))


class RND(BaseDetector):
    """
    Random network distillation on (s, a): a predictor network is trained to reproduce the embedding of a
    fixed, randomly initialized target network on the data's standardized pairs; the score is the squared
    prediction error ``||f(s, a) - f_target(s, a)||^2`` (SAC-RND's anti-exploration bonus, without its
    division by a running standard deviation, which the calibration makes unneeded).

    The architectures are SAC-RND's: a predictor whose first layer is bilinear in the action and the state,
    here with linear terms added (``BilinearFirstNetwork``), and a target on the action whose last hidden
    layer the state modulates (``FiLMLastNetwork``). SAC-RND finds that a predictor on the plain
    concatenation of s and a does not separate off-data actions, and that such multiplicative conditioning
    does. The target's parameters are frozen (``requires_grad=False``) but stored with the others, so a
    loaded detector scores the same. Scores are non-negative, so the weight is Deep SVDD's: ``median / score``.

    Defaults, for about ``default_gradient_steps`` (5,000) steps of batch 256 on a CPU: SAC-RND's embedding
    of 32 and learning rate 3e-4 (it trains 1,000 steps of batch 1024), and two hidden layers of 256 instead
    of its three, which on hopper-medium detect off-data actions as well for two thirds of the cost; batches
    of 1024, or a learning rate of 1e-3 or 3e-3, did not detect them better.

    :param hidden_sizes: Widths of the hidden layers of the predictor and of the target
    :param embedding_dim: Dimension of the embedding both networks output
    :param validation_fraction: Fraction of the data held out for early stopping
    :param patience: Epochs without a validation improvement before training stops
    :param weight_decay: L2 penalty on the predictor's weights
    :param atanh_actions: Model ``atanh(a)`` of actions in [-1, 1] from tanh-squashed policies (see ``BaseDetector``)
    """

    default_calibration: ClassVar[str] = "ratio"
    default_weight_fn: ClassVar[str] = "inverse"
    default_lr: ClassVar[float] = 3e-4
    default_batch_size: ClassVar[int] = 256

    def __init__(
        self,
        hidden_sizes: tuple[int, ...] = (256, 256),
        embedding_dim: int = 32,
        validation_fraction: float = 0.1,
        patience: int = 5,
        weight_decay: float = 0.0,
        atanh_actions: bool = False,
    ) -> None:
        super().__init__(
            validation_fraction=validation_fraction,
            patience=patience,
            weight_decay=weight_decay,
            atanh_actions=atanh_actions,
        )
        if not hidden_sizes:
            raise ValueError("hidden_sizes needs at least one hidden layer")
        check_sizes(hidden_sizes=hidden_sizes, embedding_dim=embedding_dim)
        self.hidden_sizes = tuple(hidden_sizes)
        self.embedding_dim = embedding_dim

    def _build(self, input_dim: int) -> None:
        assert self.action_dim is not None
        sizes = (self.action_dim, input_dim - self.action_dim, self.hidden_sizes, self.embedding_dim)
        self.predictor = BilinearFirstNetwork(*sizes)
        self.target = FiLMLastNetwork(*sizes).requires_grad_(False)

    def _squared_errors(self, standardized: th.Tensor) -> th.Tensor:
        """``||f(s, a) - f_target(s, a)||^2`` of standardized (s, a) rows, shape (n,)."""
        observations, actions = self._split_pairs(standardized)
        return (self.predictor(actions, observations) - self.target(actions, observations)).square().sum(dim=1)

    def _loss(self, standardized: th.Tensor) -> th.Tensor:
        return self._squared_errors(standardized).mean()

    def _train_standardized(self, train: th.Tensor, validation: th.Tensor, config: TrainingConfig) -> dict[str, Any]:
        parameters = list(self.predictor.parameters())
        return {"losses": self._run_phase(self._loss, parameters, train, validation, config, "RND")}

    @th.no_grad()
    def _prepare_scoring(self) -> None:
        self._input_scale = self.input_std.reciprocal()
        self._input_shift = -self.input_mean * self._input_scale

    def _score(self, inputs: th.Tensor) -> th.Tensor:
        return self._squared_errors(th.addcmul(self._input_shift, inputs, self._input_scale))
