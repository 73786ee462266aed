import os

from sb3_rlad.bc import BC, GaussianBC
from sb3_rlad.bear import BEAR
from sb3_rlad.common.offline_buffer import DatasetStatistics, DatasetTransforms, OfflineReplayBuffer
from sb3_rlad.common.reference_scores import ReferenceScores
from sb3_rlad.cql import CQL
from sb3_rlad.iql import IQL
from sb3_rlad.rlad_bear import RLADBEAR
from sb3_rlad.rlad_cql import RLADCQL
from sb3_rlad.rlad_crossq import RLADCrossQ
from sb3_rlad.rlad_sac import RLADSAC
from sb3_rlad.rlad_td3 import RLADTD3
from sb3_rlad.rlad_tqc import RLADTQC
from sb3_rlad.sac import OfflineSAC
from sb3_rlad.td3 import OfflineTD3
from sb3_rlad.td3_bc import TD3BC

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
    "OfflineReplayBuffer",
    "OfflineSAC",
    "OfflineTD3",
    "RLADCrossQ",
    "ReferenceScores",
]
