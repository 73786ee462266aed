from sb3_rlad.rlad_bear.rlad_bear import RLADBEAR

__all__ = ["RLADBEAR"]
