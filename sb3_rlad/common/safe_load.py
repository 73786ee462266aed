"""
Loading a model zip without unpickling it.

SB3 stores the objects of a model that JSON cannot hold (spaces, the policy class, schedules) as cloudpickle
bytes, and ``load()`` runs them. An offline algorithm of sb3-rlad also saves a literal description of those
objects (``_literal_objects``, see :func:`literal_objects`); a safe load rebuilds them from it and hands them to
SB3 as ``custom_objects``, so that SB3 never deserializes a pickle. Tensors are read by SB3 with
``torch.load(weights_only=True)`` in both cases, and a zip is checked before SB3 reads it
(:func:`check_model_zip`): sizes within limits, the entries SB3 needs, weights that load weights-only.
"""

import functools
import importlib
import io
import json
import os
import zipfile
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.utils import FloatSchedule, LinearSchedule

from sb3_rlad.common.files import FileContentError, check_zip_size, read_zip_entry

LITERALS_KEY = "_literal_objects"
TRUSTED_ADVICE = "load(..., trusted=True) (on the command line: --trust-files) unpickles it; only for files you trust"
# Run-time state that a loaded model rebuilds on its first learn() when it is missing
RUNTIME_STATE = ("_last_obs", "_last_episode_starts", "_last_original_obs", "ep_info_buffer", "ep_success_buffer")
# Where the classes of a literal policy_kwargs may come from
CLASS_MODULES = ("torch.nn", "torch.optim")
BOX_DTYPES = ("float16", "float32", "float64", "int8", "int16", "int32", "int64", "uint8")
# Limits on a model zip once decompressed, checked before anything is read (a 4 MB zip can inflate to gigabytes):
# its JSON "data" entry, and all its entries together, and the records of its weights' torch files together
MAX_DATA_BYTES = 2**24
MAX_MODEL_BYTES = 2**30
# What SB3's load() fails without (on a KeyError, or on tensors of another shape than the default policy's)
REQUIRED_DATA_KEYS = ("policy_class", "observation_space", "action_space", "policy_kwargs", "verbose")
POLICY_ENTRY = "policy.pth"

SelfAlgorithm = TypeVar("SelfAlgorithm", bound=BaseAlgorithm)


class ModelFileError(FileContentError):
    """A model zip that cannot be loaded: no zip, beyond a size limit, an entry missing or unreadable."""


class UnsafeModelFileError(ModelFileError):
    """A model zip holds an object that can only be loaded by running its pickle."""


class ModelClassError(ValueError):
    """
    A model zip was saved by another algorithm than the one loading it.

    :param message: What is wrong
    :param saved: Class name of the algorithm that saved the zip
    """

    def __init__(self, message: str, saved: str):
        super().__init__(message)
        self.saved = saved


def literal_objects(model: BaseAlgorithm) -> dict[str, Any]:
    """
    :param model: A model about to be saved
    :return: JSON literals of the model's objects that SB3 pickles, from which :func:`safe_custom_objects` rebuilds them
    """
    literals: dict[str, Any] = {"algorithm": type(model).__name__, "policy_class": _qualified_name(model.policy_class)}
    for key in ("observation_space", "action_space"):
        space = getattr(model, key)
        if isinstance(space, spaces.Box):
            literals[key] = {"low": space.low.tolist(), "high": space.high.tolist(), "dtype": str(space.dtype)}
    action_noise = getattr(model, "action_noise", None)
    if isinstance(action_noise, NormalActionNoise):
        literals["action_noise"] = {"mean": action_noise._mu.tolist(), "sigma": action_noise._sigma.tolist()}
    if isinstance(model.learning_rate, LinearSchedule):
        schedule = model.learning_rate
        literals["learning_rate"] = {"linear": [schedule.start, schedule.end, schedule.end_fraction]}
    train_freq = getattr(model, "train_freq", None)
    if isinstance(train_freq, TrainFreq):
        literals["train_freq"] = [train_freq.frequency, train_freq.unit.value]
    for key, value in vars(model).items():
        if key not in RUNTIME_STATE and isinstance(value, np.generic | np.ndarray) and value.dtype.kind in "biuf":
            literals[key] = {"array": value.tolist(), "dtype": str(value.dtype)}
    policy_kwargs = _literal_policy_kwargs(model.policy_kwargs)
    if policy_kwargs is not None:
        literals["policy_kwargs"] = policy_kwargs
    return literals


def load_pickled(cls: type[SelfAlgorithm], path: str | Path, device: str, trusted: bool) -> SelfAlgorithm:
    """
    Load a zip with SB3's own ``load()``, which unpickles it: only when the caller says the file is trusted.

    :param cls: The SB3 algorithm class
    :param path: The model's zip
    :param device: Torch device
    :param trusted: Must be True
    :return: The model
    :raise UnsafeModelFileError: When ``trusted`` is False
    """
    if not trusted:
        raise UnsafeModelFileError(
            f"{path} would be loaded by Stable-Baselines3's {cls.__name__}.load(), which unpickles the file (runs code "
            f"stored in it): {TRUSTED_ADVICE}"
        )
    return cls.load(path, device=device)


