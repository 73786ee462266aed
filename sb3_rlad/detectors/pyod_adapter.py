"""Adapter that turns a PyOD detector (https://github.com/yzhao062/pyod) into an sb3-rlad detector."""

import os
from importlib.metadata import PackageNotFoundError, version
from typing import Any, ClassVar

import numpy as np
import torch as th

from sb3_rlad.detectors.base import BaseDetector
from sb3_rlad.detectors.training import TrainingConfig

# PyOD's DeepSVDD before 3.6.3 never trains (its optimizer steps skip the network): refuse older versions
MIN_PYOD_VERSION = (3, 6, 3)


def check_pyod_version() -> str:
    """
    :return: The installed PyOD version
    :raises ImportError: Without PyOD, or with a version older than ``MIN_PYOD_VERSION``
    """
    required = ".".join(map(str, MIN_PYOD_VERSION))
    try:
        installed = version("pyod")
    except PackageNotFoundError as error:
        raise ImportError(f"PyODDetector needs PyOD >= {required}: pip install 'pyod>={required}'") from error
    release = tuple(int(part) for part in installed.split(".")[:3] if part.isdigit())
    if release < MIN_PYOD_VERSION:
        raise ImportError(
            f"PyODDetector needs PyOD >= {required} (PyOD's DeepSVDD before 3.6.3 never trains), "
            f"found {installed}: pip install -U 'pyod>={required}'"
        )
    return installed


class PyODDetector(BaseDetector):
    """
    Any PyOD detector as an sb3-rlad detector: the score is PyOD's ``decision_function`` (higher = more
    anomalous) of the concatenated (observation, action) vectors, computed on the CPU with numpy.

    By default ``fit()`` fits the PyOD model on the standardized training pairs. With ``prefitted=True`` the
    model is taken as already fitted on raw concatenated (observation, action) vectors: ``fit()`` then only
    records the input dimension and the calibration statistics, and inputs are not standardized.

    Not saveable: a PyOD model is a pickled scikit-learn style object, which cannot go in a detector file
    that ``torch.load(..., weights_only=True)`` reads, so ``save()`` raises. Keep the detector in memory
    (e.g. pass it to the RLAD algorithm directly) or refit it. Scoring runs PyOD on the CPU and copies the
    scores back to the detector's device, so it may be slow for large models (e.g. kNN on a big dataset).

    :param estimator: A PyOD detector instance (``pyod.models.*``), with ``fit(X)`` and ``decision_function(X)``
    :param prefitted: The estimator is already fitted on raw concatenated (observation, action) vectors
    :param validation_fraction: Unused by PyOD models, which fit on all pairs (kept at 0)
    :param patience: Unused (no early stopping)
    :param weight_decay: Unused
    """

    # PyOD scores have arbitrary offsets and signs: calibrate with a z-score and the sigmoid weight
    default_calibration: ClassVar[str] = "zscore"
    default_weight_fn: ClassVar[str] = "sigmoid"
    # Scores come from numpy: no gradient reaches the actions
    differentiable: ClassVar[bool] = False

    def __init__(
        self,
        estimator: Any,
        prefitted: bool = False,
        validation_fraction: float = 0.0,
        patience: int = 5,
        weight_decay: float = 0.0,
    ) -> None:
        check_pyod_version()
        super().__init__(validation_fraction=validation_fraction, patience=patience, weight_decay=weight_decay)
        if not (callable(getattr(estimator, "fit", None)) and callable(getattr(estimator, "decision_function", None))):
            raise TypeError(f"Expected a PyOD detector with fit() and decision_function(), got {type(estimator).__name__}")
        self.estimator = estimator
        self.prefitted = prefitted

    def _build(self, input_dim: int) -> None:
        """A PyOD model has no torch networks."""

    def _set_standardization(self, inputs: th.Tensor) -> None:
        super()._set_standardization(inputs)
        if self.prefitted:
            self.input_mean = th.zeros_like(self.input_mean)
            self.input_std = th.ones_like(self.input_std)

    def _train_standardized(self, train: th.Tensor, validation: th.Tensor, config: TrainingConfig) -> dict[str, Any]:
        if not self.prefitted:
            self.estimator.fit(th.cat((train, validation)).cpu().double().numpy())
        return {"pyod_model": type(self.estimator).__name__, "pyod_version": check_pyod_version()}

    def _score(self, inputs: th.Tensor) -> th.Tensor:
        standardized = ((inputs - self.input_mean) / self.input_std).cpu().double().numpy()
        scores = np.asarray(self.estimator.decision_function(standardized), dtype=np.float32)
        return th.as_tensor(scores, device=inputs.device)

    def save(self, path: str | os.PathLike) -> None:
        """
        Not supported: a PyOD model cannot be stored in a ``weights_only`` detector file.

        :param path: Unused
        """
        raise NotImplementedError(
            f"A {type(self).__name__} cannot be saved: its PyOD model is a pickled object, and sb3-rlad "
            "detector files hold tensors and primitive types only (torch.load(..., weights_only=True)). "
            "Keep it in memory or refit it; or use a native detector (DeepSVDD, DAGMM) that saves to .pt."
        )
