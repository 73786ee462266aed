from sb3_rlad.rlad_cql.rlad_cql import RLADCQL

__all__ = ["RLADCQL"]
