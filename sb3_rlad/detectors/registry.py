"""Detector registry: make detectors by name and load saved ones."""

import inspect
import os
from typing import Any

import torch as th
from stable_baselines3.common.utils import get_device

from sb3_rlad.detectors.base import BaseDetector
from sb3_rlad.detectors.checkpoint import DetectorFileError, check_state_dict_shapes, read_checkpoint

DETECTOR_REGISTRY: dict[str, type[BaseDetector]] = {}


def register_detector(name: str, detector_class: type[BaseDetector]) -> type[BaseDetector]:
    """
    Make a detector class available to ``make_detector(name)`` and ``load_detector()``.

    :param name: Registry name (stored in saved files)
    :param detector_class: A subclass of ``BaseDetector``
    :return: The class
    """
    if not (isinstance(detector_class, type) and issubclass(detector_class, BaseDetector)):
        raise TypeError(f"A detector must subclass BaseDetector, got {detector_class!r}")
    registered = DETECTOR_REGISTRY.get(name)
    # A class defined again (a re-run notebook cell) replaces its earlier definition
    redefined = registered is not None and _qualified_name(registered) == _qualified_name(detector_class)
    if registered is not None and registered is not detector_class and not redefined:
        raise ValueError(f"The detector name {name!r} is already registered for {registered.__name__}")
    DETECTOR_REGISTRY[name] = detector_class
    detector_class.registered_name = name
    return detector_class


def make_detector(name: str, **kwargs: Any) -> BaseDetector:
    """
    :param name: Registry name, e.g. ``"deep_svdd"`` or ``"dagmm"``
    :param kwargs: Hyperparameters for the detector's constructor
    :return: An unfitted detector
    :raise ValueError: For an unknown name, or hyperparameters the detector does not take, lacks or refuses
    """
    detector_class = registered_detector(name, kwargs)
    try:
        return detector_class(**kwargs)
    except (TypeError, ValueError) as error:
        raise ValueError(f"detector {name!r}: {error}") from error


def registered_detector(name: str, kwargs: dict[str, Any]) -> type[BaseDetector]:
    """
    :param name: Registry name
    :param kwargs: Hyperparameters meant for its constructor
    :return: The detector class registered as ``name``
    :raise ValueError: For an unknown name, or a hyperparameter the class does not take
    """
    if name not in DETECTOR_REGISTRY:
        raise ValueError(f"Unknown detector {name!r}: choose a registered one {sorted(DETECTOR_REGISTRY)} or a .pt file")
    detector_class = DETECTOR_REGISTRY[name]
    accepted = inspect.signature(detector_class).parameters
    if not any(parameter.kind is parameter.VAR_KEYWORD for parameter in accepted.values()):
        unknown = sorted(set(kwargs) - set(accepted))
        if unknown:
            raise ValueError(f"Unknown hyperparameters {unknown} of detector {name!r}; it takes {sorted(accepted)}")
    return detector_class


def load_detector(path: str | os.PathLike, device: th.device | str = "auto", input_dim: int | None = None) -> BaseDetector:
    """
    Load a detector written by ``BaseDetector.save()``; only tensors and primitive types are unpickled
    (``weights_only=True``). Every entry of the file is checked, and the tensor shapes that its hyperparameters
    build are compared with its own on the meta device, before any network is allocated.

    :param path: The ``.pt`` file
    :param device: Device to put the detector on ("auto": cuda if available)
    :param input_dim: If given, refuse a detector for another observation + action dimension
    :return: The fitted detector
    """
    path = os.fspath(path)
    checkpoint = read_checkpoint(path)
    detector_class = _registered_class(path, checkpoint)
    check_state_dict_shapes(path, checkpoint["state_dict"], _built_shapes(path, detector_class, checkpoint))
    detector = detector_class(**checkpoint["kwargs"])
    try:
        detector.load_checkpoint(checkpoint, get_device(device))
    except (ValueError, RuntimeError) as error:
        raise DetectorFileError(f"{path}: the saved {checkpoint['class_name']} cannot be restored: {error}") from error
    if input_dim is not None:
        detector.check_input_dim(input_dim, source=f"the model that loads {path}")
    return detector


def _registered_class(path: str, checkpoint: dict[str, Any]) -> type[BaseDetector]:
    """The registered class of a checkpoint's detector."""
    name = checkpoint["detector"]
    if name not in DETECTOR_REGISTRY:
        raise DetectorFileError(
            f"{path} holds a detector {name!r} that is not registered (registered: {sorted(DETECTOR_REGISTRY)})"
        )
    if DETECTOR_REGISTRY[name].__name__ != checkpoint["class_name"]:
        raise DetectorFileError(
            f"{path} holds a {checkpoint['class_name']}, but {name!r} is registered for {DETECTOR_REGISTRY[name].__name__}"
        )
    return DETECTOR_REGISTRY[name]


def _built_shapes(path: str, detector_class: type[BaseDetector], checkpoint: dict[str, Any]) -> dict[str, th.Size]:
    """Shapes of the tensors that a checkpoint's hyperparameters build, on the meta device (nothing is allocated)."""
    try:
        with th.device("meta"):
            detector = detector_class(**checkpoint["kwargs"])
            detector._build_networks(checkpoint["input_dim"], checkpoint["action_dim"])
    except (TypeError, ValueError, RuntimeError, KeyError) as error:
        raise DetectorFileError(
            f"{path}: the saved {checkpoint['class_name']} does not match its hyperparameters: {error}"
        ) from error
    return {key: value.shape for key, value in detector.state_dict().items()}


def _qualified_name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"
