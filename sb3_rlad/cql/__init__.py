from sb3_rlad.cql.cql import CQL

__all__ = ["CQL"]
