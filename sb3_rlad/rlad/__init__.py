"""The RLAD layer: the detector's life cycle in a model, and its score as loss weights and penalties."""

from sb3_rlad.rlad.mixin import RLADMixin, detector_path
from sb3_rlad.rlad.weights import ScoreWeighting, score_weighting

__all__ = ["RLADMixin", "ScoreWeighting", "detector_path", "score_weighting"]
