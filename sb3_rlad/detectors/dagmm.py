"""DAGMM (Zong et al. 2018, "Deep Autoencoding Gaussian Mixture Model", https://openreview.net/forum?id=BJJLHbb0-)."""

import math
from typing import Any, ClassVar

import torch as th
import torch.nn.functional as F

from sb3_rlad.common.validation import check_sizes
from sb3_rlad.detectors.base import ActionFeatures, BaseDetector
from sb3_rlad.detectors.networks import mlp
from sb3_rlad.detectors.training import CHUNK_SIZE, TrainingConfig

# Floor on mixture weights, so that log(phi) stays finite for a component no sample chose
MIN_MIXTURE_WEIGHT = 1e-12


def mixture_terms(
    weights: th.Tensor, means: th.Tensor, covariances: th.Tensor, jitter: float
) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    """
    Precompute the terms of ``log sum_k phi_k N(z; mu_k, Sigma_k)`` from a Cholesky factor
    ``L_k L_k^T = Sigma_k + jitter I``.

    :param weights: Mixture weights phi, shape (K,)
    :param means: Means mu, shape (K, d)
    :param covariances: Covariances Sigma, shape (K, d, d)
    :param jitter: Added to the covariance diagonals
    :return: ``L_k^{-1}`` stacked as ``(K * d, d)``, ``L_k^{-1} mu_k`` as (K, d), and the per-component constant
        ``log phi_k - d/2 log(2 pi) - sum log diag L_k`` as (K,)
    """
    n_components, dim = means.shape
    eye = th.eye(dim, dtype=covariances.dtype, device=covariances.device)
    cholesky = th.linalg.cholesky(covariances + jitter * eye)
    inv_cholesky = th.linalg.solve_triangular(cholesky, eye.expand(n_components, dim, dim), upper=False)
    shifted_means = (inv_cholesky @ means.unsqueeze(-1)).squeeze(-1)
    log_constants = (
        weights.clamp_min(MIN_MIXTURE_WEIGHT).log()
        - 0.5 * dim * math.log(2 * math.pi)
        - th.diagonal(cholesky, dim1=-2, dim2=-1).log().sum(dim=-1)
    )
    return inv_cholesky.reshape(n_components * dim, dim), shifted_means, log_constants


def mixture_energy(
    features: th.Tensor, inv_cholesky: th.Tensor, shifted_means: th.Tensor, log_constants: th.Tensor
) -> th.Tensor:
    """
    Sample energy ``E(z) = -log sum_k phi_k N(z; mu_k, Sigma_k)`` as a log-sum-exp over components.

    :param features: z, shape (n, d)
    :param inv_cholesky: From ``mixture_terms``
    :param shifted_means: From ``mixture_terms``
    :param log_constants: From ``mixture_terms``
    :return: Energies, shape (n,)
    """
    whitened = (features @ inv_cholesky.t()).view(len(features), *shifted_means.shape) - shifted_means
    return -th.logsumexp(log_constants - 0.5 * whitened.square().sum(dim=-1), dim=1)


