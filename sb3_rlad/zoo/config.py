"""
Hyperparameter files (``zoo_configs/<algo>.yml``) and their ``-params key:value`` overrides.

An entry holds the algorithm's constructor arguments plus ``n_timesteps`` (gradient steps), ``dataset``
(Minari id(s) to load when they differ from the entry's key), ``dataset_kwargs`` (the transforms of
``OfflineReplayBuffer.from_minari``), ``finetune_steps`` (environment steps of online fine-tuning after the
offline phase, 0 by default) and ``finetune_kwargs`` (the arguments of ``finetune()``; part of a run's
hyperparameters only when it fine-tunes). String values such as rl-zoo's ``"dict(net_arch=[256, 256])"`` are
parsed from Python literal syntax without ``eval``: literals, ``dict(key=literal, ...)`` and dotted
names (``nn.ReLU``, kept as strings until the model is built) only. ``learning_rate`` also takes rl-zoo's
``"lin_<initial value>"``: that value decayed linearly to 0 over the run.
"""

import copy
import difflib
import inspect
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from stable_baselines3.common.utils import LinearSchedule
from torch import nn

from sb3_rlad.common.files import write_text
from sb3_rlad.common.offline import ONLINE_ONLY_KWARGS
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.common.overrides import ConfigError, parse_value
from sb3_rlad.common.validation import is_finite_number, is_whole_number, mlp_parameters
from sb3_rlad.zoo.algos import ALGOS

# The source tree's zoo_configs/, or where a wheel installs it (setup.cfg's data_files)
_SOURCE_CONFIGS = Path(__file__).resolve().parents[2] / "zoo_configs"
ZOO_CONFIGS = _SOURCE_CONFIGS if _SOURCE_CONFIGS.is_dir() else Path(sys.prefix) / "share" / "sb3-rlad" / "zoo_configs"
# libyaml's safe loader where PyYAML was built with it (several times faster on a grid's run folders), else PyYAML's
SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
# Keys of an entry that are not constructor arguments
RUN_KEYS = ("n_timesteps", "dataset", "dataset_kwargs", "finetune_steps", "finetune_kwargs")
# Arguments of finetune() that a run's loop sets itself
FINETUNE_CLI_KEYS = ("total_timesteps", "env", "callback", "log_interval", "tb_log_name", "progress_bar")
# Constructor arguments the command line sets (seed is part of the saved config)
CLI_KEYS = ("env", "seed", "verbose", "device", "tensorboard_log", "_init_setup_model")
DATASET_KWARGS = ("normalize_observations", "obs_epsilon", "reward_scale", "reward_bias")
# Host arguments that only act on collecting experience (the buffer, exploration, rollout statistics)
INTERACTION_KEYS = (
    *ONLINE_ONLY_KWARGS,
    "action_noise",
    "replay_buffer_kwargs",
    "optimize_memory_usage",
    "n_steps",
    "sde_sample_freq",
    "use_sde_at_warmup",
    "stats_window_size",
)
# rl-zoo's schedule string of a learning rate: its initial value, decayed linearly to 0 over the run
LINEAR_SCHEDULE_PREFIX = "lin_"
# The most gradient steps a run may ask for (-n or n_timesteps): more is a typo, not a run that ends
MAX_GRADIENT_STEPS = 10**9
# The most weights and biases one network of policy_kwargs' net_arch may hold, counted before it is allocated
MAX_NETWORK_PARAMETERS = 10**8
ACTIVATIONS = ("ReLU", "Tanh", "ELU", "LeakyReLU", "SiLU", "GELU", "Mish", "Sigmoid", "Softplus")
_TORCH_PREFIXES = ("nn.", "th.nn.", "torch.nn.")


