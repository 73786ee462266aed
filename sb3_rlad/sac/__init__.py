from sb3_rlad.sac.sac import OfflineSAC

__all__ = ["OfflineSAC"]
