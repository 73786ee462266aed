"""Off-policy evaluation: the value of a trained policy, estimated from an offline dataset without the environment."""

from sb3_rlad.ope.fqe import FQE

__all__ = ["FQE"]
