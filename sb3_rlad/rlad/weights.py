"""
From anomaly scores to sample weights (the RLAD method page of the docs).

A weight function ``f`` is non-negative and non-increasing. Scores are first calibrated with
statistics of the detector's training scores (median ``m``, spread ``s``):

- ``"ratio"`` (non-negative scores, Deep SVDD): ``x = u / m``, so the training median maps to ``x0 = 1``;
- ``"zscore"`` (scores of any sign, DAGMM energies): ``x = (u - m) / s``, so the median maps to ``x0 = 0``;
- ``"none"``: ``x = u`` and the raw ``f(x)`` is returned (the paper's weights).

With a calibration, ``w = min(w_max, f(x) / f(x0))``: the training median gets weight 1, more typical
samples up to ``w_max``, atypical ones proportionally less. The functions:

- ``"inverse"``: ``f(x) = 1 / max(x, eps)`` (paper, Deep SVDD);
- ``"sigmoid"``: ``f(x) = sigmoid(-x)`` (paper, DAGMM; with ``"zscore"`` this is ``2 sigmoid(-z)``);
- ``"exp"``: ``f(x) = exp(-(x - 1) / T)``;
- ``"none"``: ``f(x) = 1``;
- any callable mapping a tensor of calibrated scores to a tensor of weights.
"""

from collections.abc import Callable, Mapping
from functools import partial
from typing import Literal, Protocol

import torch as th

WeightFunction = Callable[[th.Tensor], th.Tensor]
Calibration = Literal["ratio", "zscore", "none"]

# Reference point x0 that the training median maps to, per calibration
CALIBRATION_REFERENCE: dict[str, float] = {"ratio": 1.0, "zscore": 0.0}


def inverse_weight(x: th.Tensor, eps: float = 1e-6) -> th.Tensor:
    """
    ``f(x) = 1 / max(x, eps)``.

    :param x: Calibrated scores
    :param eps: Lower bound on ``x`` (scores at or below it get ``1 / eps``)
    :return: Weights
    """
    return x.clamp_min(eps).reciprocal()


def sigmoid_weight(x: th.Tensor) -> th.Tensor:
    """
    ``f(x) = sigmoid(-x)``.

    :param x: Calibrated scores
    :return: Weights in (0, 1)
    """
    return th.sigmoid(-x)


def exp_weight(x: th.Tensor, temperature: float = 1.0) -> th.Tensor:
    """
    ``f(x) = exp(-(x - 1) / T)``.

    :param x: Calibrated scores
    :param temperature: ``T > 0``; larger values down-weight atypical samples more gently
    :return: Weights
    """
    return th.exp((1.0 - x) / temperature)


def constant_weight(x: th.Tensor) -> th.Tensor:
    """
    ``f(x) = 1``: no weighting.

    :param x: Calibrated scores
    :return: Ones shaped like ``x``
    """
    return th.ones_like(x)


WEIGHT_FUNCTIONS: dict[str, WeightFunction] = {
    "inverse": inverse_weight,
    "sigmoid": sigmoid_weight,
    "exp": exp_weight,
    "none": constant_weight,
}


def get_weight_function(weight_fn: str | WeightFunction, temperature: float = 1.0) -> WeightFunction:
    """
    Resolve a weight function by name, or pass a callable through.

    :param weight_fn: One of ``WEIGHT_FUNCTIONS`` or a callable tensor -> tensor
    :param temperature: Temperature of ``"exp"``
    :return: The weight function
    """
    if callable(weight_fn):
        return weight_fn
    if weight_fn not in WEIGHT_FUNCTIONS:
        raise ValueError(f"Unknown weight function {weight_fn!r}, expected one of {sorted(WEIGHT_FUNCTIONS)} or a callable")
    if weight_fn == "exp":
        if temperature <= 0:
            raise ValueError(f"The temperature of the 'exp' weight must be positive, got {temperature}")
        return partial(exp_weight, temperature=temperature)
    return WEIGHT_FUNCTIONS[weight_fn]


