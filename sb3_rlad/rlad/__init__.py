"""The RLAD layer: the detector's life cycle in a model, and its score as loss weights and penalties."""

from sb3_rlad.rlad.mixin import RLADMixin, detector_path

__all__ = ["RLADMixin", "detector_path"]