def check_model_zip(path: Any) -> None:
    """
    Refuse a zip that SB3's ``load()`` would fail on with a traceback, or that would fill the memory: entries
    beyond :data:`MAX_DATA_BYTES` (``data``) and :data:`MAX_MODEL_BYTES` (all, and the weights' records) once
    decompressed, no key of :data:`REQUIRED_DATA_KEYS` or no ``policy.pth``, weights that are no weights-only torch
    file.

    :param path: The zip: a path (``.zip`` may be left out, as in SB3) or a binary file object
    :raise ModelFileError: Naming the entry at fault
    """
    name, data = _read_data(path)
    missing = [key for key in REQUIRED_DATA_KEYS if key not in data]
    if missing:
        raise ModelFileError(f"{name}: its 'data' entry lacks {', '.join(missing)}, which loading needs")
    with _open_zip(path) as (name, archive):
        weights = [entry for entry in archive.namelist() if entry.endswith(".pth")]
        if POLICY_ENTRY not in weights:
            raise ModelFileError(f"{name} has no {POLICY_ENTRY!r} entry (the policy's weights)")
        records = sum(_check_weights(read_zip_entry(archive, entry, MAX_MODEL_BYTES, name), f"{name}: entry {entry!r}")
                      for entry in weights)  # fmt: skip
    if records > MAX_MODEL_BYTES:
        raise ModelFileError(f"{name}: its weights declare {records:,} bytes once decompressed, more than {MAX_MODEL_BYTES:,}")


def check_saved_algorithm(algorithm: type[BaseAlgorithm], path: Any) -> None:
    """
    Refuse a zip that another algorithm saved (SB3 would load an SAC zip into an RLAD class, its missing settings
    taking their defaults). Zips without the record (SB3's own, older sb3-rlad versions) are not checked.

    :param algorithm: The class loading the zip
    :param path: The zip: a path (``.zip`` may be left out, as in SB3) or a binary file object
    :raise ModelClassError: When the zip records another algorithm
    """
    name, data = _read_data(path)
    literals = data.get(LITERALS_KEY)
    saved = literals.get("algorithm") if isinstance(literals, dict) else None
    if saved is not None and saved != algorithm.__name__:
        raise ModelClassError(f"{name} was saved by {saved}, not by {algorithm.__name__}: load it with {saved}.load()", saved)


def safe_custom_objects(algorithm: type[BaseAlgorithm], path: Any) -> dict[str, Any]:
    """
    Rebuild, without unpickling, every object a model zip stores as a pickle.

    :param algorithm: The class loading the zip (its ``policy_aliases`` name the policy classes it accepts)
    :param path: The zip: a path (``.zip`` may be left out, as in SB3) or a binary file object
    :return: ``custom_objects`` for SB3's ``load()`` covering every pickled entry
    :raise UnsafeModelFileError: When an entry cannot be rebuilt from literals
    """
    name, data = _read_data(path)
    pickled = [key for key, value in data.items() if isinstance(value, dict) and ":serialized:" in value]
    if pickled and not isinstance(data.get(LITERALS_KEY), dict):
        raise UnsafeModelFileError(
            f"{name} holds pickled objects ({', '.join(pickled)}) and no literal description of them (it was not "
            f"saved by sb3-rlad, or by an older version): {TRUSTED_ADVICE}"
        )
    literals: dict[str, Any] = data.get(LITERALS_KEY) or {}
    rebuilders: dict[str, Callable[[], Any]] = {
        "observation_space": lambda: _box(name, literals, "observation_space"),
        "action_space": lambda: _box(name, literals, "action_space"),
        "policy_class": lambda: _policy_class(name, algorithm, literals),
        "learning_rate": lambda: _learning_rate(name, data, literals),
        "lr_schedule": lambda: FloatSchedule(_learning_rate(name, data, literals)),
        "train_freq": lambda: _train_freq(name, literals),
        "action_noise": lambda: _action_noise(name, literals),
        "policy_kwargs": lambda: _policy_kwargs(name, literals),
        "replay_buffer_class": lambda: None,  # the algorithm's own default (offline algorithms hold no SB3 buffer)
        **{key: (lambda: None) for key in RUNTIME_STATE},
    }
    for key, literal in literals.items():
        if key not in rebuilders and isinstance(literal, dict) and "array" in literal:
            rebuilders[key] = functools.partial(_array, name, key, literal)
    objects = {}
    for key in pickled:
        if key not in rebuilders:
            raise UnsafeModelFileError(
                f"{name} holds {key!r} as a pickled object, which a safe load cannot rebuild: {TRUSTED_ADVICE}"
            )
        objects[key] = rebuilders[key]()
    return objects


