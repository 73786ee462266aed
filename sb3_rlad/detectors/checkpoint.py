"""
The detector file: what ``BaseDetector.save()`` writes, and the checks a file passes before ``load_detector()``
builds anything from it (files may come from strangers).
"""

import math
from typing import Any

import torch as th

FILE_FORMAT = "sb3_rlad.detector"
# Version 2 added the action dimension (the observation/action split of the inputs), version 3 the name of the
# dataset the detector was fitted on
FORMAT_VERSION = 3
READABLE_FORMAT_VERSIONS = (2, 3)

# Entries of a saved detector and their types
CHECKPOINT_KEYS: dict[str, type | tuple[type, ...]] = {
    "format": str,
    "format_version": int,
    "detector": str,
    "class_name": str,
    "kwargs": dict,
    "input_dim": int,
    "action_dim": int,
    "dataset_name": (str, type(None)),
    "input_stats": dict,
    "calibration": dict,
    "fit_metadata": dict,
    "state_dict": dict,
}
# Types of a constructor argument in a file, alone or in a tuple or list
LITERAL_TYPES = (bool, int, float, str, type(None))


class DetectorFileError(ValueError):
    """A detector file that cannot be read: corrupt, tampered with, of another format version or another model."""


def read_checkpoint(path: str) -> dict[str, Any]:
    """
    Read a detector file and check each of its entries; a file of an earlier format version comes back in the
    current layout.

    :param path: The ``.pt`` file
    :return: The checkpoint dictionary that ``BaseDetector.load_checkpoint()`` takes
    :raises FileNotFoundError: When there is no such file
    :raises DetectorFileError: For anything else that is not a valid detector file, naming the entry at fault
    """
    checkpoint = _load(path)
    if not isinstance(checkpoint, dict) or checkpoint.get("format") != FILE_FORMAT:
        raise DetectorFileError(f"{path} is not an sb3-rlad detector file (no format tag {FILE_FORMAT!r})")
    version = checkpoint.get("format_version")
    if version not in READABLE_FORMAT_VERSIONS:
        raise DetectorFileError(
            f"{path} has detector file format version {version!r}; "
            f"this sb3-rlad reads versions {', '.join(map(str, READABLE_FORMAT_VERSIONS))}"
        )
    if version == 2:
        checkpoint = {**checkpoint, "dataset_name": None}
    for key, expected_type in CHECKPOINT_KEYS.items():
        if not isinstance(checkpoint.get(key), expected_type):
            raise DetectorFileError(f"{path}: entry {key!r} is missing or not of type {expected_type}")
    _check_input_stats(path, checkpoint["input_stats"], checkpoint["input_dim"], checkpoint["action_dim"])
    _check_calibration(path, checkpoint["calibration"])
    _check_kwargs(path, checkpoint["kwargs"])
    _check_state_dict_values(path, checkpoint["state_dict"])
    return checkpoint


def check_state_dict_shapes(path: str, state_dict: dict[str, th.Tensor], expected: dict[str, th.Size]) -> None:
    """
    Refuse a state dict whose tensors differ, in name or shape, from those that the file's hyperparameters build.

    :param path: The file, for the error message
    :param state_dict: The file's state dict
    :param expected: Shape of each tensor that the file's hyperparameters build
    """
    missing = sorted(expected.keys() - state_dict.keys())
    if missing:
        raise DetectorFileError(f"{path}: the state_dict lacks tensor {missing[0]!r}, which the saved hyperparameters build")
    unexpected = sorted(state_dict.keys() - expected.keys())
    if unexpected:
        raise DetectorFileError(
            f"{path}: the state_dict holds tensor {unexpected[0]!r}, which the saved hyperparameters do not build"
        )
    for key, shape in expected.items():
        if state_dict[key].shape != shape:
            raise DetectorFileError(
                f"{path}: state_dict tensor {key!r} of shape {tuple(state_dict[key].shape)} does not match the shape "
                f"{tuple(shape)} that the saved hyperparameters build"
            )