def hyperparameter_defaults(algo_class: type) -> dict[str, Any]:
    """
    The constructor arguments of an algorithm with their defaults (``inspect.Parameter.empty`` when required).

    Walks the MRO from the class to the first ``__init__`` without ``**kwargs`` (the host algorithm),
    so the mixins' arguments (``detector``, ``dataset``) and the host's are both included.

    :param algo_class: An algorithm class
    :return: Argument name -> default, without the arguments the command line sets or that need interaction
    """
    defaults: dict[str, Any] = {}
    for klass in algo_class.__mro__:
        if "__init__" not in vars(klass):
            continue
        parameters = list(inspect.signature(vars(klass)["__init__"]).parameters.values())[1:]
        for parameter in parameters:
            if parameter.kind not in (parameter.VAR_POSITIONAL, parameter.VAR_KEYWORD):
                defaults.setdefault(parameter.name, parameter.default)
        if all(parameter.kind != parameter.VAR_KEYWORD for parameter in parameters):
            break
    excluded = {*CLI_KEYS, *INTERACTION_KEYS, "dataset"}
    return {name: default for name, default in defaults.items() if name not in excluded}


def _check_keys(algo: str, entry: dict[str, Any], defaults: dict[str, Any]) -> None:
    known = [*defaults, *RUN_KEYS]
    for key in entry:
        if key in INTERACTION_KEYS:
            raise ConfigError(f"Hyperparameter {key!r} of {algo} needs environment interaction: offline training has none")
        if key in CLI_KEYS:
            raise ConfigError(f"Hyperparameter {key!r} of {algo} is set on the command line (--{key.replace('_', '-')})")
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            if key in DATASET_KWARGS:  # a transform, given as a hyperparameter
                hint = f" It transforms the dataset: set it in dataset_kwargs (dict({key}=...))."
            raise ConfigError(f"Unknown hyperparameter {key!r} for {algo} ({ALGOS[algo].__name__}).{hint}")
    unknown_transforms = set(entry.get("dataset_kwargs") or {}) - set(DATASET_KWARGS)
    if unknown_transforms:
        raise ConfigError(f"Unknown dataset_kwargs {sorted(unknown_transforms)} for {algo}; allowed: {list(DATASET_KWARGS)}")
    reward_scale = (entry.get("dataset_kwargs") or {}).get("reward_scale")
    if is_finite_number(reward_scale) and reward_scale == 0:
        raise ConfigError(f"dataset_kwargs reward_scale of {algo} must not be 0, which makes every reward the same, got 0")


def linear_schedule(value: str) -> LinearSchedule | None:
    """
    :param value: A learning rate given as a string
    :return: rl-zoo's ``"lin_<initial value>"`` as a schedule from that value to 0 over the run; None for any other
        string or an initial value that is not a positive finite number
    """
    if not value.startswith(LINEAR_SCHEDULE_PREFIX):
        return None
    try:
        initial = float(value.removeprefix(LINEAR_SCHEDULE_PREFIX))
    except ValueError:
        return None
    return LinearSchedule(initial, 0.0, 1.0) if 0 < initial < float("inf") else None


def check_learning_rates(algo: str, entry: dict[str, Any]) -> None:
    """
    :param algo: A name of :data:`ALGOS`
    :param entry: Hyperparameters
    :raise ConfigError: For a learning rate that is not a number > 0 (0 leaves the networks as they are), or a
        string other than ``learning_rate``'s ``"lin_<positive number>"``
    """
    for key, value in entry.items():
        if not key.endswith("learning_rate") or (is_finite_number(value) and value > 0):
            continue
        if not isinstance(value, str):
            raise ConfigError(f"Hyperparameter {key!r} of {algo} must be a number > 0, got {value!r}")
        if key != "learning_rate":
            raise ConfigError(
                f"Hyperparameter {key!r} of {algo} must be a number, got {value!r} "
                f"(only learning_rate takes rl-zoo's '{LINEAR_SCHEDULE_PREFIX}<initial value>' schedule)"
            )
        if linear_schedule(value) is None:
            raise ConfigError(
                f"Hyperparameter 'learning_rate' of {algo} must be a number or rl-zoo's linear schedule "
                f"'{LINEAR_SCHEDULE_PREFIX}<positive initial value>' (e.g. lin_3e-4), got {value!r}"
            )


