"""The algorithms the command-line tools know, by the name used in ``--algo`` and in ``zoo_configs/<name>.yml``."""

import importlib

from sb3_rlad.common.names import ALGORITHM_CLASSES
from sb3_rlad.common.offline import OfflineAlgorithm


def _algorithm_class(path: str) -> type[OfflineAlgorithm]:
    module, name = path.split(":")
    return getattr(importlib.import_module(module), name)


ALGOS: dict[str, type[OfflineAlgorithm]] = {name: _algorithm_class(path) for name, path in ALGORITHM_CLASSES.items()}
