"""The anomaly detectors' contract and life cycle: fit, score, calibrate, save and restore."""

import inspect
import io
import math
import os
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any, ClassVar, Literal, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.utils import get_device
from torch import nn

from sb3_rlad.common.files import atomic_path
from sb3_rlad.common.validation import check_sizes, is_finite_number, is_share
from sb3_rlad.detectors.action_model import ACTION_MODEL_BATCH_SIZE, ACTION_MODEL_LR, ResidualActionModel
from sb3_rlad.detectors.checkpoint import FILE_FORMAT, FORMAT_VERSION
from sb3_rlad.detectors.inputs import (
    ArrayLike,
    DetectorData,
    atanh_of_actions,
    concat_pair,
    split_pairs,
    standardization,
    training_data,
)
from sb3_rlad.detectors.training import CHUNK_SIZE, LossFunction, TrainingConfig, check_progress_bar, run_phase, seeded

# Re-exported for tests/test_detectors.py, which imports it from this module
from sb3_rlad.detectors.training import _EarlyStopping as _EarlyStopping

SelfBaseDetector = TypeVar("SelfBaseDetector", bound="BaseDetector")
ActionFeatures = Literal["raw", "residual"]


class BaseDetector(nn.Module, ABC):
    """
    Base class of the anomaly detectors on concatenated (observation, action) vectors.

    Constructors take hyperparameters only, stored as attributes of the same names (``get_params()``
    reads them back, as in scikit-learn); the input dimension comes from the data given to ``fit()``.
    Inputs are standardized with the training data's per-feature mean and std, which the detector stores.
    Fitted on an ``OfflineReplayBuffer``, it also keeps the dataset's name (``dataset_name``, None otherwise).
    A higher score means more anomalous.

    The constructor and ``_build()`` also run on the meta device: ``load_detector()`` compares the tensor
    shapes that a file's hyperparameters build with the file's own before it allocates any network.

    :param validation_fraction: Fraction of the data held out for early stopping (0 disables it)
    :param patience: Epochs without a validation improvement before training stops
    :param weight_decay: L2 penalty of the optimizer
    :param action_features: ``"raw"``: the detector sees the standardized (s, a) pairs (the paper's inputs);
        ``"residual"``: ``fit()`` first fits a Gaussian action model ``N(mu(s), diag sigma(s)^2)``
        (:class:`~sb3_rlad.detectors.action_model.ResidualActionModel`) and the detector sees
        ``(s, (a - mu(s)) / sigma(s))`` instead, so an action that is typical on its own but not at its state lies
        far from the data
    :param atanh_actions: Model ``atanh(a)`` instead of ``a``: for actions in [-1, 1] (an ``OfflineReplayBuffer``
        rescales them so) from tanh-squashed policies such as SAC's, which are Gaussian before the tanh. It
        stretches the region near the bounds where such behaviour concentrates; an action exactly at a bound,
        which a tanh policy only reaches when its float32 tanh saturates, maps to atanh(1 - 1e-6) = 7.25
    """

    # The name register_detector() gave the class (stored in saved files)
    registered_name: ClassVar[str | None] = None
    # The score calibration ("ratio": non-negative scores, "zscore": any sign) and weight function that suit
    # the detector's scores, for the RLAD weights
    default_calibration: ClassVar[str] = "ratio"
    default_weight_fn: ClassVar[str] = "inverse"
    default_batch_size: ClassVar[int] = 1024
    default_lr: ClassVar[float] = 1e-3
    # Whether the score has a usable gradient with respect to the action (an actor penalty differentiates it)
    differentiable: ClassVar[bool] = True
    # Without ``epochs``, train for about this many gradient steps per phase (at least 1, at most max epochs)
    default_gradient_steps: ClassVar[int] = 5_000
    max_default_epochs: ClassVar[int] = 100

    def __init__(
        self,
        validation_fraction: float = 0.1,
        patience: int = 5,
        weight_decay: float = 1e-6,
        action_features: ActionFeatures = "raw",
        atanh_actions: bool = False,
    ) -> None:
        super().__init__()
        if not (is_share(validation_fraction) and validation_fraction < 1):
            raise ValueError(f"validation_fraction must be in [0, 1), got {validation_fraction!r}")
        if action_features not in ("raw", "residual"):
            raise ValueError(f"action_features must be 'raw' or 'residual', got {action_features!r}")
        self.validation_fraction = validation_fraction
        self.patience = patience
        self.weight_decay = weight_decay
        self.action_features = action_features
        self.atanh_actions = atanh_actions
        self.action_model: ResidualActionModel | None = None
        self.input_dim: int | None = None
        self.action_dim: int | None = None
        self.dataset_name: str | None = None
        self.register_buffer("input_mean", th.zeros(0), persistent=False)
        self.register_buffer("input_std", th.ones(0), persistent=False)
        self.calibration_stats: dict[str, float] = {}
        self.fit_metadata: dict[str, Any] = {}

    # ----- what a detector implements -----

    @abstractmethod
    def _build(self, input_dim: int) -> None:
        """Create the networks for inputs of ``input_dim`` features."""

    @abstractmethod
    def _train_standardized(self, train: th.Tensor, validation: th.Tensor, config: TrainingConfig) -> dict[str, Any]:
        """Train on standardized inputs; return primitive-typed training history for the fit metadata."""

    @abstractmethod
    def _score(self, inputs: th.Tensor) -> th.Tensor:
        """Scores of raw (unstandardized) concatenated inputs, shape (n, input_dim) -> (n,)."""

    def _prepare_scoring(self) -> None:
        """Precompute what ``_score()`` needs from the trained state (after fit and after load)."""

    # ----- public API -----

    @property
    def device(self) -> th.device:
        """Device of the detector's tensors."""
        return self.input_mean.device

    @property
    def is_fitted(self) -> bool:
        """Whether the detector was fitted or loaded."""
        return bool(self.calibration_stats)

    def _apply(self, fn: Callable[[th.Tensor], th.Tensor], recurse: bool = True) -> "BaseDetector":
        """Moving or casting a fitted detector (``to()``, ``cuda()``, ...) refreshes what scoring precomputed."""
        super()._apply(fn, recurse)
        if self.is_fitted:
            self._prepare_scoring()
        return self

    def get_params(self) -> dict[str, Any]:
        """
        :return: The constructor's keyword arguments (hyperparameters) of this detector
        """
        signature = inspect.signature(type(self).__init__)
        return {name: getattr(self, name) for name in signature.parameters if name != "self"}

    def fit(
        self: SelfBaseDetector,
        data: DetectorData,
        *,
        epochs: int | None = None,
        batch_size: int | None = None,
        lr: float | None = None,
        seed: int | None = None,
        device: th.device | str = "auto",
        progress_bar: bool = False,
    ) -> SelfBaseDetector:
        """
        Fit the detector on (observation, action) pairs, then store the calibration statistics of its
        training scores.

        :param data: An ``OfflineReplayBuffer`` or an ``(observations, actions)`` pair of 2-D arrays or tensors
        :param epochs: Epochs per training phase; by default about ``default_gradient_steps`` gradient steps,
            capped at ``max_default_epochs`` (early stopping may end a phase sooner)
        :param batch_size: Mini-batch size (``default_batch_size`` if None)
        :param lr: Adam learning rate (``default_lr`` if None)
        :param seed: Seed for initialization, the validation split and shuffling (the global RNG is left alone)
        :param device: Device to train and score on ("auto": cuda if available)
        :param progress_bar: Show a progress bar (tqdm and rich)
        :return: This detector
        """
        check_progress_bar(progress_bar)
        self.check_fit_arguments(epochs=epochs, batch_size=batch_size, lr=lr)
        device = get_device(device)
        pairs = training_data(data, device)
        inputs = atanh_of_actions(pairs.inputs, pairs.action_dim, check_range=True) if self.atanh_actions else pairs.inputs
        batch_size = self.default_batch_size if batch_size is None else batch_size
        lr = self.default_lr if lr is None else lr
        start = time.perf_counter()
        self.calibration_stats = {}
        self.dataset_name = pairs.dataset_name
        config = TrainingConfig(epochs, batch_size, lr, progress_bar)
        with seeded(seed, device):
            self._set_standardization(inputs)
            self._build_networks(inputs.shape[1], pairs.action_dim)
            self.to(device)
            train, validation = self._split((inputs - self.input_mean) / self.input_std)
            history = self._fit_action_model(train, validation, config)
            history.update(self._train_standardized(train, validation, config))
            del train, validation
            self.eval()
            self._prepare_scoring()
            self._calibrate(inputs)
        self.fit_metadata = {
            "n_samples": inputs.shape[0],
            "batch_size": batch_size,
            "lr": lr,
            "seed": seed,
            "fit_seconds": time.perf_counter() - start,
            "torch_version": str(th.__version__),
            **history,
        }
        return self

    @th.no_grad()
    def score(self, observations: ArrayLike, actions: ArrayLike) -> th.Tensor:
        """
        Anomaly scores of (observation, action) pairs: higher is more anomalous.

        :param observations: Shape (n, obs_dim), numpy or torch (float32 tensors on ``device`` avoid any copy)
        :param actions: Shape (n, action_dim)
        :return: Float32 tensor of shape (n,) on the detector's device
        """
        return self._score_inputs(self._concat_inputs(observations, actions))

    def differentiable_score(self, observations: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        The scores of :meth:`score`, with gradients: an actor penalty differentiates them with respect to the
        actions. Only for detectors that declare ``differentiable = True``.

        :param observations: Float32 tensor of shape (n, obs_dim) on the detector's device
        :param actions: Float32 tensor of shape (n, action_dim), usually a policy's reparametrized actions
        :return: Float32 tensor of shape (n,) that keeps the autograd graph of ``observations`` and ``actions``
        """
        if not self.differentiable:
            raise TypeError(
                f"{type(self).__name__} has no differentiable score: an actor penalty needs a detector with "
                "differentiable = True (deep_svdd, dagmm, action_density, vae, rnd)"
            )
        return self._score_inputs(self._concat_inputs(observations, actions))

    @staticmethod
    def check_fit_arguments(**kwargs: Any) -> None:
        """
        Refuse, before any data is loaded, what :meth:`fit` would refuse (an RLAD model checks its
        ``detector_fit_kwargs`` when it is made, not when the detector is fitted).

        :param kwargs: Keyword arguments of :meth:`fit`
        :raise ValueError: For an argument that :meth:`fit` does not take, or a value out of its range
        """
        accepted = [name for name in inspect.signature(BaseDetector.fit).parameters if name not in ("self", "data")]
        unknown = sorted(set(kwargs) - set(accepted))
        if unknown:
            raise ValueError(f"Unknown arguments {unknown} of a detector's fit(); it takes {accepted}")
        for name in ("epochs", "batch_size"):
            if kwargs.get(name) is not None:
                check_sizes(**{name: kwargs[name]})
        lr = kwargs.get("lr")
        if lr is not None and not (is_finite_number(lr) and lr > 0):
            raise ValueError(f"lr must be a number > 0, got {lr!r}")

    def save(self, path: str | os.PathLike) -> None:
        """
        Write the detector to one ``.pt`` file of tensors and primitive types only, readable with
        ``torch.load(path, weights_only=True)``; the write is atomic, and the same fitted detector always gives the
        same bytes. Load it with ``load_detector()``.

        :param path: Destination file
        """
        self._check_fitted()
        name = type(self).registered_name
        if name is None or vars(type(self)).get("registered_name") != name:
            raise ValueError(
                f"{type(self).__name__} is not registered: call register_detector(name, {type(self).__name__}) before saving"
            )
        checkpoint = {
            "format": FILE_FORMAT,
            "format_version": FORMAT_VERSION,
            "detector": name,
            "class_name": type(self).__name__,
            "kwargs": self.get_params(),
            "input_dim": self.input_dim,
            "action_dim": self.action_dim,
            "dataset_name": self.dataset_name,
            "input_stats": {"mean": self.input_mean.cpu(), "std": self.input_std.cpu()},
            "calibration": dict(self.calibration_stats),
            "fit_metadata": dict(self.fit_metadata),
            "state_dict": {key: value.cpu() for key, value in self.state_dict().items()},
        }
        contents = io.BytesIO()  # torch names its archive after the file: in memory, one detector gives one file
        th.save(checkpoint, contents)
        with atomic_path(path) as partial:
            partial.write_bytes(contents.getvalue())

    def load_checkpoint(self, checkpoint: dict[str, Any], device: th.device) -> None:
        """
        Restore a fitted state from a validated checkpoint dictionary (``load_detector()`` calls this).

        :param checkpoint: The dictionary ``save()`` writes
        :param device: Device to put the detector on
        """
        self._build_networks(checkpoint["input_dim"], checkpoint["action_dim"])
        self.dataset_name = checkpoint["dataset_name"]
        self.input_mean = checkpoint["input_stats"]["mean"].float()
        self.input_std = checkpoint["input_stats"]["std"].float()
        self.load_state_dict(checkpoint["state_dict"])
        self.fit_metadata = dict(checkpoint["fit_metadata"])
        self.calibration_stats = dict(checkpoint["calibration"])
        self.eval()
        self.to(device)

    def check_input_dim(self, input_dim: int, source: str = "the model") -> None:
        """
        Refuse a detector whose input dimension differs from ``input_dim``.

        :param input_dim: Expected observation + action dimension
        :param source: What the expected dimension comes from, for the error message
        """
        self._check_fitted()
        if input_dim != self.input_dim:
            raise ValueError(
                f"The detector takes (observation, action) vectors of dimension {self.input_dim}, "
                f"but {source} has observation + action dimension {input_dim}"
            )

    def check_spaces(self, obs_dim: int, action_dim: int, source: str = "the model's spaces") -> None:
        """
        Refuse a detector fitted on observations or actions of other dimensions, even when their sum is the same.

        :param obs_dim: Expected observation dimension
        :param action_dim: Expected action dimension
        :param source: What the expected dimensions come from, for the error message
        """
        self.check_input_dim(obs_dim + action_dim, f"{source} (obs {obs_dim} + actions {action_dim})")
        assert self.input_dim is not None and self.action_dim is not None
        if action_dim != self.action_dim:
            raise ValueError(
                f"The detector takes observations of shape ({self.input_dim - self.action_dim},) and actions of shape "
                f"({self.action_dim},), not the shapes ({obs_dim},) and ({action_dim},) of {source}"
            )

    # ----- training helpers for subclasses -----

    def _default_epochs(self, n_train: int, batch_size: int, gradient_steps: int | None = None) -> int:
        """Epochs for about ``gradient_steps`` (``default_gradient_steps`` if None) gradient steps."""
        steps_per_epoch = max(1, n_train // batch_size)
        budget = self.default_gradient_steps if gradient_steps is None else gradient_steps
        return int(np.clip(math.ceil(budget / steps_per_epoch), 1, self.max_default_epochs))

    def _run_phase(
        self,
        loss_fn: LossFunction,
        parameters: list[nn.Parameter],
        train: th.Tensor,
        validation: th.Tensor,
        config: TrainingConfig,
        description: str,
        on_epoch_end: Callable[[], None] | None = None,
        gradient_steps: int | None = None,
    ) -> list[float]:
        """
        Adam on ``loss_fn`` over shuffled mini-batches (the last incomplete one dropped), with early stopping
        (``patience``) on the validation loss; the detector's state of the best validation epoch is restored.

        :param loss_fn: Mean loss of a batch of standardized inputs
        :param parameters: Parameters to optimize (with ``weight_decay``)
        :param train: Standardized training inputs
        :param validation: Standardized validation inputs (empty: no early stopping)
        :param config: Epochs (None: ``_default_epochs``), batch size, learning rate, progress bar
        :param description: Name of the phase for the progress bar
        :param on_epoch_end: Called after each epoch, before validation
        :param gradient_steps: Step budget of the phase when ``config.epochs`` is None
            (``default_gradient_steps`` if None)
        :return: Validation loss (or last training loss without validation data) per epoch
        """
        if config.epochs is None:
            config = config._replace(epochs=self._default_epochs(len(train), config.batch_size, gradient_steps))
        return run_phase(
            self, loss_fn, parameters, train, validation, config, description, self.patience, self.weight_decay, on_epoch_end
        )

    def _split_pairs(self, inputs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """(observations, actions) columns of concatenated rows."""
        assert self.action_dim is not None
        return split_pairs(inputs, self.action_dim)

    def _set_standardization(self, inputs: th.Tensor) -> None:
        """Store the per-feature mean and std of the training inputs."""
        self.input_mean, self.input_std = standardization(inputs)

    # ----- internals -----

    def _check_fitted(self) -> None:
        if not self.is_fitted:
            raise RuntimeError(f"This {type(self).__name__} is not fitted: call fit() first or use load_detector()")

    def _build_networks(self, input_dim: int, action_dim: int) -> None:
        """
        Create the action model (``action_features="residual"``) and the detector's networks.

        :param input_dim: Number of input features
        :param action_dim: How many of them, the last ones, are the action
        """
        self.input_dim, self.action_dim = input_dim, action_dim
        if self.action_features == "residual":
            self.action_model = ResidualActionModel(input_dim - action_dim, action_dim)
        self._build(input_dim)

    def _split(self, inputs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """Random (train, validation) split of the rows."""
        n_validation = int(len(inputs) * self.validation_fraction)
        order = th.randperm(len(inputs), device=inputs.device)
        return inputs[order[n_validation:]], inputs[order[:n_validation]]

    def _fit_action_model(self, train: th.Tensor, validation: th.Tensor, config: TrainingConfig) -> dict[str, Any]:
        """
        ``action_features="residual"``: fit the action model, then replace the actions of ``train`` and
        ``validation`` (in place) by their residuals.
        """
        if self.action_model is None:
            return {}
        losses = self._run_phase(
            self.action_model.loss,
            list(self.action_model.parameters()),
            train,
            validation,
            config._replace(batch_size=ACTION_MODEL_BATCH_SIZE, lr=ACTION_MODEL_LR),
            "Action model",
        )
        for standardized in (train, validation):
            self.action_model.replace_actions_by_residuals(standardized)
        return {"action_model_losses": losses}

    def _concat_inputs(self, observations: ArrayLike, actions: ArrayLike) -> th.Tensor:
        """Concatenated inputs for scoring, checked against the fitted input dimension."""
        self._check_fitted()
        assert self.action_dim is not None
        inputs = concat_pair(observations, actions, self.device)
        if inputs.shape[1] != self.input_dim:
            raise ValueError(
                f"The detector takes observation + action dimension {self.input_dim}, "
                f"got {observations.shape[1]} + {actions.shape[1]} = {inputs.shape[1]}"
            )
        return atanh_of_actions(inputs, self.action_dim) if self.atanh_actions else inputs

    def _score_inputs(self, inputs: th.Tensor) -> th.Tensor:
        """
        Scores of raw concatenated inputs; with residual action features the actions become
        ``mean_a + std_a * residual``, which the subclass's own standardization maps to the residual.
        """
        if self.action_model is None:
            return self._score(inputs)
        observations = self._split_pairs(inputs)[0]
        n_obs = observations.shape[1]
        residuals = self.action_model.residuals((inputs - self.input_mean) / self.input_std)
        actions = th.addcmul(self.input_mean[n_obs:], self.input_std[n_obs:], residuals)
        return self._score(th.cat((observations, actions), dim=1))

    @th.no_grad()
    def _score_in_chunks(self, inputs: th.Tensor) -> th.Tensor:
        return th.cat([self._score_inputs(chunk) for chunk in inputs.split(CHUNK_SIZE)])

    def _calibrate(self, inputs: th.Tensor) -> None:
        """Store the median and spread of the training scores (the spread is the IQR scaled to a normal std)."""
        scores = self._score_in_chunks(inputs).double().cpu().numpy()
        if not np.isfinite(scores).all():
            raise RuntimeError(f"{type(self).__name__} produced non-finite scores on its training data")
        q25, median, q75 = np.percentile(scores, [25, 50, 75])
        std = float(scores.std())
        robust_std = float(q75 - q25) / 1.349
        spread = robust_std if robust_std > 0 else std if std > 0 else 1.0
        self.calibration_stats = {
            "median": float(median),
            "spread": spread,
            "std": std,
            "iqr": float(q75 - q25),
            "mean": float(scores.mean()),
        }