def _parse_mappings(algo: str, entry: dict[str, Any]) -> dict[str, Any]:
    """:return: The entry with rl-zoo's ``"dict(...)"`` strings of the ``*_kwargs`` keys parsed"""
    parsed = dict(entry)
    for key, value in entry.items():
        if not key.endswith("_kwargs") or value is None:
            continue
        if isinstance(value, str):
            value = parse_value(value)
        if not isinstance(value, dict):
            raise ConfigError(
                f"Hyperparameter {key!r} of {algo} must be a mapping or a 'dict(...)' string, got {entry[key]!r}"
            )
        parsed[key] = value
    return parsed


def read_entry(algo: str, env_key: str, conf_file: str | Path | None = None) -> dict[str, Any]:
    """
    :param algo: A name of :data:`ALGOS`
    :param env_key: The dataset id naming the entry (``"mini-d4rl/hopper/medium-v0"``)
    :param conf_file: YAML file of entries; default: ``zoo_configs/<algo>.yml``
    :return: The entry for ``env_key``, else the ``default`` entry
    """
    path = Path(conf_file) if conf_file is not None else ZOO_CONFIGS / f"{algo}.yml"
    if not path.is_file():
        raise ConfigError(f"Hyperparameter file {path} not found")
    entries = load_yaml(path) or {}
    if not isinstance(entries, dict):
        raise ConfigError(f"{path} must map dataset ids (and 'default') to hyperparameters")
    entry = entries.get(env_key, entries.get("default"))
    if entry is None:
        raise ConfigError(f"Hyperparameters not found for {algo} on {env_key} in {path}, and it has no 'default' entry")
    return dict(entry)


def resolve_hyperparams(
    algo: str, env_key: str, conf_file: str | Path | None = None, overrides: dict[str, Any] | None = None
) -> dict[str, Any]:
    """
    The fully resolved hyperparameters of a run: the file's entry, then ``overrides``, then the
    algorithm's defaults for everything not given, with keys sorted (what ``config.yml`` holds).

    :param algo: A name of :data:`ALGOS`
    :param env_key: The dataset id naming the entry
    :param conf_file: YAML file of entries; default: ``zoo_configs/<algo>.yml``
    :param overrides: Values that replace the entry's (``-params``)
    :return: The hyperparameters
    """
    if algo not in ALGOS:
        raise ConfigError(f"Unknown algorithm {algo!r}; registered: {sorted(ALGOS)}")
    entry = {**read_entry(algo, env_key, conf_file), **(overrides or {})}
    defaults = hyperparameter_defaults(ALGOS[algo])
    _check_keys(algo, entry, defaults)
    entry = _parse_mappings(algo, entry)
    check_learning_rates(algo, entry)
    missing = [name for name, default in defaults.items() if default is inspect.Parameter.empty and name not in entry]
    if missing:
        raise ConfigError(f"Hyperparameters {missing} of {algo} are required")
    if "n_timesteps" not in entry:
        raise ConfigError(f"Hyperparameter 'n_timesteps' of {algo} on {env_key} is required")
    entry["n_timesteps"] = int(entry["n_timesteps"])
    if entry["n_timesteps"] <= 0:
        raise ConfigError(
            f"'n_timesteps' of {algo} on {env_key} must be a positive number of gradient steps, got {entry['n_timesteps']}"
        )
    check_gradient_steps(f"'n_timesteps' of {algo} on {env_key}", entry["n_timesteps"])
    entry.setdefault("dataset", env_key)
    entry.setdefault("dataset_kwargs", {})
    _resolve_finetuning(algo, entry)
    resolved = {**defaults, **entry}
    return dict(sorted(resolved.items()))


