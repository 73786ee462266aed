"""Anomaly detectors on (observation, action) pairs, the first stage of RLAD."""

from sb3_rlad.detectors.action_density import ActionDensity
from sb3_rlad.detectors.base import BaseDetector
from sb3_rlad.detectors.checkpoint import DetectorFileError
from sb3_rlad.detectors.dagmm import DAGMM
from sb3_rlad.detectors.deep_svdd import DeepSVDD
from sb3_rlad.detectors.networks import mlp
from sb3_rlad.detectors.pyod_adapter import PyODDetector
from sb3_rlad.detectors.registry import load_detector, make_detector, register_detector
from sb3_rlad.detectors.rnd import RND
from sb3_rlad.detectors.training import TrainingConfig
from sb3_rlad.detectors.vae import VAE

register_detector("deep_svdd", DeepSVDD)
register_detector("dagmm", DAGMM)
register_detector("pyod", PyODDetector)
register_detector("action_density", ActionDensity)
register_detector("vae", VAE)
register_detector("rnd", RND)

__all__ = [
    "DAGMM",
    "RND",
    "VAE",
    "ActionDensity",
    "BaseDetector",
    "DeepSVDD",
    "DetectorFileError",
    "PyODDetector",
    "TrainingConfig",
    "load_detector",
    "make_detector",
    "mlp",
    "register_detector",
]