def _read_data(path: Any) -> tuple[str, dict[str, Any]]:
    """:return: A name for messages, and the zip's ``data`` entry as JSON"""
    with _open_zip(path) as (name, archive):
        try:
            data = json.loads(read_zip_entry(archive, "data", MAX_DATA_BYTES, name))
        except (KeyError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise UnsafeModelFileError(
                f"{name} is not a model zip saved by SB3 (no readable 'data' entry): {error}"
            ) from error
    if not isinstance(data, dict):
        raise UnsafeModelFileError(f"{name}: the 'data' entry is not a JSON object")
    return name, data


@contextmanager
def _open_zip(path: Any) -> Iterator[tuple[str, zipfile.ZipFile]]:
    """
    :param path: A path (``.zip`` may be left out, as in SB3) or a binary file object, rewound afterwards
    :return: A name for messages, and the open zip, its entries' declared sizes checked
    """
    if isinstance(path, str | os.PathLike):
        path = Path(path)
        if not path.exists() and path.with_name(path.name + ".zip").exists():
            path = path.with_name(path.name + ".zip")
        name = str(path)
    else:
        name = getattr(path, "name", type(path).__name__)
    try:
        with zipfile.ZipFile(path) as archive:
            check_zip_size(archive, MAX_MODEL_BYTES, name)
            yield name, archive
    except (FileNotFoundError, ModelFileError):
        raise
    except FileContentError as error:
        raise ModelFileError(str(error)) from error
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, NotImplementedError, RuntimeError) as error:
        raise UnsafeModelFileError(f"{name} is not a model zip saved by SB3 (not a readable zip): {error}") from error
    finally:
        if isinstance(path, io.IOBase):
            path.seek(0)


def _check_weights(content: bytes, label: str) -> int:
    """:return: The bytes a torch file's records hold once decompressed, after loading it weights-only"""
    stream = io.BytesIO(content)
    try:
        size = _records_size(stream, label) if zipfile.is_zipfile(stream) else len(content)
        th.load(io.BytesIO(content), map_location="cpu", weights_only=True)
    except ModelFileError:
        raise
    # Foreign bytes make the unpickler fail in many ways (BadZipFile, UnpicklingError, RuntimeError, EOFError, ...)
    except Exception as error:
        raise ModelFileError(
            f"{label} is not a torch file of tensors and primitive types (what torch.load(weights_only=True) reads): "
            f"reading it raised {type(error).__name__}"
        ) from error
    return size


def _records_size(stream: io.BytesIO, label: str) -> int:
    """:return: The bytes the records of a torch file (a zip) declare, refused beyond :data:`MAX_MODEL_BYTES`"""
    with zipfile.ZipFile(stream) as records:
        declared = sum(info.file_size for info in records.infolist())
    if declared > MAX_MODEL_BYTES:
        raise ModelFileError(
            f"{label}: its records declare {declared:,} bytes once decompressed, more than {MAX_MODEL_BYTES:,}"
        )
    return declared


def _literal(name: str, literals: dict[str, Any], key: str) -> Any:
    if key not in literals:
        raise UnsafeModelFileError(f"{name} has no literal description of its {key!r}: {TRUSTED_ADVICE}")
    return literals[key]