class ScoreWeighting:
    """
    Turn a batch of anomaly scores into detached sample weights (see the module docstring for the formulas).

    :param weight_fn: Name in ``WEIGHT_FUNCTIONS`` or a callable tensor -> tensor
    :param calibration: ``"ratio"``, ``"zscore"`` or ``"none"``
    :param median: Median of the detector's training scores
    :param spread: Spread of the detector's training scores (used by ``"zscore"``)
    :param w_max: Upper bound on the weights; ``None`` for no bound
    :param temperature: Temperature of the ``"exp"`` weight
    :param normalize_batch: Divide the weights by their batch mean (before clipping to ``w_max``). Off by
        default: it would cancel the down-weighting when a whole batch is out of distribution.
    """

    def __init__(
        self,
        weight_fn: str | WeightFunction = "inverse",
        calibration: Calibration = "ratio",
        median: float = 1.0,
        spread: float = 1.0,
        w_max: float | None = 1.0,
        temperature: float = 1.0,
        normalize_batch: bool = False,
    ) -> None:
        if w_max is not None and w_max <= 0:
            raise ValueError(f"w_max must be positive or None, got {w_max}")
        if weight_fn == "inverse" and calibration == "zscore":
            raise ValueError("The 'inverse' weight needs non-negative scores: use calibration 'ratio' or 'none', not 'zscore'")
        self.weight_fn = get_weight_function(weight_fn, temperature)
        self.calibration = calibration
        self.w_max = w_max
        self.normalize_batch = normalize_batch
        self._shift, self._scale = self._calibration_map(calibration, median, spread)
        self._norm = self._median_normalizer(calibration)

    @staticmethod
    def _calibration_map(calibration: Calibration, median: float, spread: float) -> tuple[float, float]:
        """Return ``(shift, scale)`` with calibrated score ``x = (u - shift) * scale``."""
        if calibration == "none":
            return 0.0, 1.0
        if calibration == "ratio":
            if not median > 0:
                raise ValueError(f"'ratio' calibration needs a positive training median score, got {median}")
            return 0.0, 1.0 / median
        if calibration == "zscore":
            if not spread > 0:
                raise ValueError(f"'zscore' calibration needs a positive training score spread, got {spread}")
            return median, 1.0 / spread
        raise ValueError(f"Unknown calibration {calibration!r}, expected 'ratio', 'zscore' or 'none'")

    def _median_normalizer(self, calibration: Calibration) -> float:
        """Return ``1 / f(x0)`` so that the training median gets weight 1 (1 without calibration)."""
        if calibration == "none":
            return 1.0
        reference = th.tensor([CALIBRATION_REFERENCE[calibration]])
        f_reference = float(self.weight_fn(reference)[0])
        if not 0 < f_reference < float("inf"):
            raise ValueError(
                f"The weight function gives f({reference.item()}) = {f_reference} at the training median under "
                f"{calibration!r} calibration; it must be positive and finite (try another calibration)"
            )
        return 1.0 / f_reference

    def __call__(self, scores: th.Tensor) -> th.Tensor:
        """
        :param scores: Anomaly scores, shape (batch,)
        :return: Detached weights, same shape, dtype and device
        """
        scores = scores.detach()
        weights = self.weight_fn((scores - self._shift) * self._scale) * self._norm
        if self.normalize_batch:
            weights = weights / weights.mean().clamp_min(1e-12)
        if self.w_max is not None:
            weights = weights.clamp_max(self.w_max)
        return weights


class CalibratedScorer(Protocol):
    """A fitted detector, as the weights see it: the statistics of its training scores and its defaults."""

    @property
    def calibration_stats(self) -> Mapping[str, float]: ...

    @property
    def default_calibration(self) -> str: ...

    @property
    def default_weight_fn(self) -> str: ...


def score_weighting(
    detector: CalibratedScorer,
    weight_fn: str | WeightFunction | None = None,
    calibration: str = "auto",
    w_max: float | None = 1.0,
    temperature: float = 1.0,
    normalize_batch: bool = False,
) -> ScoreWeighting:
    """
    The score -> weight map calibrated on a fitted detector's training scores.

    :param detector: A fitted detector
    :param weight_fn: Weight function name or callable (the detector's ``default_weight_fn`` if None)
    :param calibration: ``"ratio"``, ``"zscore"``, ``"none"`` or ``"auto"`` (the detector's ``default_calibration``)
    :param w_max: Upper bound on the weights; None for no bound
    :param temperature: Temperature of the ``"exp"`` weight
    :param normalize_batch: Divide the weights by their batch mean
    :return: A callable mapping a tensor of the detector's scores to weights
    """
    if not detector.calibration_stats:
        raise RuntimeError(f"This {type(detector).__name__} is not fitted: call fit() first or use load_detector()")
    resolved = detector.default_calibration if calibration == "auto" else calibration
    if resolved not in ("ratio", "zscore", "none"):
        raise ValueError(f"Unknown calibration {calibration!r}, expected 'auto', 'ratio', 'zscore' or 'none'")
    return ScoreWeighting(
        weight_fn=detector.default_weight_fn if weight_fn is None else weight_fn,
        calibration=resolved,  # type: ignore[arg-type]
        median=detector.calibration_stats["median"],
        spread=detector.calibration_stats["spread"],
        w_max=w_max,
        temperature=temperature,
        normalize_batch=normalize_batch,
    )


def weight_statistics(weights: th.Tensor) -> dict[str, th.Tensor]:
    """
    Per-update logging statistics, as 0-d tensors so that no host sync happens until the caller logs them.

    :param weights: Weights of a batch
    :return: weight mean / min / p10 / p90, fraction of weights below 0.5
    """
    sorted_weights = weights.float().flatten().sort().values
    return {
        "weight_mean": weights.mean(),
        "weight_min": sorted_weights[0],
        "weight_p10": _sorted_quantile(sorted_weights, 0.1),
        "weight_p90": _sorted_quantile(sorted_weights, 0.9),
        "weight_frac_below_half": (weights < 0.5).float().mean(),
    }


def _sorted_quantile(sorted_values: th.Tensor, q: float) -> th.Tensor:
    """``th.quantile`` (linear interpolation) of already sorted values, without its per-call overhead."""
    position = q * (len(sorted_values) - 1)
    low = int(position)
    high = min(low + 1, len(sorted_values) - 1)
    return sorted_values[low] + (position - low) * (sorted_values[high] - sorted_values[low])
