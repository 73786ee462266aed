from sb3_rlad.rebrac.policies import ReBRACPolicy
from sb3_rlad.rebrac.rebrac import ReBRAC

__all__ = ["ReBRAC", "ReBRACPolicy"]
