from sb3_rlad.bear.bear import BEAR, RLADBEAR, mmd
from sb3_rlad.bear.policies import BEARPolicy, BehaviourVAE, MlpPolicy

__all__ = ["BEAR", "RLADBEAR", "BEARPolicy", "BehaviourVAE", "MlpPolicy", "mmd"]
