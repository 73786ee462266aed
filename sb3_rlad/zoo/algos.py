"""The algorithms the command-line tools know, by the name used in ``--algo`` and in ``zoo_configs/<name>.yml``."""

from sb3_rlad.bc import BC, GaussianBC
from sb3_rlad.bear import BEAR
from sb3_rlad.common.offline import OfflineAlgorithm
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

# A new offline algorithm joins the CLIs with one line here and a zoo_configs/<name>.yml file.
ALGOS: dict[str, type[OfflineAlgorithm]] = {
    "rlad_sac": RLADSAC,
    # The RLAD paper's form (loss weights only) and the published relatives, as RLAD configurations
    "rlad_sac_paper": RLADSAC,
    "spot": RLADTD3,
    "sac_rnd": RLADSAC,
    "rlad_td3": RLADTD3,
    "rlad_tqc": RLADTQC,
    "rlad_crossq": RLADCrossQ,
    "rlad_cql": RLADCQL,
    "rlad_bear": RLADBEAR,
    "sac": OfflineSAC,
    "td3": OfflineTD3,
    "td3_bc": TD3BC,
    "bc": BC,
    "gaussian_bc": GaussianBC,
    "iql": IQL,
    "cql": CQL,
    "bear": BEAR,
}
