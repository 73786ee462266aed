from sb3_rlad.bear.bear import BEAR, mmd
from sb3_rlad.bear.policies import BEARPolicy, BehaviourVAE, MlpPolicy

__all__ = ["BEAR", "BEARPolicy", "BehaviourVAE", "MlpPolicy", "mmd"]
