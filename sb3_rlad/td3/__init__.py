from sb3_rlad.td3.td3 import OfflineTD3

__all__ = ["OfflineTD3"]
