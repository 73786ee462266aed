"""
Offline RL with anomaly detection for Stable-Baselines3. The classes are imported when first used
(``from sb3_rlad import RLADSAC``), so that a command line answers ``--help`` without importing torch.
"""

import importlib
import os
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sb3_rlad.bc import BC, GaussianBC
    from sb3_rlad.bear import BEAR
    from sb3_rlad.common.offline_buffer import DatasetStatistics, DatasetTransforms, OfflineReplayBuffer
    from sb3_rlad.common.reference_scores import ReferenceScores
    from sb3_rlad.cql import CQL
    from sb3_rlad.crossq import OfflineCrossQ
    from sb3_rlad.export import export_policy
    from sb3_rlad.iql import IQL
    from sb3_rlad.rebrac import ReBRAC
    from sb3_rlad.rlad_bear import RLADBEAR
    from sb3_rlad.rlad_cql import RLADCQL
    from sb3_rlad.rlad_crossq import RLADCrossQ
    from sb3_rlad.rlad_sac import RLADSAC
    from sb3_rlad.rlad_td3 import RLADTD3
    from sb3_rlad.rlad_tqc import RLADTQC
    from sb3_rlad.sac import OfflineSAC
    from sb3_rlad.td3 import OfflineTD3
    from sb3_rlad.td3_bc import TD3BC
    from sb3_rlad.tqc import OfflineTQC

# Where each public name lives
_EXPORTS = {
    "BC": "sb3_rlad.bc",
    "GaussianBC": "sb3_rlad.bc",
    "BEAR": "sb3_rlad.bear",
    "DatasetStatistics": "sb3_rlad.common.offline_buffer",
    "DatasetTransforms": "sb3_rlad.common.offline_buffer",
    "OfflineReplayBuffer": "sb3_rlad.common.offline_buffer",
    "ReferenceScores": "sb3_rlad.common.reference_scores",
    "CQL": "sb3_rlad.cql",
    "export_policy": "sb3_rlad.export",
    "IQL": "sb3_rlad.iql",
    "RLADBEAR": "sb3_rlad.rlad_bear",
    "RLADCQL": "sb3_rlad.rlad_cql",
    "RLADCrossQ": "sb3_rlad.rlad_crossq",
    "RLADSAC": "sb3_rlad.rlad_sac",
    "RLADTD3": "sb3_rlad.rlad_td3",
    "RLADTQC": "sb3_rlad.rlad_tqc",
    "OfflineCrossQ": "sb3_rlad.crossq",
    "OfflineSAC": "sb3_rlad.sac",
    "OfflineTD3": "sb3_rlad.td3",
    "OfflineTQC": "sb3_rlad.tqc",
    "TD3BC": "sb3_rlad.td3_bc",
    "ReBRAC": "sb3_rlad.rebrac",
}

# Read version from file
version_file = os.path.join(os.path.dirname(__file__), "version.txt")
with open(version_file) as file_handler:
    __version__ = file_handler.read().strip()

__all__ = [
    "BC",
    "BEAR",
    "CQL",
    "IQL",
    "RLADBEAR",
    "RLADCQL",
    "RLADSAC",
    "RLADTD3",
    "RLADTQC",
    "TD3BC",
    "DatasetStatistics",
    "DatasetTransforms",
    "GaussianBC",
    "OfflineCrossQ",
    "OfflineReplayBuffer",
    "OfflineSAC",
    "OfflineTD3",
    "OfflineTQC",
    "RLADCrossQ",
    "ReBRAC",
    "ReferenceScores",
    "export_policy",
]


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'sb3_rlad' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value
    return value
