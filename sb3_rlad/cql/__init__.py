from sb3_rlad.cql.cql import CQL, RLADCQL

__all__ = ["CQL", "RLADCQL"]
