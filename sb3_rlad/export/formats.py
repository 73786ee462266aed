"""The formats a policy exports to, checked without importing torch."""

import importlib.util

FORMATS = ("onnx", "torchscript")


def check_format(format: str) -> None:
    """
    :param format: An export format
    :raise ValueError: For a format that is not one of :data:`FORMATS`
    :raise ImportError: For ``"onnx"`` when the ``onnx`` package, which writes the file, is not installed
    """
    if format not in FORMATS:
        raise ValueError(f"The export format must be one of {', '.join(FORMATS)}, got {format!r}")
    if format == "onnx" and importlib.util.find_spec("onnx") is None:
        raise ImportError("The onnx format needs the onnx package: pip install sb3-rlad[export]")
