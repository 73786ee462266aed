"""Detector registry: make detectors by name and load saved ones."""

import math
import os
import pickle
import zipfile
from typing import Any

import torch as th
from stable_baselines3.common.utils import get_device

from sb3_rlad.detectors.base import FILE_FORMAT, FORMAT_VERSION, BaseDetector

DETECTOR_REGISTRY: dict[str, type[BaseDetector]] = {}

# Entries of a saved detector and their types
CHECKPOINT_KEYS: dict[str, type | tuple[type, ...]] = {
    "format": str,
    "format_version": int,
    "detector": str,
    "class_name": str,
    "kwargs": dict,
    "input_dim": int,
    "action_dim": int,
    "input_stats": dict,
    "calibration": dict,
    "fit_metadata": dict,
    "state_dict": dict,
}


class DetectorFileError(ValueError):
    """A detector file that cannot be read: corrupt, tampered with, of another format version or another model."""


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
    """
    if name not in DETECTOR_REGISTRY:
        raise ValueError(f"Unknown detector {name!r}, registered: {sorted(DETECTOR_REGISTRY)}")
    return DETECTOR_REGISTRY[name](**kwargs)


def load_detector(path: str | os.PathLike, device: th.device | str = "auto", input_dim: int | None = None) -> BaseDetector:
    """
    Load a detector written by ``BaseDetector.save()``; only tensors and primitive types are unpickled
    (``weights_only=True``).

    :param path: The ``.pt`` file
    :param device: Device to put the detector on ("auto": cuda if available)
    :param input_dim: If given, refuse a detector for another observation + action dimension
    :return: The fitted detector
    """
    checkpoint = _read_checkpoint(os.fspath(path))
    detector_class = DETECTOR_REGISTRY[checkpoint["detector"]]
    try:
        detector = detector_class(**checkpoint["kwargs"])
        detector.load_checkpoint(checkpoint, get_device(device))
    except (TypeError, ValueError, RuntimeError, KeyError) as error:
        raise DetectorFileError(
            f"{path}: the saved {checkpoint['class_name']} does not match its hyperparameters: {error}"
        ) from error
    if input_dim is not None:
        detector.check_input_dim(input_dim, source=f"the model that loads {path}")
    return detector


def _read_checkpoint(path: str) -> dict[str, Any]:
    """Read and validate the dictionary of a detector file, with a clear error for any problem."""
    try:
        checkpoint = th.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except (pickle.UnpicklingError, RuntimeError, EOFError, zipfile.BadZipFile, ValueError, OSError) as error:
        raise DetectorFileError(
            f"{path} is not a readable sb3-rlad detector file (tensors and primitives only): {error}"
        ) from error
    if not isinstance(checkpoint, dict) or checkpoint.get("format") != FILE_FORMAT:
        raise DetectorFileError(f"{path} is not an sb3-rlad detector file (no format tag {FILE_FORMAT!r})")
    if checkpoint.get("format_version") != FORMAT_VERSION:
        raise DetectorFileError(
            f"{path} has detector file format version {checkpoint.get('format_version')!r}; "
            f"this sb3-rlad reads version {FORMAT_VERSION}"
        )
    for key, expected_type in CHECKPOINT_KEYS.items():
        if not isinstance(checkpoint.get(key), expected_type):
            raise DetectorFileError(f"{path}: entry {key!r} is missing or not of type {expected_type}")
    _check_contents(path, checkpoint)
    return checkpoint


def _check_contents(path: str, checkpoint: dict[str, Any]) -> None:
    """Check the registered class, the input statistics and the calibration statistics of a checkpoint."""
    name = checkpoint["detector"]
    if name not in DETECTOR_REGISTRY:
        raise DetectorFileError(
            f"{path} holds a detector {name!r} that is not registered (registered: {sorted(DETECTOR_REGISTRY)})"
        )
    if DETECTOR_REGISTRY[name].__name__ != checkpoint["class_name"]:
        raise DetectorFileError(
            f"{path} holds a {checkpoint['class_name']}, but {name!r} is registered for {DETECTOR_REGISTRY[name].__name__}"
        )
    input_dim = checkpoint["input_dim"]
    if not 0 < checkpoint["action_dim"] < input_dim:
        raise DetectorFileError(
            f"{path}: action dimension {checkpoint['action_dim']} does not fit input dimension {input_dim}"
        )
    for key in ("mean", "std"):
        stat = checkpoint["input_stats"].get(key)
        if not isinstance(stat, th.Tensor) or stat.shape != (input_dim,) or not bool(th.isfinite(stat).all()):
            raise DetectorFileError(f"{path}: input {key} must be a finite tensor of shape ({input_dim},)")
    calibration = checkpoint["calibration"]
    if not all(isinstance(calibration.get(key), float) for key in ("median", "spread")):
        raise DetectorFileError(f"{path}: the calibration statistics lack a float median and spread")
    if not (math.isfinite(calibration["median"]) and math.isfinite(calibration["spread"]) and calibration["spread"] > 0):
        raise DetectorFileError(
            f"{path}: the training scores' median {calibration['median']} and spread {calibration['spread']} must be "
            "finite and the spread positive (fit() never writes others)"
        )


def _qualified_name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"