class DAGMM(BaseDetector):
    """
    Deep Autoencoding Gaussian Mixture Model: a compression autoencoder gives, per sample, the feature
    ``z = [z_c, relative reconstruction error, cosine similarity]``; an estimation network assigns
    ``z`` softly to ``K`` Gaussian components; the score is the energy ``E(z)`` (negative log-density of
    the mixture). Training minimizes reconstruction error + ``lambda_energy`` x mean energy +
    ``lambda_cov`` x a scale-free sum of inverse covariance diagonals. After training the mixture is refit on the whole
    training set (not the last mini-batch) and stored.

    :param hidden_sizes: Widths of the compression encoder's hidden layers (the decoder mirrors them)
    :param latent_dim: Dimension of the code z_c (1 or 2 in the paper)
    :param estimation_hidden_sizes: Widths of the estimation network's hidden layers
    :param n_components: Number of mixture components K
    :param dropout: Dropout of the estimation network
    :param lambda_energy: Weight of the mean sample energy in the loss
    :param lambda_cov: Weight of the penalty ``sum_k sum_i Var_i / Sigma_k,ii`` against singular covariances,
        where ``Var_i`` is the batch variance of feature ``i``: the paper's ``sum 1/Sigma_k,ii`` made independent
        of the features' scales. In the paper's form (weight 0.005) the relative error and the cosine, whose
        standard deviations are near 0.1, dominate the penalty, which then pushes the whole mixture into one
        component and costs much detection quality; 5e-4 keeps several components in use while still keeping
        the code from shrinking towards a singular covariance (``benchmarks/detectors.py``)
    :param distance_eps: ``eps`` of the relative reconstruction error ``||x - x'|| / (||x|| + eps sqrt(input_dim))``:
        inputs are standardized, so ``sqrt(input_dim)`` is a typical ``||x||``, and without it the most typical
        samples (near the mean, ``||x||`` near 0) would get the largest relative errors
    :param jitter: Added to the covariance diagonals before the Cholesky factorization
    :param validation_fraction: Fraction of the data held out for early stopping
    :param patience: Epochs without a validation improvement before training stops
    :param weight_decay: L2 penalty on the weights
    :param action_features: ``"raw"`` (the paper's (s, a) pairs) or ``"residual"`` (the actions replaced by their
        residuals under a Gaussian action model fitted first; see ``BaseDetector``)
    :param atanh_actions: Model ``atanh(a)`` of actions in [-1, 1] from tanh-squashed policies (see ``BaseDetector``)
    """

    default_calibration: ClassVar[str] = "zscore"
    default_weight_fn: ClassVar[str] = "sigmoid"

    def __init__(
        self,
        hidden_sizes: tuple[int, ...] = (64, 32),
        latent_dim: int = 2,
        estimation_hidden_sizes: tuple[int, ...] = (16,),
        n_components: int = 4,
        dropout: float = 0.5,
        lambda_energy: float = 0.1,
        lambda_cov: float = 5e-4,
        distance_eps: float = 1.0,
        jitter: float = 1e-6,
        validation_fraction: float = 0.1,
        patience: int = 5,
        weight_decay: float = 0.0,
        action_features: ActionFeatures = "raw",
        atanh_actions: bool = False,
    ) -> None:
        super().__init__(
            validation_fraction=validation_fraction,
            patience=patience,
            weight_decay=weight_decay,
            action_features=action_features,
            atanh_actions=atanh_actions,
        )
        check_sizes(
            hidden_sizes=hidden_sizes,
            latent_dim=latent_dim,
            estimation_hidden_sizes=estimation_hidden_sizes,
            n_components=n_components,
        )
        self.hidden_sizes = tuple(hidden_sizes)
        self.latent_dim = latent_dim
        self.estimation_hidden_sizes = tuple(estimation_hidden_sizes)
        self.n_components = n_components
        self.dropout = dropout
        self.lambda_energy = lambda_energy
        self.lambda_cov = lambda_cov
        self.distance_eps = distance_eps
        self.jitter = jitter
        feature_dim = latent_dim + 2
        self.register_buffer("mixture_weights", th.full((n_components,), 1.0 / n_components))
        self.register_buffer("mixture_means", th.zeros(n_components, feature_dim))
        self.register_buffer("mixture_covariances", th.eye(feature_dim).repeat(n_components, 1, 1))

    def _build(self, input_dim: int) -> None:
        sizes = [input_dim, *self.hidden_sizes, self.latent_dim]
        self.encoder = mlp(sizes)
        self.decoder = mlp(sizes[::-1])
        self.estimation = mlp([self.latent_dim + 2, *self.estimation_hidden_sizes, self.n_components], dropout=self.dropout)

    def _features(self, standardized: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """Return the feature z of each sample and its squared reconstruction error."""
        code = self.encoder(standardized)
        reconstruction = self.decoder(code)
        error = standardized - reconstruction
        distance = error.norm(dim=1)
        relative_distance = distance / (standardized.norm(dim=1) + self.distance_eps * math.sqrt(standardized.shape[1]))
        cosine = F.cosine_similarity(standardized, reconstruction, dim=1)
        return th.cat((code, relative_distance[:, None], cosine[:, None]), dim=1), distance.square()

    def _batch_mixture(self, features: th.Tensor, responsibilities: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """Mixture weights, means and covariances given soft assignments (the paper's estimates)."""
        totals = responsibilities.sum(dim=0)
        means = (responsibilities.t() @ features) / totals.clamp_min(MIN_MIXTURE_WEIGHT)[:, None]
        centred = features[None] - means[:, None]
        scaled = centred * (responsibilities.t() / totals.clamp_min(MIN_MIXTURE_WEIGHT)[:, None])[..., None]
        covariances = scaled.transpose(1, 2) @ centred
        return totals / len(features), means, covariances

    def _loss(self, standardized: th.Tensor) -> th.Tensor:
        features, squared_error = self._features(standardized)
        responsibilities = th.softmax(self.estimation(features), dim=1)
        weights, means, covariances = self._batch_mixture(features, responsibilities)
        energy = mixture_energy(features, *mixture_terms(weights, means, covariances, self.jitter))
        # Relative to the batch's feature variances, so that the penalty does not depend on the features' scales
        feature_variances = features.detach().var(dim=0) + self.jitter
        inverse_diagonals = (feature_variances / th.diagonal(covariances, dim1=-2, dim2=-1).add(self.jitter)).sum()
        return squared_error.mean() + self.lambda_energy * energy.mean() + self.lambda_cov * inverse_diagonals

    def _train_standardized(self, train: th.Tensor, validation: th.Tensor, config: TrainingConfig) -> dict[str, Any]:
        parameters = [*self.encoder.parameters(), *self.decoder.parameters(), *self.estimation.parameters()]
        losses = self._run_phase(self._loss, parameters, train, validation, config, "DAGMM")
        self._refit_mixture(th.cat((train, validation)))
        return {"losses": losses}

    @th.no_grad()
    def _refit_mixture(self, standardized: th.Tensor) -> None:
        """Mixture parameters from the whole training set, accumulated over chunks in float64."""
        self.eval()
        feature_dim = self.latent_dim + 2
        totals = standardized.new_zeros(self.n_components, dtype=th.float64)
        first_moments = standardized.new_zeros(self.n_components, feature_dim, dtype=th.float64)
        second_moments = standardized.new_zeros(self.n_components, feature_dim, feature_dim, dtype=th.float64)
        for chunk in standardized.split(CHUNK_SIZE):
            features = self._features(chunk)[0]
            responsibilities = th.softmax(self.estimation(features), dim=1).double()
            features = features.double()
            totals += responsibilities.sum(dim=0)
            first_moments += responsibilities.t() @ features
            second_moments += th.einsum("nk,nd,ne->kde", responsibilities, features, features)
        safe_totals = totals.clamp_min(MIN_MIXTURE_WEIGHT)
        means = first_moments / safe_totals[:, None]
        covariances = second_moments / safe_totals[:, None, None] - means[:, :, None] * means[:, None, :]
        self.mixture_weights = (totals / len(standardized)).float()
        self.mixture_means = means.float()
        self.mixture_covariances = covariances.float()

    @th.no_grad()
    def _prepare_scoring(self) -> None:
        """The mixture's scoring terms, computed in float64; the standardization as one multiply-add."""
        terms = mixture_terms(
            self.mixture_weights.double(), self.mixture_means.double(), self.mixture_covariances.double(), self.jitter
        )
        self._mixture_terms = tuple(term.float() for term in terms)
        self._input_scale = self.input_std.reciprocal()
        self._input_shift = -self.input_mean * self._input_scale

    def _score(self, inputs: th.Tensor) -> th.Tensor:
        standardized = th.addcmul(self._input_shift, inputs, self._input_scale)
        return mixture_energy(self._features(standardized)[0], *self._mixture_terms)