def check_gradient_steps(name: str, steps: float) -> None:
    """
    :param name: What gave the number, for the error message
    :param steps: A number of gradient steps
    :raise ConfigError: When it exceeds :data:`MAX_GRADIENT_STEPS`
    """
    if steps > MAX_GRADIENT_STEPS:
        asked = f"{steps:,}" if isinstance(steps, int) else f"{steps:g}"
        raise ConfigError(
            f"{name} asks for {asked} gradient steps, more than the limit of {MAX_GRADIENT_STEPS:,} (MAX_GRADIENT_STEPS)"
        )


def _resolve_finetuning(algo: str, entry: dict[str, Any]) -> None:
    """Check the fine-tuning keys of ``entry`` in place; without fine-tuning they are dropped (not part of the run)."""
    steps = entry.get("finetune_steps", 0)
    if not (isinstance(steps, int) and steps >= 0):
        raise ConfigError(f"'finetune_steps' of {algo} must be a whole number of environment steps >= 0, got {steps!r}")
    if steps == 0:
        entry.pop("finetune_steps", None)
        entry.pop("finetune_kwargs", None)
        return
    algo_class = ALGOS[algo]
    if algo_class.finetune_blocker is not None:
        raise ConfigError(f"{algo} cannot be fine-tuned online: {algo_class.finetune_blocker}")
    accepted = _finetune_arguments(algo_class)
    kwargs = entry.setdefault("finetune_kwargs", {})
    unknown = sorted(set(kwargs) - set(accepted))
    if unknown:
        raise ConfigError(f"Unknown finetune_kwargs {unknown} for {algo}; allowed: {accepted}")
    try:  # a value finetune() would refuse must not wait for the end of the offline phase
        algo_class.check_finetune_arguments(steps, **kwargs)
    except ValueError as error:
        raise ConfigError(f"finetune_kwargs of {algo}: {error}") from error


def _finetune_arguments(algo_class: type) -> list[str]:
    """:return: The keyword arguments of ``algo_class.finetune()`` a config may set"""
    names: list[str] = []
    for klass in algo_class.__mro__:
        if "finetune" in vars(klass):
            parameters = inspect.signature(vars(klass)["finetune"]).parameters.values()
            names += [p.name for p in parameters if p.kind == p.KEYWORD_ONLY and p.name not in (*FINETUNE_CLI_KEYS, *names)]
    return names


def _activation(name: str) -> type[nn.Module]:
    short = next((name.removeprefix(prefix) for prefix in _TORCH_PREFIXES if name.startswith(prefix)), name)
    if short not in ACTIVATIONS:
        raise ConfigError(f"activation_fn {name!r} is not one of nn.{', nn.'.join(ACTIVATIONS)}")
    return getattr(nn, short)


def model_kwargs(hyperparams: dict[str, Any]) -> dict[str, Any]:
    """
    :param hyperparams: Resolved hyperparameters (:func:`resolve_hyperparams`)
    :return: The constructor arguments: without the run keys, ``activation_fn`` names turned into classes and a
        ``"lin_<initial value>"`` learning rate into its schedule
    """
    # A deep copy: SB3 writes into the policy_kwargs it is given.
    kwargs = copy.deepcopy({key: value for key, value in hyperparams.items() if key not in (*RUN_KEYS, "seed")})
    if isinstance(kwargs.get("learning_rate"), str):
        kwargs["learning_rate"] = linear_schedule(kwargs["learning_rate"])
    policy_kwargs = kwargs.get("policy_kwargs")
    if policy_kwargs and isinstance(policy_kwargs.get("activation_fn"), str):
        kwargs["policy_kwargs"] = {**policy_kwargs, "activation_fn": _activation(policy_kwargs["activation_fn"])}
    return kwargs


def dataset_ids(hyperparams: dict[str, Any]) -> list[str]:
    """
    :param hyperparams: Resolved hyperparameters
    :return: The Minari id(s) of the run's dataset (several are concatenated, as D4RL's medium-expert)
    """
    dataset = hyperparams.get("dataset")
    ids = [dataset] if isinstance(dataset, str) else dataset
    if not (isinstance(ids, list) and ids and all(isinstance(dataset_id, str) for dataset_id in ids)):
        raise ConfigError(f"'dataset' must be a Minari dataset id or a list of them, got {dataset!r}")
    return list(ids)


