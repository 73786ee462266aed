"""
Export of a trained model's deterministic policy as a standalone ONNX or TorchScript graph
(:func:`~sb3_rlad.export.graph.export_policy`, and ``python -m sb3_rlad.export``). ``export_policy`` is imported
when first used, so that the command line answers ``--help`` without importing torch.
"""

from typing import TYPE_CHECKING, Any

from sb3_rlad.export.formats import FORMATS, check_format

if TYPE_CHECKING:
    from sb3_rlad.export.graph import export_policy

__all__ = ["FORMATS", "check_format", "export_policy"]


def __getattr__(name: str) -> Any:
    if name != "export_policy":
        raise AttributeError(f"module 'sb3_rlad.export' has no attribute {name!r}")
    from sb3_rlad.export.graph import export_policy

    return export_policy
