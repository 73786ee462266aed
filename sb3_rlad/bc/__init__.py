from sb3_rlad.bc.bc import BC, GaussianBC

__all__ = ["BC", "GaussianBC"]