def _box(name: str, literals: dict[str, Any], key: str) -> spaces.Box:
    literal = _literal(name, literals, key)
    if not (isinstance(literal, dict) and literal.get("dtype") in BOX_DTYPES):
        raise UnsafeModelFileError(f"{name}: {key} is not a literal Box (low, high, dtype in {BOX_DTYPES})")
    try:
        low, high = np.asarray(literal["low"], dtype=np.float64), np.asarray(literal["high"], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as error:
        raise UnsafeModelFileError(f"{name}: the bounds of {key} are not arrays of numbers ({error})") from error
    if low.shape != high.shape or low.ndim == 0 or np.isnan(low).any() or np.isnan(high).any() or (low > high).any():
        raise UnsafeModelFileError(f"{name}: {key} has bounds of shapes {low.shape} and {high.shape} or low > high or NaN")
    dtype = np.dtype(literal["dtype"])
    if dtype.kind in "iu" and not (np.isfinite(low).all() and np.isfinite(high).all()):
        raise UnsafeModelFileError(f"{name}: {key} is an integer Box with infinite bounds")
    return spaces.Box(low.astype(dtype), high.astype(dtype), dtype=dtype)


def _array(name: str, key: str, literal: dict[str, Any]) -> np.ndarray | np.generic:
    """:return: A numpy scalar or array of numbers, as :func:`literal_objects` wrote it"""
    if literal.get("dtype") not in (*BOX_DTYPES, "bool"):
        raise UnsafeModelFileError(f"{name}: {key} has dtype {literal.get('dtype')!r}, not one of {BOX_DTYPES}")
    try:
        array = np.asarray(literal["array"], dtype=literal["dtype"])
    except (TypeError, ValueError) as error:
        raise UnsafeModelFileError(f"{name}: {key} is not an array of numbers ({error})") from error
    return array[()] if array.ndim == 0 else array


def _policy_class(name: str, algorithm: type[BaseAlgorithm], literals: dict[str, Any]) -> type:
    qualified = _literal(name, literals, "policy_class")
    known = {_qualified_name(policy): policy for policy in algorithm.policy_aliases.values()}
    if qualified not in known:
        raise UnsafeModelFileError(
            f"{name} names policy class {qualified!r}, which is none of {algorithm.__name__}'s ({sorted(known)}): "
            f"{TRUSTED_ADVICE}"
        )
    return known[qualified]


def _learning_rate(name: str, data: dict[str, Any], literals: dict[str, Any]) -> float | LinearSchedule:
    """:return: The model's ``learning_rate``: a constant, or a linear schedule described in the literals"""
    learning_rate = data.get("learning_rate")
    if isinstance(learning_rate, int | float) and not isinstance(learning_rate, bool):
        return float(learning_rate)
    literal = literals.get("learning_rate")
    linear = literal.get("linear") if isinstance(literal, dict) else None
    if not (
        isinstance(linear, list)
        and len(linear) == 3
        and all(isinstance(value, int | float) and not isinstance(value, bool) for value in linear)
        and np.isfinite(linear).all()
    ):
        raise UnsafeModelFileError(
            f"{name} holds a learning-rate schedule that is neither a constant nor a literal linear one "
            f"(start, end, end_fraction): {TRUSTED_ADVICE}"
        )
    return LinearSchedule(*map(float, linear))


def _action_noise(name: str, literals: dict[str, Any]) -> NormalActionNoise:
    literal = _literal(name, literals, "action_noise")
    try:
        mean, sigma = np.asarray(literal["mean"], dtype=np.float64), np.asarray(literal["sigma"], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as error:
        raise UnsafeModelFileError(f"{name}: action_noise is not a literal Gaussian noise (mean, sigma)") from error
    if mean.shape != sigma.shape or not (np.isfinite(mean).all() and np.isfinite(sigma).all() and (sigma >= 0).all()):
        raise UnsafeModelFileError(f"{name}: action_noise has mean {mean.tolist()} and sigma {sigma.tolist()}")
    return NormalActionNoise(mean, sigma)


def _train_freq(name: str, literals: dict[str, Any]) -> TrainFreq:
    literal = _literal(name, literals, "train_freq")
    try:
        frequency, unit = literal
        assert isinstance(frequency, int) and frequency > 0
        return TrainFreq(frequency, TrainFrequencyUnit(unit))
    except (AssertionError, TypeError, ValueError) as error:
        raise UnsafeModelFileError(f"{name}: train_freq {literal!r} is not [positive int, 'step' | 'episode']") from error


def _literal_policy_kwargs(policy_kwargs: dict[str, Any]) -> dict[str, Any] | None:
    """:return: ``policy_kwargs`` with its classes written ``{"class": "torch.nn....ReLU"}``, None if it holds other objects"""
    literal = {}
    for key, value in policy_kwargs.items():
        if isinstance(value, type) and _in_class_modules(value.__module__):
            literal[key] = {"class": _qualified_name(value)}
        elif _is_json(value):
            literal[key] = value
        else:
            return None
    return literal


def _policy_kwargs(name: str, literals: dict[str, Any]) -> dict[str, Any]:
    literal = _literal(name, literals, "policy_kwargs")
    policy_kwargs = {}
    for key, value in literal.items():
        if isinstance(value, dict) and set(value) == {"class"}:
            module, _, class_name = str(value["class"]).rpartition(".")
            if not _in_class_modules(module):
                raise UnsafeModelFileError(
                    f"{name}: policy_kwargs[{key!r}] names {value['class']!r}; a safe load only imports classes of "
                    f"{', '.join(CLASS_MODULES)}: {TRUSTED_ADVICE}"
                )
            value = getattr(importlib.import_module(module), class_name, None)
            if not isinstance(value, type):
                raise UnsafeModelFileError(f"{name}: policy_kwargs[{key!r}] names no class of {module}")
        policy_kwargs[key] = value
    return policy_kwargs


def _in_class_modules(module: str) -> bool:
    return any(module == allowed or module.startswith(f"{allowed}.") for allowed in CLASS_MODULES)


def _is_json(value: Any) -> bool:
    try:
        json.dumps(value)
    except (TypeError, ValueError):
        return False
    return True


def _qualified_name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"
