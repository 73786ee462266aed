"""
A trained agent that ``python -m sb3_rlad.train -i`` continues: the hyperparameters its zip holds, checked as
``-params`` values are, and the config its run records.
"""

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sb3_rlad.common.files import read_zip_entry
from sb3_rlad.common.overrides import ConfigError
from sb3_rlad.common.safe_load import LITERALS_KEY, MAX_DATA_BYTES
from sb3_rlad.rlad import RLADMixin
from sb3_rlad.zoo.algos import ALGOS
from sb3_rlad.zoo.config import check_learning_rates, hyperparameter_defaults, load_yaml
from sb3_rlad.zoo.runs import CONFIG_FILE

# What reading the data entry of a file that is not a model zip raises (ValueError: also one beyond the size limit)
ZIP_ERRORS = (OSError, KeyError, ValueError, zipfile.BadZipFile)


@dataclass(frozen=True)
class TrainedAgent:
    """
    A model zip to continue.

    :param path: The zip
    :param saved: The constructor arguments its ``data`` holds as plain values, which SB3's ``load()`` sets on the
        model whatever its run's ``config.yml`` says (``policy_kwargs``: its entries that are not classes)
    :param config: Its run's ``config.yml`` beside it (None when there is none)
    :param dataset_name: The dataset it was trained on, as the zip records it (None: it does not)
    """

    path: Path
    saved: dict[str, Any]
    config: dict[str, Any] | None
    dataset_name: str | None

    @classmethod
    def read(cls, algo: str, path: Path) -> "TrainedAgent":
        """
        :param algo: The ``--algo`` name
        :param path: The ``-i`` zip
        :return: The agent
        :raise ConfigError: When the zip's data or the config beside it cannot be read
        """
        try:
            with zipfile.ZipFile(path) as archive:
                data = json.loads(read_zip_entry(archive, "data", MAX_DATA_BYTES, str(path)))
        except ZIP_ERRORS as error:
            raise ConfigError(f"-i/--trained-agent {path} is not a readable model zip: {error}") from error
        if not isinstance(data, dict):
            raise ConfigError(f"-i/--trained-agent {path}: its data entry holds no mapping")
        arguments = hyperparameter_defaults(ALGOS[algo])
        saved = {key: value for key, value in data.items() if key in arguments and not _pickled(value)}
        literal = (data.get(LITERALS_KEY) or {}).get("policy_kwargs")
        if _pickled(data.get("policy_kwargs")) and isinstance(literal, dict):
            saved["policy_kwargs"] = {key: value for key, value in literal.items() if not _is_class(value)}
        config_path = path.parent / CONFIG_FILE
        config = load_yaml(config_path) if config_path.is_file() else None
        if config is not None and not isinstance(config, dict):
            raise ConfigError(f"{config_path}, the config of -i/--trained-agent {path}, holds no mapping")
        dataset_name = data.get("dataset_name")
        return cls(path, saved, config, dataset_name if isinstance(dataset_name, str) else None)

    def hyperparams(self, run: dict[str, Any]) -> dict[str, Any]:
        """
        :param run: The run's resolved hyperparameters (the ``--env`` entry's, the seed, the fine-tuning)
        :return: The agent's own: its run's config (else ``run``'s values) with the values its zip holds, which the
            model uses; a mapping keeps the keys its config gives (SB3 adds its own to ``policy_kwargs``)
        """
        own = dict(run if self.config is None else self.config)
        for key, value in self.saved.items():
            configured = own.get(key)
            if isinstance(configured, dict) and isinstance(value, dict):
                value = {name: value.get(name, item) for name, item in configured.items()}
            own[key] = value
        return own

    def built_with(self, run: dict[str, Any]) -> dict[str, Any]:
        """:return: The values SB3's ``load()`` builds the model with: :meth:`hyperparams`, and the zip's as they are"""
        return {**self.hyperparams(run), **self.saved}

    def check(self, algo: str, run: dict[str, Any]) -> None:
        """
        Refuse the values of the zip that ``-params`` would refuse: a config's checks, then the constructor's (before
        any network is built, as ``load()`` builds the model before it sets the zip's values).

        :param algo: The ``--algo`` name
        :param run: The run's resolved hyperparameters
        :raise ConfigError: Naming the zip and the value
        """
        detector: dict[str, Any] = {"detector": self.saved.get("detector_name")} if issubclass(ALGOS[algo], RLADMixin) else {}
        mappings = {key: value for key, value in self.saved.items() if key.endswith("_kwargs")}
        try:
            for key, value in mappings.items():
                if not isinstance(value, dict | None):
                    raise ConfigError(f"Hyperparameter {key!r} of {algo} must be a mapping, got {value!r}")
            check_learning_rates(algo, self.saved)
            policy = self.hyperparams(run).get("policy", "MlpPolicy")
            ALGOS[algo](policy, device="cpu", verbose=0, _init_setup_model=False, **self.saved, **detector)
        except (TypeError, ValueError) as error:
            raise ConfigError(f"-i/--trained-agent {self.path}: {error}") from error


def _pickled(value: Any) -> bool:
    """:return: Whether a value of a zip's data is an object SB3 pickled (rebuilt by the load, not a plain value)"""
    return isinstance(value, dict) and ":serialized:" in value


def _is_class(value: Any) -> bool:
    """:return: Whether a value of a zip's literal ``policy_kwargs`` names a class (``{"class": "torch.nn.ReLU"}``)"""
    return isinstance(value, dict) and set(value) == {"class"}
