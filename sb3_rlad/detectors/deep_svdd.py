"""Deep SVDD (Ruff et al. 2018, "Deep One-Class Classification", https://proceedings.mlr.press/v80/ruff18a.html)."""

import itertools
from typing import Any, ClassVar, Literal

import torch as th
import torch.nn.functional as F
from torch import nn

from sb3_rlad.common.validation import check_sizes, is_share
from sb3_rlad.detectors.base import ActionFeatures, BaseDetector
from sb3_rlad.detectors.training import CHUNK_SIZE, TrainingConfig

# Centre coordinates closer to 0 than this are pushed to +-CENTER_EPS: a zero coordinate is trivially
# reached by zero weights.
CENTER_EPS = 0.1
BATCH_NORM_EPS = 1e-4


class DeepSVDD(BaseDetector):
    """
    Deep Support Vector Data Description: a network maps normal data into a small hypersphere around a
    fixed centre ``c``; the score is the squared distance of the embedding to ``c``.

    As the paper requires against hypersphere collapse, linear layers have no bias and batch norm has no
    affine parameters, and ``c`` (the mean embedding of the training data) is fixed, with coordinates
    ``|c_i| < 0.1`` pushed to +-0.1. The encoder is first pretrained as the encoder of an autoencoder.
    Scoring folds the input standardization and the batch-norm statistics into the linear layers, so a
    batch costs one small matmul per layer.

    The defaults come from the detection benchmark (``benchmarks/detectors.py``, hopper and halfcheetah):
    a wide one-hidden-layer encoder with a large embedding detects off-data actions better than a deeper,
    narrower one, and the one-class phase is kept short. Its loss keeps falling as training goes on while
    detection quality peaks after roughly 1,000 to 2,000 steps and then degrades (the hypersphere slowly
    collapses: every input, normal or not, is pulled towards ``c``), so the validation loss is no criterion
    for its length.

    :param hidden_sizes: Widths of the encoder's hidden layers
    :param rep_dim: Dimension of the embedding (the hypersphere's space)
    :param one_class_steps: Gradient steps of the one-class phase when ``fit()`` gets no ``epochs``
        (rounded up to whole epochs)
    :param objective: ``"one-class"`` (mean squared distance) or ``"soft-boundary"`` (radius ``R`` and slack ``nu``)
    :param nu: Soft-boundary only: fraction of training points allowed outside the sphere
    :param pretrain: Pretrain the encoder as an autoencoder before the one-class training
    :param negative_slope: Slope of the LeakyReLU activations
    :param validation_fraction: Fraction of the data held out for early stopping
    :param patience: Epochs without a validation improvement before a phase stops
    :param weight_decay: L2 penalty on the weights
    :param action_features: ``"raw"`` (the paper's (s, a) pairs) or ``"residual"`` (the actions replaced by their
        residuals under a Gaussian action model fitted first; see ``BaseDetector``)
    :param atanh_actions: Model ``atanh(a)`` of actions in [-1, 1] from tanh-squashed policies (see ``BaseDetector``)
    """

    default_calibration: ClassVar[str] = "ratio"
    default_weight_fn: ClassVar[str] = "inverse"
    default_lr: ClassVar[float] = 3e-4

    def __init__(
        self,
        hidden_sizes: tuple[int, ...] = (256,),
        rep_dim: int = 128,
        one_class_steps: int = 1_500,
        objective: Literal["one-class", "soft-boundary"] = "one-class",
        nu: float = 0.1,
        pretrain: bool = True,
        negative_slope: float = 0.01,
        validation_fraction: float = 0.1,
        patience: int = 5,
        weight_decay: float = 1e-6,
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
        if objective not in ("one-class", "soft-boundary"):
            raise ValueError(f"objective must be 'one-class' or 'soft-boundary', got {objective!r}")
        if not is_share(nu, zero_allowed=False):
            raise ValueError(f"nu must be in (0, 1], got {nu!r}")
        check_sizes(hidden_sizes=hidden_sizes, rep_dim=rep_dim)
        self.hidden_sizes = tuple(hidden_sizes)
        self.rep_dim = rep_dim
        self.one_class_steps = one_class_steps
        self.objective = objective
        self.nu = nu
        self.pretrain = pretrain
        self.negative_slope = negative_slope
        self.register_buffer("center", th.zeros(rep_dim))
        self.register_buffer("radius", th.zeros(()))

    def _mlp(self, sizes: list[int]) -> nn.Sequential:
        """Bias-free linear layers with affine-free batch norm and LeakyReLU between them."""
        layers: list[nn.Module] = []
        for n_in, n_out in itertools.pairwise(sizes[:-1]):
            layers += [
                nn.Linear(n_in, n_out, bias=False),
                nn.BatchNorm1d(n_out, eps=BATCH_NORM_EPS, affine=False),
                nn.LeakyReLU(self.negative_slope),
            ]
        layers.append(nn.Linear(sizes[-2], sizes[-1], bias=False))
        return nn.Sequential(*layers)

    def _build(self, input_dim: int) -> None:
        sizes = [input_dim, *self.hidden_sizes, self.rep_dim]
        self.encoder = self._mlp(sizes)
        self.decoder = self._mlp(sizes[::-1])

    def _squared_distances(self, standardized: th.Tensor) -> th.Tensor:
        return (self.encoder(standardized) - self.center).square().sum(dim=1)

    def _reconstruction_loss(self, standardized: th.Tensor) -> th.Tensor:
        return (self.decoder(self.encoder(standardized)) - standardized).square().sum(dim=1).mean()

    def _one_class_loss(self, standardized: th.Tensor) -> th.Tensor:
        distances = self._squared_distances(standardized)
        if self.objective == "one-class":
            return distances.mean()
        radius_sq = self.radius.square()
        return radius_sq + (distances - radius_sq).clamp_min(0.0).mean() / self.nu

    def _train_standardized(self, train: th.Tensor, validation: th.Tensor, config: TrainingConfig) -> dict[str, Any]:
        history: dict[str, Any] = {}
        if self.pretrain:
            parameters = [*self.encoder.parameters(), *self.decoder.parameters()]
            history["pretrain_losses"] = self._run_phase(
                self._reconstruction_loss, parameters, train, validation, config, "AE pretraining"
            )
        self._init_center(train)
        self.radius.zero_()
        history["losses"] = self._run_phase(
            self._one_class_loss,
            list(self.encoder.parameters()),
            train,
            validation,
            config,
            "Deep SVDD",
            on_epoch_end=(lambda: self._update_radius(train)) if self.objective == "soft-boundary" else None,
            gradient_steps=self.one_class_steps,
        )
        return history

    @th.no_grad()
    def _embed(self, standardized: th.Tensor) -> th.Tensor:
        self.eval()
        return th.cat([self.encoder(chunk) for chunk in standardized.split(CHUNK_SIZE)])

    def _init_center(self, train: th.Tensor) -> None:
        center = self._embed(train).mean(dim=0)
        near_zero = center.abs() < CENTER_EPS
        self.center = th.where(near_zero, th.where(center < 0, -CENTER_EPS, CENTER_EPS), center)

    def _update_radius(self, train: th.Tensor) -> None:
        """Soft-boundary: ``R`` = the (1 - nu) quantile of the distances to ``c`` (of up to 100k training points)."""
        distances = (self._embed(train[:100_000]) - self.center).square().sum(dim=1).sqrt()
        self.radius = th.quantile(distances, 1.0 - self.nu)

    @th.no_grad()
    def _prepare_scoring(self) -> None:
        """Fold standardization, batch norm and the centre into (weight^T, bias) pairs, computed in float64."""
        linears = [module for module in self.encoder if isinstance(module, nn.Linear)]
        norms = [module for module in self.encoder if isinstance(module, nn.BatchNorm1d)]
        weight = linears[0].weight.double() / self.input_std.double()
        bias = -weight @ self.input_mean.double()
        folded = []
        for norm, next_linear in zip(norms, linears[1:], strict=True):
            assert norm.running_mean is not None and norm.running_var is not None
            inv_norm_std = (norm.running_var.double() + norm.eps).rsqrt()
            folded.append((weight * inv_norm_std[:, None], (bias - norm.running_mean) * inv_norm_std))
            weight, bias = next_linear.weight.double(), weight.new_zeros(next_linear.out_features)
        folded.append((weight, bias - self.center.double()))
        self._folded_layers = [(weight.t().float().contiguous(), bias.float()) for weight, bias in folded]

    def _score(self, inputs: th.Tensor) -> th.Tensor:
        *hidden_layers, (last_weight_t, last_bias) = self._folded_layers
        hidden = inputs
        for weight_t, bias in hidden_layers:
            hidden = F.leaky_relu(th.addmm(bias, hidden, weight_t), self.negative_slope)
        return th.addmm(last_bias, hidden, last_weight_t).square().sum(dim=1)