def dataset_kwargs(hyperparams: dict[str, Any]) -> dict[str, Any]:
    """
    :param hyperparams: Resolved hyperparameters
    :return: The transforms of the run's dataset (``OfflineReplayBuffer.from_minari``'s keyword arguments)
    :raise ConfigError: When they are not a mapping of :data:`DATASET_KWARGS`
    """
    transforms = hyperparams.get("dataset_kwargs")
    if not (isinstance(transforms, dict) and set(transforms) <= set(DATASET_KWARGS)):
        raise ConfigError(f"'dataset_kwargs' must be a mapping of some of {list(DATASET_KWARGS)}, got {transforms!r}")
    return transforms


def check_network_size(algo: str, hyperparams: dict[str, Any], buffer: OfflineReplayBuffer) -> None:
    """
    Refuse a network that would exhaust the memory, before it is allocated.

    :param algo: A name of :data:`ALGOS`
    :param hyperparams: The run's hyperparameters
    :param buffer: Its dataset, whose observation and action sizes the networks take
    :raise ConfigError: For a network of ``policy_kwargs``' ``net_arch`` holding more than
        :data:`MAX_NETWORK_PARAMETERS` parameters
    """
    net_arch = (hyperparams.get("policy_kwargs") or {}).get("net_arch")
    inputs = int(np.prod(buffer.obs_shape)) + buffer.action_dim
    for widths in net_arch.values() if isinstance(net_arch, dict) else [net_arch]:
        if isinstance(widths, list | tuple) and all(is_whole_number(width, 1) for width in widths):
            parameters = mlp_parameters([inputs, *widths, 2 * buffer.action_dim])
            if parameters > MAX_NETWORK_PARAMETERS:
                raise ConfigError(
                    f"policy_kwargs net_arch {net_arch!r} of {algo} makes networks of {parameters:,} parameters, more than "
                    f"the limit of {MAX_NETWORK_PARAMETERS:,} (MAX_NETWORK_PARAMETERS)"
                )


def save_yaml(path: Path, data: dict[str, Any] | Sequence[Any]) -> None:
    """
    Write ``data`` as YAML atomically.

    :param path: The file
    :param data: Plain data (YAML's safe types; tuples are written as lists)
    """
    write_text(path, yaml.dump(plain_data(data), Dumper=yaml.SafeDumper, sort_keys=False))


def load_yaml(path: Path) -> Any:
    """
    :param path: A YAML file: a hyperparameter file, or one that :func:`save_yaml` wrote
    :return: Its content, of YAML's safe types
    :raise ConfigError: When it is not valid YAML or holds a tag of another type (``!!python/object``, ...)
    """
    try:
        with open(path) as file:
            return yaml.load(file, Loader=SAFE_LOADER)
    except yaml.constructor.ConstructorError as error:
        raise ConfigError(f"{path} holds a tag that is not read (plain YAML only): {_yaml_problem(error)}") from error
    except yaml.YAMLError as error:
        raise ConfigError(f"{path} is not valid YAML: {_yaml_problem(error)}") from error


def _yaml_problem(error: yaml.YAMLError) -> str:
    """:return: What is wrong, and where, in one line"""
    if isinstance(error, yaml.MarkedYAMLError) and error.problem_mark is not None:
        mark = error.problem_mark
        return f"{error.problem} (line {mark.line + 1}, column {mark.column + 1})"
    return " ".join(str(error).split())


def plain_data(value: Any) -> Any:
    """:return: ``value`` with tuples turned into lists, recursively (what YAML writes and reads back)"""
    if isinstance(value, dict):
        return {key: plain_data(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [plain_data(item) for item in value]
    return value
