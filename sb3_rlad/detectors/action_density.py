"""A conditional detector: the negative log-likelihood of the action under a mixture density model of p(a | s)."""

from typing import Any, ClassVar

import torch as th

from sb3_rlad.common.validation import check_sizes
from sb3_rlad.detectors.base import BaseDetector
from sb3_rlad.detectors.networks import action_mixture, mixture_density_network
from sb3_rlad.detectors.training import TrainingConfig


class ActionDensity(BaseDetector):
    """
    Behaviour density: a mixture density network (Bishop 1994) models the dataset's actions given the state,
    ``p(a | s) = sum_k pi_k(s) N(a; mu_k(s), diag sigma_k(s)^2)``, fitted by maximum likelihood on the
    standardized (s, a) pairs; the score is ``-log p(a | s)``.

    Unlike Deep SVDD and DAGMM, which model the joint distribution of (s, a), the score only asks how
    likely the action is at its state, which is the question RLAD's weights put to a detector: an
    action far from the data at a common state is anomalous even when both parts are typical on their
    own. The detector benchmark (``benchmarks/detectors.py``) measures it next to the two paper detectors.
    Scores are log-densities (negative for concentrated behaviour), so the weight is DAGMM's:
    ``2 sigmoid(-z)`` on the z-scored score.

    :param hidden_sizes: Widths of the state network's hidden layers (ReLU)
    :param n_components: Number of mixture components
    :param min_log_std: Lower bound of the components' log standard deviations (standardized action units)
    :param max_log_std: Upper bound of the components' log standard deviations
    :param validation_fraction: Fraction of the data held out for early stopping
    :param patience: Epochs without a validation improvement before training stops
    :param weight_decay: L2 penalty on the weights
    :param atanh_actions: Model ``atanh(a)`` of actions in [-1, 1] from tanh-squashed policies (see ``BaseDetector``);
        the score is then ``-log p(atanh(a) | s)``, without the Jacobian of the tanh
    """

    default_calibration: ClassVar[str] = "zscore"
    default_weight_fn: ClassVar[str] = "sigmoid"
    default_lr: ClassVar[float] = 1e-3
    default_batch_size: ClassVar[int] = 256

    def __init__(
        self,
        hidden_sizes: tuple[int, ...] = (256, 256),
        n_components: int = 5,
        min_log_std: float = -5.0,
        max_log_std: float = 2.0,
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
        check_sizes(hidden_sizes=hidden_sizes, n_components=n_components)
        if not min_log_std < max_log_std:
            raise ValueError(f"min_log_std ({min_log_std}) must be below max_log_std ({max_log_std})")
        self.hidden_sizes = tuple(hidden_sizes)
        self.n_components = n_components
        self.min_log_std = min_log_std
        self.max_log_std = max_log_std

    def _build(self, input_dim: int) -> None:
        assert self.action_dim is not None
        obs_dim = input_dim - self.action_dim
        self.network = mixture_density_network(obs_dim, self.action_dim, self.hidden_sizes, self.n_components)

    def _log_likelihood(self, observations: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """``log p(a | s)`` of standardized observations and actions, shape (n,)."""
        mixture = action_mixture(self.network, observations, self.n_components, self.min_log_std, self.max_log_std)
        return mixture.log_likelihood(actions)

    def _loss(self, standardized: th.Tensor) -> th.Tensor:
        return -self._log_likelihood(*self._split_pairs(standardized)).mean()

    def _train_standardized(self, train: th.Tensor, validation: th.Tensor, config: TrainingConfig) -> dict[str, Any]:
        return {"losses": self._run_phase(self._loss, list(self.parameters()), train, validation, config, "ActionDensity")}

    @th.no_grad()
    def _prepare_scoring(self) -> None:
        self._input_scale = self.input_std.reciprocal()
        self._input_shift = -self.input_mean * self._input_scale

    def _score_pair(self, observations: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """``-log p(a | s)`` of raw observations and (atanh-mapped) actions, shape (n,)."""
        n_obs = observations.shape[1]
        shift, scale = self._input_shift, self._input_scale
        return -self._log_likelihood(
            th.addcmul(shift[:n_obs], observations, scale[:n_obs]), th.addcmul(shift[n_obs:], actions, scale[n_obs:])
        )

    def _score(self, inputs: th.Tensor) -> th.Tensor:
        return self._score_pair(*self._split_pairs(inputs))

    def differentiable_score(self, observations: th.Tensor, actions: th.Tensor) -> th.Tensor:
        # The state network reads the observations as given, not their columns of the concatenated pair, which
        # carry the actions' gradient: an actor penalty's backward pass then skips that network
        actions = self._split_pairs(self._concat_inputs(observations, actions))[1]
        return self._score_pair(th.as_tensor(observations, dtype=th.float32, device=self.device), actions)
