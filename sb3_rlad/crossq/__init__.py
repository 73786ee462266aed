from sb3_rlad.crossq.crossq import OfflineCrossQ

__all__ = ["OfflineCrossQ"]
