"""
A conditional VAE of the action given the state, as in SPOT (Wu et al. 2022, "Supported Policy Optimization
for Offline Reinforcement Learning", https://arxiv.org/abs/2202.06239).
"""

from typing import Any, ClassVar

import torch as th
from torch import nn

from sb3_rlad.common.validation import check_sizes
from sb3_rlad.detectors.base import BaseDetector
from sb3_rlad.detectors.networks import mlp
from sb3_rlad.detectors.training import TrainingConfig

# Bounds of the encoder's log standard deviation (SPOT's)
LOG_STD_BOUNDS = (-4.0, 15.0)
# Seed of the latent noise that scoring reuses for every pair
SCORING_NOISE_SEED = 0


class VAE(BaseDetector):
    """
    Conditional variational autoencoder of the behaviour policy: an encoder ``q(z | s, a)`` (a diagonal
    Gaussian whose log-std is clamped to ``LOG_STD_BOUNDS``) and a decoder ``(s, z) -> a`` with a linear output
    (the inputs are standardized, so SPOT's tanh-bounded output does not apply), trained on the negative
    ELBO of SPOT: ``mean_j (a_j - decoder(s, z)_j)^2 + beta_kl * mean_k KL(q(z_k | s, a) || N(0, 1))`` with one
    reparametrized latent sample per pair.

    The score is SPOT's estimate of ``-log pi_beta(a | s)``: the same loss averaged over ``n_samples`` latent
    samples. Scoring draws these samples once, from a generator seeded with ``SCORING_NOISE_SEED``, and uses
    the same ``(n_samples, latent_dim)`` noise for every pair (``z = mu + sigma * noise``): the score of a pair
    is then a deterministic, differentiable function of the pair, reproducible across calls and after loading,
    which keeps the calibration stable. Negative ELBOs of standardized actions have an arbitrary offset, so
    the weight is DAGMM's: ``2 sigmoid(-z)`` on the z-scored score.

    SPOT trains a 750 x 750 network for 1e5 steps; the defaults here are sized for a CPU: two hidden layers
    of 256 and about ``default_gradient_steps`` (5,000) steps of batch 256 at SPOT's learning rate 1e-3,
    with SPOT's ``beta_kl = 0.5`` and latent dimension ``2 * action_dim``. Scoring runs the decoder
    ``n_samples`` times per pair: on hopper-medium, ``n_samples=1`` scores a batch about four times faster than
    the default 10, with the same detection AUROCs.

    :param hidden_sizes: Widths of the hidden layers (ReLU) of the encoder and of the decoder
    :param latent_dim: Dimension of the latent code (None: twice the action dimension, as in SPOT)
    :param beta_kl: Weight of the KL term of the loss and of the score
    :param n_samples: Latent samples per pair that the score averages over
    :param validation_fraction: Fraction of the data held out for early stopping
    :param patience: Epochs without a validation improvement before training stops
    :param weight_decay: L2 penalty on the weights
    :param atanh_actions: Model ``atanh(a)`` of actions in [-1, 1] from tanh-squashed policies (see ``BaseDetector``)
    """

    default_calibration: ClassVar[str] = "zscore"
    default_weight_fn: ClassVar[str] = "sigmoid"
    default_lr: ClassVar[float] = 1e-3
    default_batch_size: ClassVar[int] = 256

    def __init__(
        self,
        hidden_sizes: tuple[int, ...] = (256, 256),
        latent_dim: int | None = None,
        beta_kl: float = 0.5,
        n_samples: int = 10,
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
        check_sizes(hidden_sizes=hidden_sizes, n_samples=n_samples)
        if latent_dim is not None:  # None: twice the action dimension
            check_sizes(latent_dim=latent_dim)
        if beta_kl < 0:
            raise ValueError(f"beta_kl must be non-negative, got {beta_kl}")
        self.hidden_sizes = tuple(hidden_sizes)
        self.latent_dim = latent_dim
        self.beta_kl = beta_kl
        self.n_samples = n_samples
        self.register_buffer("scoring_noise", th.zeros(0), persistent=False)

    @property
    def latent_size(self) -> int:
        """Dimension of the latent code of the fitted detector."""
        assert self.action_dim is not None
        return 2 * self.action_dim if self.latent_dim is None else self.latent_dim

    def _build(self, input_dim: int) -> None:
        assert self.action_dim is not None
        obs_dim = input_dim - self.action_dim
        self.encoder = mlp([input_dim, *self.hidden_sizes, 2 * self.latent_size], activation=nn.ReLU)
        self.decoder = mlp([obs_dim + self.latent_size, *self.hidden_sizes, self.action_dim], activation=nn.ReLU)

    def _negative_elbo(self, standardized: th.Tensor, noise: th.Tensor) -> th.Tensor:
        """
        SPOT's negative ELBO of standardized (s, a) rows, shape (n,).

        :param standardized: Standardized (s, a) rows, shape (n, input_dim)
        :param noise: Standard normal latent noise, shape (n, n_draws, latent_dim) or (n_draws, latent_dim)
            (the same draws for every row); the reconstruction error is averaged over the draws
        """
        observations, actions = self._split_pairs(standardized)
        mean, log_std = self.encoder(standardized).chunk(2, dim=1)
        log_std = log_std.clamp(*LOG_STD_BOUNDS)
        latents = th.addcmul(mean.unsqueeze(1), log_std.exp().unsqueeze(1), noise)
        decoder_inputs = th.cat((observations.unsqueeze(1).expand(-1, latents.shape[1], -1), latents), dim=2)
        reconstruction_error = (self.decoder(decoder_inputs) - actions.unsqueeze(1)).square().mean(dim=(1, 2))
        kl = 0.5 * (mean.square() + th.exp(2 * log_std) - 2 * log_std - 1).mean(dim=1)
        return reconstruction_error + self.beta_kl * kl

    def _loss(self, standardized: th.Tensor) -> th.Tensor:
        noise = th.randn(len(standardized), 1, self.latent_size, device=standardized.device)
        return self._negative_elbo(standardized, noise).mean()

    def _train_standardized(self, train: th.Tensor, validation: th.Tensor, config: TrainingConfig) -> dict[str, Any]:
        return {"losses": self._run_phase(self._loss, list(self.parameters()), train, validation, config, "VAE")}

    @th.no_grad()
    def _prepare_scoring(self) -> None:
        self._input_scale = self.input_std.reciprocal()
        self._input_shift = -self.input_mean * self._input_scale
        generator = th.Generator().manual_seed(SCORING_NOISE_SEED)
        noise = th.randn(self.n_samples, self.latent_size, generator=generator)
        self.scoring_noise = noise.to(self.input_mean)

    def _score(self, inputs: th.Tensor) -> th.Tensor:
        return self._negative_elbo(th.addcmul(self._input_shift, inputs, self._input_scale), self.scoring_noise)
