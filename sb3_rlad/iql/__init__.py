from sb3_rlad.iql.iql import IQL
from sb3_rlad.iql.policies import IQLPolicy, MlpPolicy

__all__ = ["IQL", "IQLPolicy", "MlpPolicy"]
