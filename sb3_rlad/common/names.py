"""What the command lines name before they import an algorithm: the algorithms' classes and the embedded dataset."""

import posixpath

# The embedded default dataset (python -m sb3_rlad.datasets make pendulum)
PENDULUM_DATASET_ID = "sb3-rlad/pendulum/random-v0"

# The algorithms by their ``--algo`` name (and ``zoo_configs/<name>.yml``): "module:class". A new offline algorithm
# joins the CLIs with one line here and a zoo_configs/<name>.yml file.
ALGORITHM_CLASSES: dict[str, str] = {
    "rlad_sac": "sb3_rlad.rlad_sac:RLADSAC",
    # The RLAD paper's form (loss weights only) and the published relatives, as RLAD configurations
    "rlad_sac_paper": "sb3_rlad.rlad_sac:RLADSAC",
    "spot": "sb3_rlad.rlad_td3:RLADTD3",
    "sac_rnd": "sb3_rlad.rlad_sac:RLADSAC",
    "rlad_td3": "sb3_rlad.rlad_td3:RLADTD3",
    "rlad_tqc": "sb3_rlad.rlad_tqc:RLADTQC",
    "rlad_crossq": "sb3_rlad.rlad_crossq:RLADCrossQ",
    "rlad_cql": "sb3_rlad.rlad_cql:RLADCQL",
    "rlad_bear": "sb3_rlad.rlad_bear:RLADBEAR",
    "sac": "sb3_rlad.sac:OfflineSAC",
    "td3": "sb3_rlad.td3:OfflineTD3",
    "tqc": "sb3_rlad.tqc:OfflineTQC",
    "crossq": "sb3_rlad.crossq:OfflineCrossQ",
    "td3_bc": "sb3_rlad.td3_bc:TD3BC",
    "rebrac": "sb3_rlad.rebrac:ReBRAC",
    "bc": "sb3_rlad.bc:BC",
    "gaussian_bc": "sb3_rlad.bc:GaussianBC",
    "iql": "sb3_rlad.iql:IQL",
    "cql": "sb3_rlad.cql:CQL",
    "bear": "sb3_rlad.bear:BEAR",
}


def normalized_dataset_id(dataset_id: str) -> str:
    """
    :param dataset_id: A Minari dataset id as given (``"sb3-rlad/../sb3-rlad/pendulum/random-v0"``)
    :return: The id with its ``.`` and ``..`` segments resolved (``"sb3-rlad/pendulum/random-v0"``), the name of its
        zoo entry and run folders
    :raise ValueError: For an id that leaves the Minari root
    """
    normal = posixpath.normpath(dataset_id)
    if normal in (".", "..") or normal.startswith(("/", "../")):
        raise ValueError(f"The dataset id {dataset_id!r} points outside the Minari root")
    return normal