def _load(path: str) -> Any:
    """``torch.load(weights_only=True)``: only tensors and primitive types are unpickled."""
    try:
        return th.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except OSError as error:
        raise DetectorFileError(f"{path} is not a readable sb3-rlad detector file: {error.strerror}") from error
    # Foreign bytes make the unpickler fail in many ways (KeyError, EOFError, UnpicklingError, RuntimeError, ...)
    except Exception as error:
        raise DetectorFileError(
            f"{path} is not a readable sb3-rlad detector file (a torch.save() file of tensors and primitive types only): "
            f"reading it raised {type(error).__name__}"
        ) from error


def _check_input_stats(path: str, input_stats: dict[str, Any], input_dim: int, action_dim: int) -> None:
    """The observation/action split and the standardization: finite means and positive stds, one per feature."""
    if not 0 < action_dim < input_dim:
        raise DetectorFileError(f"{path}: action dimension {action_dim} does not fit input dimension {input_dim}")
    for key in ("mean", "std"):
        stat = input_stats.get(key)
        if not (
            isinstance(stat, th.Tensor) and stat.shape == (input_dim,) and _is_stored(stat) and bool(th.isfinite(stat).all())
        ):
            raise DetectorFileError(f"{path}: input {key} must be a finite tensor of shape ({input_dim},)")
    std = input_stats["std"]
    if not bool((std > 0).all()):
        feature = int(th.argmin(std))
        raise DetectorFileError(
            f"{path}: input std must be positive, but feature {feature} has std {float(std[feature])!r} "
            "(fit() never writes such a std)"
        )


def _check_calibration(path: str, calibration: dict[str, Any]) -> None:
    """The statistics of the training scores: finite numbers, with a positive spread."""
    if not all(isinstance(calibration.get(key), float) for key in ("median", "spread")):
        raise DetectorFileError(f"{path}: the calibration statistics lack a float median and spread")
    if not (math.isfinite(calibration["median"]) and math.isfinite(calibration["spread"]) and calibration["spread"] > 0):
        raise DetectorFileError(
            f"{path}: the training scores' median {calibration['median']} and spread {calibration['spread']} must be "
            "finite and the spread positive (fit() never writes others)"
        )
    for key, value in calibration.items():
        if not (isinstance(value, float) and math.isfinite(value)):
            raise DetectorFileError(f"{path}: calibration statistic {key!r} is {value!r}, not a finite float")


def _check_kwargs(path: str, kwargs: dict[str, Any]) -> None:
    """Constructor arguments are literals: a tensor or a container of other types is no hyperparameter."""
    for name, value in kwargs.items():
        items = value if isinstance(value, tuple | list) else [value]
        others = [item for item in items if not isinstance(item, LITERAL_TYPES)]
        if others:
            raise DetectorFileError(
                f"{path}: hyperparameter {name!r} holds a {type(others[0]).__name__}, not a literal "
                "(None, bool, int, float, str, or a tuple or list of them)"
            )


def _check_state_dict_values(path: str, state_dict: dict[Any, Any]) -> None:
    """Every entry of the state dict is a finite tensor."""
    for key, value in state_dict.items():
        if not isinstance(value, th.Tensor):
            raise DetectorFileError(f"{path}: state_dict entry {key!r} is a {type(value).__name__}, not a tensor")
        if not _is_stored(value):
            raise DetectorFileError(
                f"{path}: state_dict tensor {key!r} of shape {tuple(value.shape)} is not a dense CPU tensor whose values "
                "the file holds"
            )
        if not bool(th.isfinite(value).all()):
            raise DetectorFileError(f"{path}: state_dict tensor {key!r} holds NaN or infinite values")


def _is_stored(tensor: th.Tensor) -> bool:
    """
    Whether the file holds every value of a tensor. A broadcast view (stride 0), a sparse or a meta tensor can
    declare a shape far larger than its file: checking its values, or building a network of its shape, would
    allocate that much memory.
    """
    return (
        tensor.layout == th.strided
        and tensor.device.type == "cpu"
        and tensor.untyped_storage().nbytes() >= tensor.numel() * tensor.element_size()
    )
